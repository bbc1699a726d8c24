"""`link-gcs`: the ground station's command line.

Subcommands:
- `simulate`: the paper's experiment in process (no network), writing a run directory;
- `report DIR`: redraw a run directory's figures from its recorded data.

Every user error ends in one line on stderr and exit status 2; an interrupted run exits 130.
No traceback reaches the user unless LINK_DEBUG=1 is set.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from gcs.guidance import GuidanceParams
from gcs.mission import EventKind, MissionEvent
from gcs.report.rundir import (
    RunData,
    RunDirError,
    build_summary,
    load_run_dir,
    write_run_dir,
)
from gcs.sim import InProcessConfig, PositionsError, load_positions, random_positions
from gcs.sim.inprocess import run_inprocess

PROG = "link-gcs"
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UserError(Exception):
    """A problem the user can fix; printed as one line."""


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def _add_guidance_options(p: argparse.ArgumentParser) -> None:
    d = GuidanceParams()
    g = p.add_argument_group("guidance (paper Table 1 defaults)")
    g.add_argument("--wa", type=_finite_float, default=d.Wa, help="attraction weight W_a")
    g.add_argument("--wr", type=_finite_float, default=d.Wr, help="repulsion weight W_r")
    g.add_argument("--wf", type=_finite_float, default=d.Wf, help="flock-centring weight W_f")
    g.add_argument("--k-gain", type=_finite_float, default=d.K, help="descent gain K")
    g.add_argument("--delta-m", type=_finite_float, default=d.delta, help="linking distance")
    g.add_argument("--max-speed-m-s", type=_finite_float, default=None,
                   help="clamp commanded speed (off by default, as in the paper)")


def _guidance_from(args: argparse.Namespace) -> GuidanceParams:
    try:
        return GuidanceParams(
            Wa=args.wa, Wr=args.wr, Wf=args.wf, K=args.k_gain, delta=args.delta_m,
            speed_limit_m_s=args.max_speed_m_s,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG, description="Link! fleet ground station: potential-field in-flight linking."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="fly the linking mission in process (the paper's Section IV experiment)",
        description="Fly the whole linking mission on the in-process backend: every vehicle "
        "runs the paper's vehicle model, the guidance runs at --rate. Writes a run directory.",
    )
    sim.add_argument("--count", type=_positive_int, default=None,
                     help="number of vehicles (default 16, or the positions file's count)")
    sim.add_argument("--seed", type=int, default=1, help="seed of the random start positions")
    sim.add_argument("--positions", type=Path, default=None,
                     help="JSON array of [north_m, east_m] pairs; vehicle k is id k+1")
    sim.add_argument("--out", type=Path, default=None, help="run directory (default runs/sim-*)")
    sim.add_argument("--rate", type=_finite_float, default=20.0, help="guidance rate, Hz")
    sim.add_argument("--altitude-m", type=_finite_float, default=10.0, help="common altitude")
    sim.add_argument("--phase-timeout-s", type=_finite_float, default=600.0,
                     help="simulated seconds a phase may take before the mission aborts")
    sim.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    sim.add_argument("--quiet", action="store_true", help="print only the final line")
    _add_guidance_options(sim)

    rep = sub.add_parser("report", help="redraw the figures of a run directory")
    rep.add_argument("run_dir", type=Path, help="a run directory written by simulate or run")
    return parser


def _progress_printer(quiet: bool) -> Callable[[MissionEvent], None]:

    def on_event(event: MissionEvent) -> None:
        if quiet:
            return
        d = event.details
        if event.kind is EventKind.PHASE_STARTED:
            print(f"[{event.t_s:7.1f} s] phase {d['phase']}/{d['of']}: "
                  f"{len(d['agents'])} agents, {len(d['pairs'])} pair(s)", flush=True)
        elif event.kind is EventKind.PAIR_LINKED:
            a, b = d["pair"]
            print(f"[{event.t_s:7.1f} s]   linked {a} + {b} at {d['distance_m'] * 100:.1f} cm",
                  flush=True)
        elif event.kind is EventKind.PHASE_COMPLETED:
            print(f"[{event.t_s:7.1f} s] phase {d['phase']} complete in {d['duration_s']:.1f} s",
                  flush=True)
        elif event.kind is EventKind.COLLISION:
            print(f"[{event.t_s:7.1f} s] COLLISION: vehicles {d['vehicles']} closer than "
                  f"{d['radius_m']} m", flush=True)
        elif event.kind is EventKind.MISSION_ABORTED:
            print(f"[{event.t_s:7.1f} s] mission aborted: {d['reason']}", flush=True)

    return on_event


def _draw(run: RunData) -> list[Path]:
    # Imported here so that matplotlib loads only when figures are drawn (fast CLI start).
    from gcs.report.figures import draw_all  # noqa: PLC0415

    return draw_all(run)


def cmd_simulate(args: argparse.Namespace) -> int:
    params = _guidance_from(args)
    try:
        if args.positions is not None:
            start = load_positions(args.positions)
            if args.count is not None and args.count != start.shape[0]:
                raise UserError(
                    f"--count {args.count} does not match the {start.shape[0]} positions in "
                    f"{args.positions}"
                )
        else:
            start = random_positions(16 if args.count is None else args.count, args.seed)
        config = InProcessConfig(
            guidance=params,
            altitude_m=args.altitude_m,
            rate_hz=args.rate,
            phase_timeout_s=args.phase_timeout_s,
        )
    except (PositionsError, ValueError) as exc:
        raise UserError(str(exc)) from None
    out = args.out or Path("runs") / time.strftime("sim-%Y%m%d-%H%M%S")
    n = start.shape[0]
    source = f"positions from {args.positions}" if args.positions else f"seed {args.seed}"
    if not args.quiet:
        print(f"{PROG} simulate: {n} vehicles ({source}), guidance {config.rate_hz:g} Hz, "
              f"physics {config.vehicle.physics_rate_hz:g} Hz, in process", flush=True)
    record = run_inprocess(start, config, on_event=_progress_printer(args.quiet),
                           seed=None if args.positions else args.seed)
    ctrl = record.controller
    assert ctrl is not None
    meta = {
        "backend": record.backend,
        "seed": record.seed,
        "positions_file": str(args.positions) if args.positions else None,
        "start_positions_ne_m": start.round(4).tolist(),
        "altitude_m": config.altitude_m,
        "rate_hz": config.rate_hz,
        "wall_time_s": round(record.wall_time_s, 3),
        "vehicle": config.vehicle.as_dict(),
    }
    summary = build_summary(ctrl, record.events, record.samples, record.sim_time_s, meta)
    try:
        write_run_dir(out, summary, record.events, record.samples)
        figures = [] if args.no_figures else _draw(load_run_dir(out))
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    drawn = f", {len(figures)} figures" if figures else ""
    if summary["linked"]:
        sep = summary["min_nonmate_separation_m"]
        sep_text = f", closest non-mates {sep:.2f} m" if sep is not None else ""
        print(f"linked: {n} vehicles in {len(summary['phases'])} phase(s), "
              f"{summary['total_time_s']:.1f} s simulated in {record.wall_time_s:.1f} s wall"
              f"{sep_text}, {summary['collisions']} collision(s)")
        print(f"run directory: {out} (summary.json, events.jsonl, trace.jsonl{drawn})")
        return EXIT_OK
    print(f"{PROG}: mission not linked: {summary['abort_reason']} (run directory: {out})",
          file=sys.stderr)
    return EXIT_FAILED


def cmd_report(args: argparse.Namespace) -> int:
    try:
        run = load_run_dir(args.run_dir)
        figures = _draw(run)
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise UserError(f"{args.run_dir}: the recorded data is incomplete ({exc})") from None
    if not figures:
        print(f"{args.run_dir}: no phase was flown, nothing to draw")
    for path in figures:
        print(path)
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    handlers = {"simulate": cmd_simulate, "report": cmd_report}
    try:
        return handlers[args.command](args)
    except UserError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get("LINK_DEBUG") == "1":
            raise
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc} "
              "(set LINK_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
