"""Where a `link-gcs` command writes, and what it says at the end: the default run directory
(`default_out`), the refusal of an --out that holds an earlier run or that no run should
write into (`check_out`, before anything binds or flies) and its clearing (`claim_out`, once
the other options are checked), the final run directory and figures (`write_outputs`, which
never fails for a file the disk refuses: the mission has flown), and the outcome's last
lines with the exit status (`report_outcome`: the verdict's, whatever could be recorded).
gcs.report.rundir makes the decisions; this turns them into one-line user errors.
"""

from __future__ import annotations

import contextlib
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs.cli_base import EXIT_FAILED, EXIT_OK, PROG, UserError, warn
from gcs.mavlink.tlog import os_reason
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.mission.verdict import EXIT_STATUS, RunOutcome
from gcs.report.recorder import RunRecorder, in_progress_summary
from gcs.report.rundir import (
    EVENTS,
    FIGURES,
    SUMMARY,
    TLOG,
    TRACE,
    RunData,
    RunDirError,
    build_summary,
    check_run_dir,
    clear_run_dir,
    load_run_dir,
    sample_to_json,
)


def default_out(prefix: str) -> Path:
    """runs/PREFIX-YYYYmmdd-HHMMSS, with -2, -3 ... after it when that one exists (two runs
    started within one second)."""
    base = Path("runs") / time.strftime(f"{prefix}-%Y%m%d-%H%M%S")
    out, k = base, 2
    while out.exists():
        out, k = base.with_name(f"{base.name}-{k}"), k + 1
    return out


def check_out(out: Path, overwrite: bool) -> list[Path]:
    """Refuse an --out that would replace an earlier run (unless --overwrite) or that no run
    should write into (a file, under a file, /, the home directory), in one line; the old
    run's files to remove (`claim_out`) once the other options are checked."""
    try:
        return check_run_dir(out, overwrite=overwrite)
    except RunDirError as exc:
        raise UserError(str(exc)) from None


def claim_out(out: Path, old_files: list[Path]) -> None:
    """Remove the earlier run's files that `check_out` listed (--overwrite)."""
    try:
        clear_run_dir(out, old_files)
    except RunDirError as exc:
        raise UserError(str(exc)) from None


def draw_figures(run: RunData) -> list[Path]:
    """Draw a run directory's figures; their paths."""
    # Imported here so that matplotlib loads only when figures are drawn (fast CLI start).
    from gcs.report.figures import draw_all  # noqa: PLC0415

    return draw_all(run)


def write_outputs(
    out: Path,
    ctrl: LinkingController,
    events: list[MissionEvent],
    samples: list[TickSample],
    total_time_s: float,
    *,
    meta: dict[str, Any],
    figures: bool,
    recorder: RunRecorder | None = None,
    warn: Callable[[str], None] = warn,
) -> dict[str, Any]:
    """Write the run directory (the rest of the events and samples `recorder` has not seen,
    then the final summary; a new recorder when none) and (unless told not to) draw its
    figures; returns the summary.

    The mission has flown: nothing here raises for a file that cannot be written (a full
    disk, a read-only or vanished directory). Each such file is warned about once (`warn`)
    and named in the summary's `incomplete` (with its reason in `recording_errors`);
    summary.json itself is in the returned summary's `incomplete` when it could not be
    written (`report_outcome` then prints the verdict instead)."""
    summary = build_summary(ctrl, events, samples, total_time_s, meta)
    if recorder is None:
        recorder = RunRecorder(out, warn=warn)
        try:
            recorder.open(in_progress_summary(list(summary["vehicles"]), meta))
        except RunDirError as exc:  # no file of the run could be started
            for name in (EVENTS, TRACE):
                recorder.failures.setdefault(name, str(exc))
            recorder.record_failure(SUMMARY, str(exc))
    recorder.extend_events(events)
    recorder.extend_samples(samples)
    recorder.close()
    _final_summary(recorder, summary)
    summary["figures"] = []
    if figures:
        try:
            run = (load_run_dir(out) if not recorder.failures
                   else RunData(out, summary, [e.to_json() for e in events],
                                [sample_to_json(s) for s in samples]))
            summary["figures"] = [p.name for p in draw_figures(run)]
        except (OSError, RunDirError) as exc:
            recorder.record_failure(FIGURES, f"cannot draw the figures into {out}: "
                                             f"{os_reason(exc)}")
            _final_summary(recorder, summary)
    return summary


def _final_summary(recorder: RunRecorder, summary: dict[str, Any]) -> None:
    """Write the final summary with what is incomplete so far (summary.json, when it cannot
    be written, is added to the returned `incomplete` only)."""
    summary.pop("figures", None)
    summary["incomplete"] = [n for n in recorder.incomplete if n != SUMMARY]
    summary["recording_errors"] = {n: line for n, line in recorder.failures.items()
                                   if n != SUMMARY}
    with contextlib.suppress(RunDirError):  # the recorder warned and keeps it
        recorder.summary(summary)
    summary["incomplete"] = recorder.incomplete
    summary["recording_errors"] = dict(recorder.failures)


#: What the verdict line on stdout holds when summary.json could not be written.
VERDICT_KEYS = ("linked", "outcome", "reasons", "final_ensemble", "vehicles", "total_time_s",
                "collisions", "incomplete")


def report_outcome(summary: dict[str, Any], out: Path, wall_time_s: float) -> int:
    """The last lines a user reads: what happened and where the files are. The exit status is
    the verdict's (gcs.mission.verdict): 0 linked, 3 partial (the lost vehicles named), 4
    collided (the pairs named), 1 failed; `linked` alone never decides it."""
    incomplete = list(summary.get("incomplete") or [])
    files = [name for name in (SUMMARY, EVENTS, TRACE) if name not in incomplete]
    if TLOG not in incomplete and (out / TLOG).exists():
        files.append(TLOG)
    _say_incomplete(summary, incomplete, out)
    drawn = f", {len(summary['figures'])} figures" if summary.get("figures") else ""
    n = len(summary["vehicles"])
    outcome = RunOutcome(summary.get("outcome", RunOutcome.FAILED.value))
    sep = summary["min_nonmate_separation_m"]
    sep_text = f", closest non-mates {sep:.2f} m" if sep is not None else ""
    if outcome is RunOutcome.LINKED and summary["linked"]:
        print(f"linked: {n} vehicles in {len(summary['phases'])} phase(s), "
              f"{summary['total_time_s']:.1f} s simulated in {wall_time_s:.1f} s wall"
              f"{sep_text}, {summary['collisions']} collision(s)")
        print(f"run directory: {out} ({', '.join(files)}{drawn})", flush=True)
        return EXIT_OK
    reasons = "; ".join(summary.get("reasons") or []) or summary.get("error") or summary[
        "abort_reason"] or "not linked"
    if outcome is RunOutcome.COLLIDED:
        print(f"{PROG}: COLLISION, not linked: {reasons} ({len(summary['phases'])} phase(s), "
              f"{summary['collisions']} collision(s); run directory: {out})", file=sys.stderr,
              flush=True)
        return EXIT_STATUS[RunOutcome.COLLIDED]
    if outcome is RunOutcome.PARTIAL:
        print(f"{PROG}: PARTIAL, not linked: {reasons} ({len(summary['phases'])} phase(s), "
              f"{summary['collisions']} collision(s); run directory: {out})", file=sys.stderr,
              flush=True)
        return EXIT_STATUS[RunOutcome.PARTIAL]
    print(f"{PROG}: mission not linked: {reasons} (run directory: {out})", file=sys.stderr,
          flush=True)
    return EXIT_FAILED


def _say_incomplete(summary: dict[str, Any], incomplete: list[str], out: Path) -> None:
    """On stdout: which records are incomplete, and the verdict itself (one JSON line) when
    summary.json could not be written."""
    if not incomplete:
        return
    print(f"recording incomplete in {out}: {', '.join(incomplete)} (the mission was flown "
          "to its end; each file's reason was said when it failed)", flush=True)
    if SUMMARY in incomplete:
        verdict = {key: summary.get(key) for key in VERDICT_KEYS}
        print(f"summary.json could not be written; the verdict: {json.dumps(verdict)}",
              flush=True)
