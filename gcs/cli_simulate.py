"""`link-gcs simulate` and `link-gcs report`: the paper's experiment in process (gcs.sim, no
network), writing a run directory; and the figures of a run directory redrawn from its
recorded data (and, with --split-tlog, its tlog split per vehicle).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from gcs.cli_base import EXIT_OK, PROG, UserError, say
from gcs.cli_options import guidance_from
from gcs.cli_outdir import (
    check_out,
    claim_out,
    default_out,
    draw_figures,
    report_outcome,
    write_outputs,
)
from gcs.report.console import progress_printer
from gcs.report.rundir import SUMMARY, TLOG, RunDirError, load_run_dir
from gcs.report.tlogsplit import TlogSplitError, split_tlog
from gcs.sim import InProcessConfig, PositionsError, load_positions, random_positions
from gcs.sim.inprocess import run_inprocess


def cmd_simulate(args: argparse.Namespace) -> int:
    """`simulate`: the start positions, the in-process mission, the run directory."""
    params = guidance_from(args)
    try:
        if args.positions is not None:
            start = load_positions(args.positions, count=args.count)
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
    out = args.out or default_out("sim")
    claim_out(out, check_out(out, args.overwrite))
    n = start.shape[0]
    source = f"positions from {args.positions}" if args.positions else f"seed {args.seed}"
    if not args.quiet:
        print(f"{PROG} simulate: {n} vehicles ({source}), guidance {config.rate_hz:g} Hz, "
              f"physics {config.vehicle.physics_rate_hz:g} Hz, in process", flush=True)
    record = run_inprocess(start, config, on_event=progress_printer(args.quiet, say),
                           seed=None if args.positions else args.seed)
    ctrl = record.controller
    assert ctrl is not None
    meta: dict[str, Any] = {
        "backend": record.backend,
        "seed": record.seed,
        "positions_file": str(args.positions) if args.positions else None,
        "start_positions_ne_m": start.round(4).tolist(),
        "altitude_m": config.altitude_m,
        "rate_hz": config.rate_hz,
        "wall_time_s": round(record.wall_time_s, 3),
        "vehicle": config.vehicle.as_dict(),
    }
    summary = write_outputs(out, ctrl, record.events, record.samples, record.sim_time_s,
                            meta=meta, figures=not args.no_figures)
    return report_outcome(summary, out, record.wall_time_s)


def cmd_report(args: argparse.Namespace) -> int:
    """`report DIR`: redraw the figures (with --split-tlog, first write one tlog per vehicle);
    say what the record lacks."""
    if getattr(args, "split_tlog", False):
        split_report(args.run_dir)
    try:
        run = load_run_dir(args.run_dir)
        figures = draw_figures(run)
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(f"{args.run_dir}: the recorded data is incomplete ({exc!r})") from None
    notes = list(run.notes)
    if run.summary.get("state") == "in_progress":
        notes.insert(0, "the run did not finish (summary state in_progress, the station "
                     "stopped mid-run?)")
    if not figures:
        notes.append("no phase was flown, nothing to draw" if not run.summary["phases"]
                     else "no guidance tick was recorded, nothing to draw")
    if notes:
        print(f"{args.run_dir}: {'; '.join(notes)}")
    for path in figures:
        print(path)
    return EXIT_OK


def split_report(run_dir: Path) -> None:
    """`report DIR --split-tlog`: one tlog per vehicle, each named with its frame count."""
    tlog = run_dir / TLOG
    if not tlog.is_file():
        raise UserError(f"{run_dir} has no {TLOG} (only runs over MAVLink record one)")
    try:
        split = split_tlog(tlog)
    except TlogSplitError as exc:
        raise UserError(str(exc)) from None
    unread = (f"; the last {split.unread_bytes} bytes are no whole record, not read"
              if split.unread_bytes else "")
    say(f"{tlog}: {split.records} frames, {len(split.files)} vehicles{unread}")
    shared = _shared_sysids(run_dir)
    for sysid, (path, frames) in split.files.items():
        also = (f"; vehicles {', '.join(map(str, shared[sysid]))} share it: the tlog records "
                "no network" if len(shared.get(sysid, [])) > 1 else "")
        say(f"{path} ({frames} frames{also})")


def _shared_sysids(run_dir: Path) -> dict[int, list[int]]:
    """sysid -> the vehicle ids that have it, from summary.json's `vehicle_identities` (empty
    when the summary is missing or has none)."""
    try:
        identities = json.loads((run_dir / SUMMARY).read_text()).get("vehicle_identities")
        by_sysid: dict[int, list[int]] = {}
        for vid, who in dict(identities or {}).items():
            by_sysid.setdefault(int(who["sysid"]), []).append(int(vid))
    except (OSError, ValueError, TypeError, KeyError, AttributeError):
        return {}
    return {sysid: sorted(ids) for sysid, ids in by_sysid.items()}
