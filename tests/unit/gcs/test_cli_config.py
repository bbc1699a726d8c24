"""The configuration file of `link-gcs run`/`serve` and `link-demo` (gcs/cli_config.py): the
command line overrides the file, an unknown key is refused with the closest option suggested,
a wrong type or a value outside its range naming the key, a bad file in one line, and
`--print-config`'s output read back by `--config` gives the same options."""

from __future__ import annotations

import argparse
import tomllib
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

from gcs import cli, demo
from gcs.cli_config import config_parsers, config_toml, parse_with_config, toml_value

Main = Callable[[Sequence[str] | None], int]


def gcs_args(argv: list[str]) -> argparse.Namespace:
    parser = cli.build_parser()
    return parse_with_config(parser, argv, config_parsers(parser))


def demo_args(argv: list[str]) -> argparse.Namespace:
    parser = demo.build_parser()
    return parse_with_config(parser, argv, {None: parser})


def write(tmp_path: Path, text: str, name: str = "mission.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def refusal(main: Main, argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The one line a refused command prints (status 2, nothing on stdout)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert err.count("\n") == 1, err
    assert "Traceback" not in err
    return err


def test_file_sets_options_and_count_need_not_be_given(tmp_path: Path) -> None:
    cfg = write(tmp_path, 'count = 4\nconnect = ["udpin://0.0.0.0:14551", '
                '"udpout://127.0.0.1:14560"]\naltitude-m = 12\nland = true\n'
                'on-failsafe = "drop"\nsigning-key = "key.txt"\nwr = 400\n')
    args = gcs_args(["run", "--config", str(cfg)])
    assert args.count == 4
    assert args.connect == ["udpin://0.0.0.0:14551", "udpout://127.0.0.1:14560"]
    assert args.altitude_m == 12.0 and isinstance(args.altitude_m, float)
    assert args.land is True
    assert args.on_failsafe == "drop"
    assert args.signing_key == Path("key.txt")
    assert args.wr == 400.0
    assert args.rate == 20.0  # not in the file: the option's default


def test_command_line_overrides_the_file(tmp_path: Path) -> None:
    cfg = write(tmp_path, 'count = 4\nrate = 10\nconnect = ["udpin://0.0.0.0:14551"]\n'
                'mqtt = "mqtt://broker"\n')
    args = gcs_args(["serve", "--config", str(cfg), "--count", "2", "--rate", "5",
                     "--connect", "udpin://0.0.0.0:14600"])
    assert args.count == 2
    assert args.rate == 5.0
    # a repeatable option given on the command line replaces the file's list
    assert args.connect == ["udpin://0.0.0.0:14600"]
    assert args.mqtt == "mqtt://broker"


def test_the_file_serves_one_command_only(tmp_path: Path) -> None:
    cfg = write(tmp_path, "count = 3\n")
    assert gcs_args(["run", "--config", str(cfg)]).count == 3
    # a fresh parser: the file's values are that parse's defaults only
    assert gcs_args(["run", "--count", "5"]).count == 5


def test_missing_count_is_still_required(capsys: pytest.CaptureFixture[str],
                                         tmp_path: Path) -> None:
    cfg = write(tmp_path, "rate = 10\n")
    err = refusal(cli.main, ["run", "--config", str(cfg)], capsys)
    assert "the following arguments are required: --count" in err


@pytest.mark.parametrize(
    ("text", "needle"),
    [("count = 4\nrat = 10\n", "unknown key 'rat' (did you mean 'rate'?)"),
     ("count = 4\naltitude_m = 10\n", "unknown key 'altitude_m' (did you mean 'altitude-m'?)"),
     ("count = 4\n[mission]\nrate = 1\n", "unknown key 'mission'"),
     ("count = 4\nconfig = 'other.toml'\n", "unknown key 'config'")],
)
def test_unknown_key_is_refused_with_a_suggestion(
    text: str, needle: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cfg = write(tmp_path, text)
    err = refusal(cli.main, ["run", "--config", str(cfg)], capsys)
    assert f"{cfg}: {needle}" in err


@pytest.mark.parametrize(
    ("text", "needle"),
    [('count = "4"', "count: expected a whole number (1 to 4096), got the string '4'"),
     ("count = 4.5", "count: expected a whole number"),
     ("count = 4\nrate = 'fast'", "rate: expected a number (1 to 200 Hz), got the string"),
     ("count = 4\nrate = 1000", "rate: must be at most 200, got 1000"),
     ("count = 4\nland = 1", "land: expected true or false, got 1"),
     ("count = 4\nquiet = 'yes'", "quiet: expected true or false, got the string 'yes'"),
     ("count = 4\nconnect = 'udpin://0.0.0.0:1'",
      "connect: expected a list of strings (the option is repeatable), got the string"),
     ("count = 4\nconnect = [1]", "connect: expected a string, got 1"),
     ("count = 4\non-failsafe = 'later'",
      "on-failsafe: expected one of 'reengage', 'drop', 'abort', got the string 'later'"),
     ("count = 4\nout = 3", "out: expected a file name (a string), got 3"),
     ("count = 4\nrate = {hz = 3}", "rate: expected a number (1 to 200 Hz), got a table"),
     ("count = true", "count: expected a whole number (1 to 4096), got true")],
)
def test_wrong_type_names_the_key_and_what_it_expects(
    text: str, needle: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    cfg = write(tmp_path, text + "\n")
    err = refusal(cli.main, ["run", "--config", str(cfg)], capsys)
    assert f"{cfg}: {needle}" in err


def test_bad_files_are_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    assert (f"cannot read {missing}: No such file or directory"
            in refusal(cli.main, ["run", "--config", str(missing)], capsys))
    assert (f"cannot read {tmp_path}: Is a directory"
            in refusal(cli.main, ["run", "--config", str(tmp_path)], capsys))
    broken = write(tmp_path, "count = 4\nrate = \n")
    assert (f"{broken}: not valid TOML: Invalid value (at line 2, column 8)"
            in refusal(cli.main, ["run", "--config", str(broken)], capsys))
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    assert (f"{binary}: not a TOML file (not UTF-8 text)"
            in refusal(demo.main, ["--config", str(binary)], capsys))


def test_demo_reads_its_own_options(capsys: pytest.CaptureFixture[str],
                                    tmp_path: Path) -> None:
    cfg = write(tmp_path, 'count = 4\nloss = 5\nautopilot = "ardupilot"\nspeed = 25\n')
    args = demo_args(["--config", str(cfg), "--seed", "7"])
    assert (args.count, args.loss, args.autopilot, args.seed) == (4, 5.0, "ardupilot", 7)
    assert args.speed == 25.0
    # run's options that link-demo does not have are unknown keys there
    cfg = write(tmp_path, 'connect = ["udpin://0.0.0.0:1"]\n')
    assert "unknown key 'connect'" in refusal(demo.main, ["--config", str(cfg)], capsys)


ROUND_TRIP_ARGV = ["--count", "3", "--connect", "udpin://0.0.0.0:14551", "--connect",
                   "udpout://127.0.0.1:14560", "--speed", "2.5", "--out", "runs/a b\"c",
                   "--land", "--rate", "12.5", "--signing-key", "k.txt", "--on-failsafe",
                   "abort", "--no-figures", "--forward", "udpout://127.0.0.1:14551",
                   "--forward-commands", "--mqtt", "mqtt://user@broker/link/fleet",
                   "--mqtt-rate-hz", "2", "--wr", "400", "--delta-m", "0.07",
                   "--delta-from-noise", "0.5", "--link-on", "latch", "--sweep-m-s", "0.1"]


def _options(args: argparse.Namespace) -> dict[str, object]:
    return {k: v for k, v in vars(args).items() if k not in ("config", "print_config")}


@pytest.mark.parametrize("command", ["run", "serve"])
def test_print_config_round_trips(command: str, capsys: pytest.CaptureFixture[str],
                                  tmp_path: Path) -> None:
    assert cli.main([command, *ROUND_TRIP_ARGV, "--print-config"]) == 0
    text = capsys.readouterr().out
    assert tomllib.loads(text)["connect"] == ["udpin://0.0.0.0:14551",
                                              "udpout://127.0.0.1:14560"]
    cfg = write(tmp_path, text)
    assert _options(gcs_args([command, "--config", str(cfg)])) == _options(
        gcs_args([command, *ROUND_TRIP_ARGV]))
    # and its own print is the same file
    assert cli.main([command, "--config", str(cfg), "--print-config"]) == 0
    assert capsys.readouterr().out == text


def test_print_config_of_link_demo_round_trips(capsys: pytest.CaptureFixture[str],
                                               tmp_path: Path) -> None:
    argv = ["--count", "6", "--speed", "0.5", "--autopilot", "ardupilot", "--loss", "1.5",
            "--quiet", "--altitude-m", "7"]
    assert demo.main([*argv, "--print-config"]) == 0
    text = capsys.readouterr().out
    assert "speed = 0.5\n" in text
    cfg = write(tmp_path, text)
    assert _options(demo_args(["--config", str(cfg)])) == _options(demo_args(argv))


def test_print_config_leaves_out_what_is_not_set(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli.main(["run", "--count", "2", "--print-config"]) == 0
    table = tomllib.loads(capsys.readouterr().out)
    assert table["count"] == 2 and table["land"] is False and table["rate"] == 20.0
    assert "mqtt" not in table and "out" not in table and "print-config" not in table


def test_print_config_checks_the_options_first(capsys: pytest.CaptureFixture[str]) -> None:
    err = refusal(cli.main, ["run", "--count", "2", "--forward-commands", "--print-config"],
                  capsys)
    assert "--forward-commands needs --forward URL" in err


def test_print_config_parser_matches(capsys: pytest.CaptureFixture[str]) -> None:
    parser = cli.build_parser()
    args = parse_with_config(parser, ["run", "--count", "2"], config_parsers(parser))
    assert config_toml(config_parsers(parser)["run"], args).startswith("# link-gcs run:")
    assert set(config_parsers(parser)) == {"run", "serve"}


@pytest.mark.parametrize(
    ("value", "toml"),
    [(True, "true"), (3, "3"), (0.1, "0.1"), (1e-07, "1e-07"), (float("inf"), "inf"),
     (Path("a/b"), '"a/b"'), ('q"\\\n\x7f', '"q\\"\\\\\\u000A\\u007F"'), (["a", "b"],
                                                                          '["a", "b"]')],
)
def test_toml_values_read_back(value: object, toml: str) -> None:
    assert toml_value(value) == toml
    back = tomllib.loads(f"v = {toml}\n")["v"]
    assert back == (str(value) if isinstance(value, Path) else value)
