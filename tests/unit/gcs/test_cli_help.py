"""`--version` on every parser of link-gcs and link-demo, and the exit statuses in each
--help's epilog, read from the constants the programs return."""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable, Sequence

import pytest

from gcs import cli, demo
from gcs.cli_base import EXIT_INTERRUPTED, EXIT_USAGE
from gcs.mission.verdict import EXIT_STATUS, RunOutcome

VERSION = importlib.metadata.version("link-fleet")
Main = Callable[[Sequence[str] | None], int]


def _exit_output(main: Main, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    out, err = capsys.readouterr()
    assert err == ""
    return out


@pytest.mark.parametrize(
    ("main", "argv", "prog"),
    [(cli.main, [], "link-gcs"), *((cli.main, [c], "link-gcs") for c in
                                   ("simulate", "run", "serve", "test", "report")),
     (demo.main, [], "link-demo")],
)
def test_version_on_every_parser(main: Main, argv: list[str], prog: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    assert _exit_output(main, [*argv, "--version"], capsys) == f"{prog} {VERSION}\n"


def test_version_is_pyprojects() -> None:
    assert VERSION.count(".") >= 1 and VERSION[0].isdigit()


def _help(main: Main, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    return " ".join(_exit_output(main, [*argv, "--help"], capsys).split())


@pytest.mark.parametrize(("main", "argv"), [(cli.main, ["simulate"]), (cli.main, ["run"]),
                                            (cli.main, ["serve"]), (demo.main, [])])
def test_mission_epilog_lists_every_status(main: Main, argv: list[str],
                                           capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(main, argv, capsys)
    assert ("exit status: 0 linked, 1 failed, 2 bad input (usage), 3 partial, 4 collided, "
            "130 interrupted") in text
    for outcome in RunOutcome:
        assert f"{EXIT_STATUS[outcome]} {outcome.value}" in text
    assert f"{EXIT_USAGE} bad input" in text and f"{EXIT_INTERRUPTED} interrupted" in text


def test_top_level_epilog_names_each_command(capsys: pytest.CaptureFixture[str]) -> None:
    text = _help(cli.main, [], capsys)
    assert "exit status of simulate, run, serve: 0 linked" in text
    assert "exit status of test: 0 all passed, 1 an expectation missed" in text
    assert "exit status of report: 0 drawn" in text


@pytest.mark.parametrize("command", ["test", "report"])
def test_other_commands_have_an_epilog(command: str,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert "exit status: 0 " in _help(cli.main, [command], capsys)


def test_demo_autopilot_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    assert "--autopilot {px4,ardupilot} the firmware" in _help(demo.main, [], capsys)
