"""`link-gcs test FILE...`: fly scenario files without pytest (docs/scenario-files.md).

A FILE may be a directory: the `*.scenario.toml` files under it, in name order. Every file is
read and checked before anything flies; a bad one is one line on stderr naming the file and
the key, and nothing flies (exit 2). Then each scenario flies, on the virtual clock unless
`--link-speed X` (the wall clock at X times real time), into its own run directory under
`--out` (default runs/test-<stamp>/), and gets one line: PASS, FAIL and the expectations it
missed, or SKIP and why. With `--connect URL...` (and `--count N`, default each scenario's
fleet count) the station flies the vehicles there instead (real SITL or vehicles, in real
time, the station's progress lines shown); a scenario with faults is skipped, since only
link-sim can inject them. Exit 0 when every scenario passed (or was skipped), 1 when one
missed an expectation.

gcs.cli imports this module only when the command runs, so the station does not import
linktest.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from gcs.cli_base import EXIT_FAILED, EXIT_OK, EXIT_USAGE, PROG, UserError, say
from gcs.cli_outdir import default_out
from gcs.mavlink.urls import UrlError, parse_url
from gcs.option_ranges import MAX_SYSIDS_PER_NETWORK
from linktest.scenario import load_scenario
from linktest.scenario_run import run_scenario
from linktest.scenario_spec import SUFFIX, Scenario, ScenarioError, ScenarioResult


def cmd_test(args: argparse.Namespace) -> int:
    """The command's body: its exit status."""
    connect: list[str] = args.connect or []
    _check_connect(connect, args.count, args.speed)
    scenarios: list[Scenario] = []
    bad: list[ScenarioError] = []
    for path in _files(args.files, bad):
        try:
            scenarios.append(load_scenario(path, str(path)))
        except ScenarioError as exc:
            bad.append(exc)
    for problem in bad:
        print(f"{PROG}: error: {problem}", file=sys.stderr, flush=True)
    if bad:
        return EXIT_USAGE
    root: Path = args.out if args.out is not None else default_out("test")
    dirs = _run_dirs(root, scenarios)
    failed = skipped = 0
    for scenario, out in zip(scenarios, dirs, strict=True):
        started = time.perf_counter()
        # Real vehicles fly for minutes: the station's own lines show how far it got.
        result = run_scenario(scenario, out, speed=args.speed, connect=connect,
                              count=args.count, say=say if connect and not args.quiet else None)
        line = _line(result, time.perf_counter() - started)
        if result.skipped is not None:
            skipped += 1
        elif not result.passed:
            failed += 1
        if not args.quiet or not (result.passed or result.skipped):
            say(line)
    if not args.quiet:
        passed = len(scenarios) - failed - skipped
        say(f"{len(scenarios)} scenario{'s' if len(scenarios) != 1 else ''}: {passed} passed, "
            f"{failed} failed, {skipped} skipped (run directories in {root})")
    return EXIT_FAILED if failed else EXIT_OK


def _check_connect(connect: list[str], count: int | None, speed: float | None) -> None:
    """--connect's URLs and its company, refused in one line before anything flies."""
    if count is not None and not connect:
        raise UserError("--count needs --connect URL (link-sim flies each scenario's count)")
    if connect and speed is not None:
        raise UserError("--link-speed is link-sim's pace; --connect flies in real time")
    for url in connect:
        try:
            parse_url(url)
        except UrlError as exc:
            raise UserError(f"--connect: {exc}") from None
    if count is not None and count > MAX_SYSIDS_PER_NETWORK * len(connect):
        raise UserError(f"--count {count}: at most {MAX_SYSIDS_PER_NETWORK} vehicles per "
                        "--connect URL (a network's sysids)")


def _files(given: list[Path], bad: list[ScenarioError]) -> list[Path]:
    """The files given, a directory standing for the scenario files under it."""
    out: list[Path] = []
    for path in given:
        if not path.is_dir():
            out.append(path)
            continue
        found = sorted(path.rglob(f"*{SUFFIX}"))
        if not found:
            bad.append(ScenarioError(str(path), "", f"a directory without *{SUFFIX} files"))
        out.extend(found)
    return out


def _run_dirs(root: Path, scenarios: list[Scenario]) -> list[Path]:
    """ROOT/<scenario name> each (-2, -3 after a name met twice); refused if one exists."""
    out: list[Path] = []
    for s in scenarios:
        d, k = root / s.name, 2
        while d in out:
            d, k = root / f"{s.name}-{k}", k + 1
        if d.exists():
            raise UserError(f"--out {root}: {d.name} exists already (an earlier run): "
                            "give another --out")
        out.append(d)
    return out


def _line(result: ScenarioResult, wall_s: float) -> str:
    file = result.scenario.file
    if result.skipped is not None:
        return f"SKIP {file}: {result.skipped}"
    if not result.passed:
        return f"FAIL {file}: {'; '.join(result.failures)} ({wall_s:.1f} s)"
    o = result.outcome
    assert o is not None
    lost = f", lost {', '.join(map(str, o.lost_vehicles))}" if o.lost_vehicles else ""
    return (f"PASS {file}: {o.verdict}, {len(o.phases)} phase{'s' if len(o.phases) != 1 else ''}"
            f" in {o.total_time_s:g} simulated s{lost} ({wall_s:.1f} s)")
