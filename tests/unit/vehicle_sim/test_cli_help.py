"""link-sim's `--version` on every parser, its exit statuses in --help's epilog (read from
its constants) and --autopilot's help with its default."""

from __future__ import annotations

import importlib.metadata

import pytest

from vehicle_sim import cli

VERSION = importlib.metadata.version("link-fleet")


def _exit_output(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize("argv", [[], ["fleet"], ["vehicle"]])
def test_version(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert _exit_output([*argv, "--version"], capsys) == f"link-sim {VERSION}\n"


@pytest.mark.parametrize("argv", [[], ["fleet"], ["vehicle"]])
def test_epilog(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    text = " ".join(_exit_output([*argv, "--help"], capsys).split())
    assert f"exit status: {cli.EXIT_OK} stopped" in text
    assert f"{cli.EXIT_RUNTIME} internal error, {cli.EXIT_USAGE} bad option or file" in text


@pytest.mark.parametrize("command", ["fleet", "vehicle"])
def test_autopilot_help_shows_its_default(command: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    text = " ".join(_exit_output([command, "--help"], capsys).split())
    assert "px4 (PX4), ardupilot (ArduCopter); default px4" in text
