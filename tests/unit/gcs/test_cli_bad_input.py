"""Bad command-line input to link-gcs, link-demo and link-sim: one line on stderr,
exit status 2, the option or file named, never a traceback or "internal error".

The commands run in process (their `main`); the real console-script runs are in
tests/integration/test_cli_console_scripts.py.
Nothing here starts a mission or a fleet: each refusal must come before anything binds, and
the tests that could get that far make binding itself an error.
"""

from __future__ import annotations

import argparse
import json
import shutil
import socket
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest

import gcs.cli
import gcs.cli_run
import gcs.demo
import vehicle_sim.cli
from gcs.sim import positions as gcs_positions
from linkwire.argtypes import RangedFloat, RangedInt
from vehicle_sim import positions as sim_positions
from vehicle_sim.udp import FleetServer

Main = Callable[[Sequence[str]], int]


def run_main(main: Main, argv: Sequence[str],
             capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        status = main(list(argv))
    except SystemExit as exc:  # argparse's errors exit from parse_args
        status = int(exc.code or 0)
    return status, capsys.readouterr().err


def assert_one_line(status: int, err: str, *needles: str) -> str:
    assert status == 2, err
    assert err.endswith("\n") and len(err.splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.fixture(autouse=True)
def nothing_binds(monkeypatch: pytest.MonkeyPatch) -> None:
    """Reaching a socket is a test failure (it shows up as an internal error, not status 2)."""

    def refuse(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("the bad input was not refused before binding")

    async def refuse_async(*_args: object, **_kwargs: object) -> None:
        refuse()

    monkeypatch.setattr(gcs.cli, "fly_over_mavlink", refuse)  # what link-demo calls
    monkeypatch.setattr(gcs.cli_run, "fly_over_mavlink", refuse)  # what run and serve call
    monkeypatch.setattr(FleetServer, "open", refuse_async)


# --- every number option has a range, enforced by its argparse type and shown in --help ---

def _parsers(parser: argparse.ArgumentParser,
             prefix: list[str]) -> list[tuple[list[str], argparse.ArgumentParser]]:
    """The parser and its subcommands' parsers, with the words that select each."""
    found = [(prefix, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                found += _parsers(sub, [*prefix, name])
    return found


INTS = (RangedInt,)
RANGED = (RangedInt, RangedFloat)
NOT_NUMBERS = (Path, vehicle_sim.cli._home, vehicle_sim.cli._sysid_list,
               vehicle_sim.cli._serial_list)
COMMANDS: list[tuple[str, Main, argparse.ArgumentParser]] = [
    ("link-gcs", gcs.cli.main, gcs.cli.build_parser()),
    ("link-demo", gcs.demo.main, gcs.demo.build_parser()),
    ("link-sim", vehicle_sim.cli.main, vehicle_sim.cli.build_parser()),
]
NUMBER_OPTIONS = [
    (prog, main, words, action)
    for prog, main, parser in COMMANDS
    for words, sub in _parsers(parser, [])
    for action in sub._actions
    if action.type is not None and action.type not in NOT_NUMBERS
]
OPTION_IDS = [f"{prog} {' '.join(words)} {a.option_strings[0]}"
              for prog, _m, words, a in NUMBER_OPTIONS]


def test_the_number_options_are_all_found() -> None:
    flags = {i.split()[-1] for i in OPTION_IDS}
    for flag in ("--count", "--seed", "--rate", "--speed", "--altitude-m", "--wa", "--wr", "--wf",
                 "--k-gain", "--delta-m", "--max-speed-m-s", "--preflight-timeout-s",
                 "--phase-timeout-s", "--lost-timeout-s", "--mqtt-rate-hz", "--loss",
                 "--duplicate", "--latency-ms", "--capture-distance", "--collision-radius",
                 "--duration", "--instance", "--first-instance", "--fault-seed", "--gcs-port"):
        assert flag in flags
    assert len(OPTION_IDS) >= 60


@pytest.mark.parametrize(("prog", "main", "words", "action"), NUMBER_OPTIONS, ids=OPTION_IDS)
def test_every_number_option_has_a_range_shown_in_help(
    prog: str, main: Main, words: list[str], action: argparse.Action
) -> None:
    assert isinstance(action.type, RANGED), f"{action.option_strings} has no range"
    assert action.help is not None and str(action.type) in action.help.replace("%%", "%")


@pytest.mark.parametrize(("prog", "main", "words", "action"), NUMBER_OPTIONS, ids=OPTION_IDS)
def test_every_number_option_refuses_out_of_range_nan_and_text(
    prog: str, main: Main, words: list[str], action: argparse.Action,
    capsys: pytest.CaptureFixture[str],
) -> None:
    kind = action.type
    assert isinstance(kind, RANGED)
    flag = action.option_strings[0]
    below = kind.lo - 1 if isinstance(kind, INTS) else kind.lo - max(1.0, kind.lo)
    bad = [str(below), str(kind.hi * 10 + 1), "1e308", "-1e308", "abc", "nan", "inf", "-inf"]
    if getattr(kind, "infinite", ()):  # link-sim --speed takes 'max' (and 'inf')
        bad.remove("inf")
    for value in bad:
        status, err = run_main(main, [*words, f"{flag}={value}"], capsys)
        line = assert_one_line(status, err, f"argument {flag}:", f"(see {prog} --help)")
        if value == "abc" or (isinstance(kind, INTS) and not value.lstrip("-").isdigit()):
            assert "expected a" in line
        else:
            assert f"(allowed: {kind})" in line


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["simulate", "--count", "0"], ["argument --count: must be at least 1, got 0",
                                        "(allowed: 1 to 4096)"]),
        (["simulate", "--count", "-1"], ["argument --count: must be at least 1"]),
        (["simulate", "--count", "abc"], ["argument --count: expected a whole number"]),
        (["simulate", "--count", "100000"], ["argument --count: must be at most 4096"]),
        (["run"], ["the following arguments are required: --count"]),
        (["serve", "--mqtt", "mqtt://127.0.0.1"], ["required: --count"]),
        (["simulate", "--seed", "abc"], ["argument --seed: expected a whole number"]),
        (["simulate", "--seed", "-1"], ["argument --seed: must be at least 0"]),
        (["simulate", "--wa", "nan"], ["argument --wa: Wa must be a finite number"]),
        (["simulate", "--k-gain", "1e308"], ["argument --k-gain: K must be at most 100"]),
        (["simulate", "--k-gain", "0"], ["argument --k-gain: K must be positive",
                                         "(allowed: more than 0, up to 100)"]),
        (["simulate", "--delta-m", "1e308"], ["argument --delta-m: delta must be at most 10",
                                              "(allowed: 0.001 to 10 m)"]),
        (["simulate", "--phase-timeout-s", "0"], ["argument --phase-timeout-s: must be "
                                                  "positive", "0.1 to 86400 s"]),
        (["run", "--count", "2", "--rate", "1e9"], ["argument --rate: must be at most 200",
                                                    "1 to 200 Hz"]),
        (["run", "--count", "2", "--max-speed-m-s", "1e308"], ["argument --max-speed-m-s"]),
        (["serve", "--count", "2", "--lost-timeout-s", "-1"], ["argument --lost-timeout-s"]),
        (["simulate", "--bogus"], ["unrecognized arguments: --bogus"]),
        (["nonsense"], ["invalid choice: 'nonsense'"]),
    ],
)
def test_link_gcs_argparse_errors_are_one_line(
    argv: list[str], needles: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    status, err = run_main(gcs.cli.main, argv, capsys)
    assert err.startswith("link-gcs: error: ")
    assert_one_line(status, err, *needles, "(see link-gcs --help)")


# --- link-gcs: cross-option checks, before anything binds ---

@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["run", "--count", "255"], ["--count 255 is more than the 254 vehicles one network",
                                     "--connect"]),
        (["serve", "--count", "509", "--mqtt", "mqtt://127.0.0.1", "--connect",
          "udpin://127.0.0.1:14550", "--connect", "udpin://127.0.0.1:14551"],
         ["--count 509 is more than the 508 vehicles 2 networks"]),
        (["run", "--count", "2", "--mqtt-rate-hz", "2"], ["--mqtt-rate-hz needs --mqtt URL"]),
        (["run", "--count", "2", "--mqtt-password-file", "pw"], ["--mqtt-password-file needs"]),
        (["serve", "--count", "2", "--mqtt-ca", "ca.pem"], ["--mqtt-ca needs --mqtt URL"]),
        (["run", "--count", "2", "--forward-commands"], ["--forward-commands needs --forward"]),
    ],
)
def test_link_gcs_cross_option_errors(
    argv: list[str], needles: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert_one_line(*run_main(gcs.cli.main, argv, capsys), *needles)


def test_254_vehicles_per_network_pass_the_check() -> None:
    parser = gcs.cli.build_parser()
    one = parser.parse_args(["run", "--count", "254"])
    two = parser.parse_args(["run", "--count", "508", "--connect", "udpin://0.0.0.0:14550",
                             "--connect", "udpin://0.0.0.0:14551"])
    mqtt = parser.parse_args(["serve", "--count", "3", "--mqtt", "mqtt://127.0.0.1",
                              "--mqtt-rate-hz", "2"])
    assert [gcs.cli.check_run_options(a) for a in (one, two, mqtt)] == [None, None, None]
    assert gcs.cli.check_run_options(parser.parse_args(["run", "--count", "2"])) is None


def test_simulate_rate_must_still_divide_the_physics_rate(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--rate", "7"], capsys),
                    "must divide the physics rate")


def test_simulate_seeded_square_has_a_count_limit(capsys: pytest.CaptureFixture[str]) -> None:
    n = gcs_positions.MAX_SQUARE_COUNT + 1
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--count", str(n)], capsys),
                    f"--count {n}", "at most 300", "--positions")


# --- positions files (link-gcs simulate, link-demo, link-sim) ---

def write(path: Path, content: str | bytes) -> str:
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return str(path)


def test_simulate_refuses_a_long_file_unread(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    big = write(tmp_path / "big.json", "[" + "[0, 0], " * 200_000 + "[0, 0]]")  # 1.6 MB
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--positions", big, "--count", "2"],
                              capsys), big, "larger than 1 MiB")


def test_simulate_counts_entries_before_checking_their_spacing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    same_spot = write(tmp_path / "many.json", json.dumps([[0, 0]] * 5000))
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--positions", same_spot], capsys),
                    same_spot, "5000 entries, more than the 4096")
    three = write(tmp_path / "three.json", json.dumps([[0, 0]] * 3))
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--positions", three, "--count", "2"],
                              capsys), "--count 2 does not match the 3 positions", three)


BINARY = b"\xff\xfe[[0, 0], [5, 5]]"


def test_simulate_binary_positions_file_is_named(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path / "bin.json", BINARY)
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--positions", path], capsys),
                    f"positions file {path} is not UTF-8 text (byte 0xff at offset 0)")


def test_simulate_directory_as_positions_file(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert_one_line(*run_main(gcs.cli.main, ["simulate", "--positions", str(tmp_path)],
                              capsys), f"positions file {tmp_path} cannot be read")


# --- link-demo ---

@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (["--count", "0"], ["argument --count: must be at least 1", "(allowed: 1 to 254)"]),
        (["--count", "255"], ["argument --count: must be at most 254"]),
        (["--count", "abc"], ["argument --count: expected a whole number"]),
        (["--seed", "abc"], ["argument --seed"]),
        (["--speed", "nan"], ["argument --speed: must be a finite number"]),
        (["--loss", "150"], ["argument --loss: must be at most 100", "0 to 100 %"]),
        (["--rate", "1e9"], ["argument --rate"]),
        (["--k-gain", "-1"], ["argument --k-gain: K must not be negative"]),
        (["--mqtt-rate-hz", "2"], ["--mqtt-rate-hz needs --mqtt URL"]),
    ],
)
def test_link_demo_argument_errors(argv: list[str], needles: list[str],
                                   capsys: pytest.CaptureFixture[str]) -> None:
    status, err = run_main(gcs.demo.main, argv, capsys)
    assert err.startswith("link-demo: error: ")
    assert_one_line(status, err, *needles, "(see link-demo --help)")


@pytest.mark.parametrize(
    ("content", "extra", "needle"),
    [
        ("[[0, 0], [10, 0], [10.2, 0.1]]", [], "vehicles 2 and 3 start 0.22 m apart"),
        ("[[0, 0], [10, 0], [0, 10]]", ["--count", "2"], "--count 2 does not match the 3"),
        (json.dumps([[k, 0] for k in range(255)]), [], "255 entries, more than the 254"),
        ("[[0, 0], [1]]", [], "entry 1 (vehicle 2)"),
        ("[[0, 0], [1, 2", [], "not valid JSON"),
        (BINARY, [], "not UTF-8 text"),
    ],
)
def test_link_demo_checks_the_positions_file_before_the_fleet_starts(
    tmp_path: Path, content: str | bytes, extra: list[str], needle: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = write(tmp_path / "pos.json", content)
    status, err = run_main(gcs.demo.main, ["--positions", path, *extra], capsys)
    assert_one_line(status, err, needle, path)


def test_link_demo_missing_positions_file(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    missing = str(tmp_path / "none.json")
    assert_one_line(*run_main(gcs.demo.main, ["--positions", missing], capsys),
                    f"positions file {missing} not found")


# --- link-sim ---

def sim(*argv: str) -> list[str]:
    return ["fleet", "--count", "2", "--no-api-links", *argv]


@pytest.mark.parametrize(
    ("argv", "needles"),
    [
        (sim("--duration", "-1"), ["argument --duration: must not be negative"]),
        (sim("--duration", "0"), ["argument --duration: must be positive"]),
        (sim("--speed", "fast"), ["argument --speed: expected a number"]),
        (sim("--speed", "1e9"), ["argument --speed: must be at most 100", "or max"]),
        (sim("--capture-distance", "0"), ["argument --capture-distance: must be positive"]),
        (sim("--collision-radius", "1e308"), ["argument --collision-radius"]),
        (sim("--loss", "150"), ["argument --loss: must be at most 100"]),
        (sim("--latency-ms", "nan"), ["argument --latency-ms: must be a finite number"]),
        (["fleet", "--count", "255"], ["argument --count: must be at most 254"]),
        (["vehicle", "--instance", "254"], ["argument --instance: must be at most 253"]),
        (["fleet", "--count", "10", "--first-instance", "250"], ["sysids 251-260"]),
        (sim("--seed", "-1"), ["argument --seed: must be at least 0"]),
    ],
)
def test_link_sim_argument_errors(argv: list[str], needles: list[str],
                                  capsys: pytest.CaptureFixture[str]) -> None:
    status, err = run_main(vehicle_sim.cli.main, argv, capsys)
    assert err.startswith("link-sim: error: ")
    assert_one_line(status, err, *needles)


@pytest.mark.parametrize("flag", ["--gcs-host", "--bind", "--api-host"])
def test_link_sim_refuses_a_host_that_does_not_resolve(
    flag: str, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = socket.getaddrinfo
    asked: list[str] = []

    def resolve(host: str, *args: object, **kwargs: object) -> object:
        asked.append(host)
        if host.endswith(".invalid"):  # answered here: no DNS query leaves the machine
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return real(host, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(socket, "getaddrinfo", resolve)
    argv = ["fleet", "--count", "2", flag, "no.such.host.invalid"]
    assert_one_line(*run_main(vehicle_sim.cli.main, argv, capsys),
                    f"{flag} 'no.such.host.invalid': cannot resolve the address")
    assert "no.such.host.invalid" in asked


def test_link_sim_refuses_a_malformed_host_name(capsys: pytest.CaptureFixture[str]) -> None:
    assert_one_line(*run_main(vehicle_sim.cli.main, sim("--gcs-host", "a..b"), capsys),
                    "--gcs-host 'a..b': not a valid host name")


@pytest.mark.parametrize(
    ("content", "count", "needle"),
    [
        ("[[0, 0], [0, 0]]", 2, "rows 0 and 1 (sysids 1 and 2) start 0.00 m apart"),
        ("[[0, 0], [30, 4], [30.3, 4]]", 1, "rows 1 and 2 (sysids 2 and 3) start 0.30 m apart"),
        (BINARY, 2, "is not UTF-8 text (byte 0xff at offset 0)"),
        ("[" + "[0, 0], " * 200_000 + "[0, 0]]", 2, "larger than 1 MiB"),
        (json.dumps([[0, 0]] * 5000), 2, "5000 entries, more than 4096"),
        ("[[0, 0]]", 2, "has 1 entries; instances 0..1 need 2"),
    ],
)
def test_link_sim_positions_file(tmp_path: Path, content: str | bytes, count: int, needle: str,
                                 capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path / "pos.json", content)
    status, err = run_main(vehicle_sim.cli.main,
                           ["fleet", "--count", str(count), "--positions", path], capsys)
    assert_one_line(status, err, f"positions file {path}", needle)


def test_both_positions_modules_keep_one_spacing_rule() -> None:
    assert sim_positions.MIN_START_SEPARATION_M == gcs_positions.MIN_START_SEPARATION_M
    assert sim_positions.MAX_FILE_BYTES == gcs_positions.MAX_FILE_BYTES
    assert sim_positions.MAX_FILE_ENTRIES == gcs_positions.MAX_FILE_VEHICLES


# --- the console scripts (real runs: tests/integration/test_cli_console_scripts.py) ---

def test_installed_console_script_exists() -> None:
    assert shutil.which("link-gcs") or Path(sys.executable).with_name("link-gcs").exists()
