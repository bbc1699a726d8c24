"""`link-demo`: a simulated fleet and the ground station over real UDP on loopback, one command.

Once the station listens on a loopback port the OS chose (port 0, read back), it starts
`link-sim fleet` as a real subprocess (GCS channels only) sending there, waits for its ready line,
flies the linking mission with `link-gcs run`'s code against it, stops the fleet, writes the
run directory with its figures and prints where they are.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import AsyncIterator, Callable, Sequence
from pathlib import Path

from gcs import cli
from gcs.cli_config import config_toml, parse_with_config
from gcs.cli_options import MISSION_EXIT_MEANINGS
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.sim import PositionsError, load_positions
from gcs.station.runner import Edge, MissionRunner
from linkwire.argtypes import (
    OneLineParser,
    RangedInt,
    add_version_option,
    exit_status_epilog,
    range_help,
)

PROG = "link-demo"
#: 10x real time: the paper's 16 vehicles link in ~100 simulated seconds, ~15 s of wall time.
DEFAULT_SPEED = 10.0
DEFAULT_COUNT = 16
#: One network (one loopback port): MAVLink sysids 1-254.
COUNT = RangedInt(1, cli.MAX_SYSIDS_PER_NETWORK)
READY_TIMEOUT_S = 120.0  # the first run on a machine also compiles the vehicle kernel


def sim_command() -> list[str]:
    """`link-sim` beside this Python (the venv's console script), else the module."""
    exe = Path(sys.executable).with_name("link-sim")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("link-sim")
    return [found] if found else [sys.executable, "-m", "vehicle_sim.cli"]


class Fleet:
    """The `link-sim fleet` subprocess: started, waited for, and always stopped."""

    def __init__(self, argv: list[str]) -> None:
        self.argv = argv
        self.proc: subprocess.Popen[str] | None = None
        self.lines: list[str] = []
        #: What is said as it starts ("" says nothing).
        self.starting = ""

    async def start(self) -> None:
        """Start it and wait (without blocking the event loop) for its ready line."""
        self.proc = subprocess.Popen(
            self.argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True,
        )
        ready = threading.Event()

        def pump() -> None:
            assert self.proc is not None and self.proc.stdout is not None
            for line in self.proc.stdout:
                self.lines.append(line.rstrip())
                if " ready" in line:
                    ready.set()
            ready.set()

        threading.Thread(target=pump, daemon=True).start()
        deadline = time.monotonic() + READY_TIMEOUT_S
        while not ready.is_set() and time.monotonic() < deadline:
            await asyncio.sleep(0.05)
        if not ready.is_set() or self.proc.poll() is not None:
            last = self.lines[-1] if self.lines else "no output"
            self.stop()
            raise cli.UserError(f"link-sim fleet did not start: {last}")

    def edge(self, say: Callable[[str], None]) -> Edge:
        """The fleet as an edge of the mission: started once the station is listening (so
        that no vehicle socket can take the station's port first), stopped when it ends."""

        @contextlib.asynccontextmanager
        async def running(runner: MissionRunner) -> AsyncIterator[None]:
            try:
                # The station bound port 0: the OS chose it, the fleet is told which.
                port = runner.station.transport.local_port(0)
                self.argv += ["--gcs-port", str(port)]
                if self.starting:
                    say(self.starting)
                await self.start()
                say(self.lines[-1])
                yield
            finally:
                self.stop()

        return running

    def stop(self) -> None:
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(
        prog=PROG,
        description="Start a simulated fleet (link-sim) and fly the linking mission against it "
        "over real UDP on loopback; write the run directory and its figures.",
        epilog=exit_status_epilog(MISSION_EXIT_MEANINGS),
    )
    add_version_option(p, PROG)
    p.add_argument("--count", type=COUNT, default=None,
                   help=range_help("vehicles", COUNT,
                                       f"{DEFAULT_COUNT}, or the positions file's count"))
    p.add_argument("--seed", type=cli.SEED, default=1,
                   help=range_help("seed of the random start positions", cli.SEED, 1))
    p.add_argument("--positions", type=Path, default=None,
                   help="JSON array of [north_m, east_m] pairs; vehicle k is sysid k+1")
    p.add_argument("--speed", type=cli.SPEED, default=DEFAULT_SPEED,
                   help=range_help("simulated seconds per wall second", cli.SPEED,
                                       DEFAULT_SPEED))
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4",
                   help="the firmware the simulated vehicles behave as: px4 (default) or "
                   "ardupilot (ArduCopter SITL)")
    p.add_argument("--loss", type=cli.PERCENT, default=0.0, metavar="PCT",
                   help=range_help("packet loss on every vehicle link", cli.PERCENT, 0))
    cli.add_run_options(p, demo=True)
    return p


def run(args: argparse.Namespace) -> int:
    if args.positions is not None:  # the whole file is checked before the fleet starts
        try:
            start = load_positions(args.positions, count=args.count,
                                   max_count=cli.MAX_SYSIDS_PER_NETWORK)
        except PositionsError as exc:
            raise cli.UserError(str(exc)) from None
        args.count = start.shape[0]
    elif args.count is None:
        args.count = DEFAULT_COUNT
    out = args.out or cli.default_out("demo")
    old_files = cli.check_out(out, args.overwrite)  # before anything binds or starts
    argv = [*sim_command(), "fleet", "--count", str(args.count), "--seed", str(args.seed),
            "--speed", f"{args.speed:g}", "--autopilot", args.autopilot,
            "--gcs-local-base-port", "0", "--no-api-links", "--stop-with-parent"]
    if args.positions is not None:
        argv += ["--positions", str(args.positions)]
    if args.loss:
        argv += ["--loss", f"{args.loss:g}"]
    if args.signing_key is not None:
        argv += ["--signing-key", str(args.signing_key)]
    endpoint = Endpoint(EndpointMode.LISTEN, "127.0.0.1", 0)  # the fleet starts once it listens
    cfg = cli.run_config_from(args, [endpoint], args.speed, out)
    cli.claim_out(out, old_files)
    fleet = Fleet(argv)
    say = (lambda _text: None) if args.quiet else (lambda text: print(text, flush=True))
    # Said when the fleet starts: after the run directory took its first summary (a full disk
    # fails before any vehicle starts) and the station listens.
    fleet.starting = (f"{PROG}: starting {args.count} simulated {args.autopilot.upper()} "
                      f"vehicles at {args.speed:g}x")
    try:
        status = cli.fly_over_mavlink(cfg, args, extra_edges=[fleet.edge(say)])
    finally:
        fleet.stop()
    if not args.quiet and fleet.lines:
        print(fleet.lines[-1], flush=True)
    if status == cli.EXIT_OK and not args.quiet:
        figures = sorted(out.glob("fig*.png"))
        if figures:
            print(f"figures: {', '.join(str(f) for f in figures)}")
    return status


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parse_with_config(parser, argv, {None: parser})
    problem = cli.check_run_options(args)
    if problem:
        parser.error(problem)
    if args.print_config:
        sys.stdout.write(config_toml(parser, args))
        return cli.EXIT_OK
    return cli.guarded(PROG, lambda: run(args))


if __name__ == "__main__":
    sys.exit(main())
