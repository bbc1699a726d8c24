"""Writing and reading a run directory.

Files (the contract in docs/architecture.md, plus trace.jsonl, which is this project's):
- summary.json: linked, vehicles, phases (index, start_t_s, duration_s, agents, mates, pairs,
  unmated), total_time_s, min_nonmate_separation_m, collisions, final_potential, and the
  parameters of the run;
- events.jsonl: one mission event a line;
- trace.jsonl: one guidance tick a line (phase, agent positions, potentials, pair distances,
  velocity commands), enough to redraw every figure (`link-gcs report DIR`).
"""

from __future__ import annotations

import contextlib
import fnmatch
import json
import math
import os
import secrets
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.mission.events import EventKind, PairLinked, PhaseStarted
from gcs.mission.verdict import RunOutcome, judge_run

SUMMARY = "summary.json"
EVENTS = "events.jsonl"
TRACE = "trace.jsonl"
TLOG = "telemetry.tlog"
#: The per-vehicle tlogs `link-gcs report --split-tlog` writes (gcs.report.tlogsplit).
SPLIT_TLOGS = "telemetry.sysid-*.tlog"
#: The figures (fig*.png) as one record, in summary.json's `incomplete`.
FIGURES = "figures"
#: The recorder's temporary summaries (written, fsynced, then renamed onto summary.json).
SUMMARY_TMP_PREFIX, SUMMARY_TMP_SUFFIX = ".summary.json.", ".tmp"
#: What a run writes into its directory, and so all that --overwrite may remove.
RUN_FILE_PATTERNS = (SUMMARY, EVENTS, TRACE, TLOG, SPLIT_TLOGS, "fig*.png",
                     f"{SUMMARY_TMP_PREFIX}*{SUMMARY_TMP_SUFFIX}")


class RunDirError(ValueError):
    """A run directory that cannot be read; the message is one line."""


def _rounded(values: np.ndarray[Any, Any], digits: int = 5) -> Any:
    return np.round(values, digits).tolist()


def sample_to_json(sample: TickSample) -> dict[str, Any]:
    return {
        "t_s": round(sample.t_s, 4),
        "phase": sample.phase,
        "pos_ne_m": _rounded(sample.agent_pos_ne_m, 4),
        "potential": [float(f"{v:.6g}") for v in sample.agent_potential],
        "pair_distance_m": _rounded(sample.pair_distance_m, 5),
        "vel_cmd_ne_m_s": _rounded(sample.agent_vel_cmd_ne_m_s, 4),
    }


#: The events that end the linking phases.
_LINKING_ENDS = frozenset({EventKind.MISSION_COMPLETED, EventKind.MISSION_ABORTED})


def linking_time_s(events: Sequence[MissionEvent], samples: Sequence[TickSample]) -> float:
    """summary.json's `total_time_s`: simulated seconds from the mission's first guidance tick
    (its `mission_started`) to its end (`mission_completed` or `mission_aborted`), a tick that
    steered no vehicle included; a mission not ended yet counts to its last tick's sample, one
    whose phases never began 0."""
    start_s = next((e.t_s for e in events if e.kind is EventKind.MISSION_STARTED), None)
    if start_s is None:
        return 0.0
    end_s = next((e.t_s for e in reversed(events) if e.kind in _LINKING_ENDS), None)
    if end_s is None:
        end_s = samples[-1].t_s if samples else start_s
    return max(0.0, end_s - start_s)


def build_summary(
    controller: LinkingController,
    events: Sequence[MissionEvent],
    samples: Sequence[TickSample],
    total_time_s: float,
    meta: dict[str, Any],
) -> dict[str, Any]:
    """summary.json's content from the controller's history and the recorded events."""
    plan = controller.plan
    starts = {e.phase: e.t_s for e in events if isinstance(e, PhaseStarted)}
    phases = []
    for phase, duration, paused in zip(plan.history, controller.phase_durations_s,
                                       controller.phase_paused_s, strict=False):
        phases.append(
            {
                "index": phase.index,
                "start_t_s": round(starts.get(phase.index, math.nan), 4),
                "duration_s": round(duration, 4),
                "paused_s": round(paused, 4),
                "agents": [list(a) for a in phase.agents],
                "mates": list(phase.mates),
                "pairs": phase.pairs_as_ensembles(),
                "unmated": [list(phase.agents[i]) for i in phase.unmated],
            }
        )
    if plan.phase is not None:  # an unfinished phase (the mission aborted)
        phase = plan.phase
        phases.append(
            {
                "index": phase.index,
                "start_t_s": round(controller.phase_started_t_s, 4),
                "duration_s": None,
                "paused_s": round(controller.paused_s, 4),
                "agents": [list(a) for a in phase.agents],
                "mates": list(phase.mates),
                "pairs": phase.pairs_as_ensembles(),
                "unmated": [list(phase.agents[i]) for i in phase.unmated],
            }
        )
    final_potential = float(samples[-1].agent_potential.max()) if samples else 0.0
    min_sep = controller.min_nonmate_separation_m
    verdict = judge_run(controller, meta)
    # The vehicles' own collision reports count too (docs/run-directory.md).
    reported = int(meta.get("collisions_reported_by_vehicles", 0))
    return {
        "linked": verdict.linked,
        "outcome": verdict.outcome.value,
        "reasons": verdict.reasons,
        "final_ensemble": verdict.final_ensemble,
        "state": controller.state.value,
        "abort_reason": controller.abort_reason,
        "vehicles": list(plan.vehicle_ids),
        "phases": phases,
        "phases_expected": plan.total_phases,
        "total_time_s": round(total_time_s, 4),
        "min_nonmate_separation_m": round(min_sep, 4) if math.isfinite(min_sep) else None,
        "collisions": max(controller.collisions, reported),
        "collisions_by_source": {"station": controller.collisions, "vehicles": reported},
        "collision_radius_m": controller.collision_radius_m,
        "final_potential": final_potential,
        "guidance": controller.params.as_dict(),
        "links": links_of(events),
        **meta,
    }


def links_of(events: Sequence[MissionEvent]) -> list[dict[str, Any]]:
    """summary.json's `links`: every pair linked, in order, how (`by`: distance, latch,
    standoff) and at what estimated distance; a standoff's `separation_m` too."""
    out: list[dict[str, Any]] = []
    for e in events:
        if isinstance(e, PairLinked):
            link: dict[str, Any] = {"phase": e.phase, "pair": e.pair, "by": e.by,
                                    "distance_m": round(e.distance_m, 4)}
            if e.separation_m is not None:
                link["separation_m"] = round(e.separation_m, 4)
            out.append(link)
    return out


def unflown_summary(vehicles: Sequence[int], *, state: str, outcome: str, reasons: list[str],
                    abort_reason: str | None, meta: dict[str, Any]) -> dict[str, Any]:
    """summary.json's required keys for a run that flew no phase (yet): nothing linked."""
    return {
        "linked": False,
        "outcome": outcome,
        "reasons": reasons,
        "final_ensemble": [],
        "state": state,
        "abort_reason": abort_reason,
        "vehicles": list(vehicles),
        "phases": [],
        "phases_expected": None,
        "total_time_s": 0.0,
        "min_nonmate_separation_m": None,
        "collisions": 0,
        **meta,
    }


def build_failed_summary(
    vehicles: Sequence[int], events: Sequence[MissionEvent], error: str, meta: dict[str, Any]
) -> dict[str, Any]:
    """The summary of a mission that ended before its linking phases (a preflight timeout, a
    refused arm ...): the same required keys, nothing linked, the reason."""
    return unflown_summary(vehicles, state="failed", outcome=RunOutcome.FAILED.value,
                           reasons=[error], abort_reason=error,
                           meta={"events": len(events), **meta})


def write_run_dir(
    out_dir: str | Path,
    summary: dict[str, Any],
    events: Iterable[MissionEvent],
    samples: Iterable[TickSample],
) -> Path:
    """Write summary.json, events.jsonl and trace.jsonl; returns the directory."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        with (out / EVENTS).open("w", encoding="utf-8") as f:
            for event in events:
                f.write(json.dumps(event.to_json()) + "\n")
        with (out / TRACE).open("w", encoding="utf-8") as f:
            for sample in samples:
                f.write(json.dumps(sample_to_json(sample)) + "\n")
    except OSError as exc:
        raise RunDirError(f"cannot write run directory {out}: {exc.strerror or exc}") from None
    return out


def write_json_atomic(path: Path, data: dict[str, Any]) -> None:
    """Replace `path` with `data` as indented JSON so that a reader (or a crash) sees the old
    file or the new one, never a part: a temporary file in the same directory, fsynced, then
    renamed over it. Raises OSError."""
    text = json.dumps(data, indent=2) + "\n"
    name = f"{SUMMARY_TMP_PREFIX}{os.getpid()}.{secrets.token_hex(4)}{SUMMARY_TMP_SUFFIX}"
    tmp = path.parent / name
    # Created as open() creates (0666 less the umask), not 0600 as mkstemp would.
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def is_run_file(name: str) -> bool:
    """A file name that a run writes (summary, events, trace, tlog, figures, temp summaries)."""
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in RUN_FILE_PATTERNS)


def check_run_dir(out: Path, *, overwrite: bool) -> list[Path]:
    """May a new run write into `out`? Raises RunDirError (one line) when not: `out` is a
    file, lies under a file, is a filesystem root or the home directory, or holds files
    (an earlier run) and `overwrite` is false; with `overwrite`, when it holds anything a run
    does not write. Returns the earlier run's files, which `clear_run_dir` removes."""
    resolved = out.expanduser().resolve()
    if resolved == Path(resolved.anchor) or os.path.ismount(resolved):
        raise RunDirError(f"run directory {out} is a filesystem root: choose a directory "
                          "of its own for --out")
    if resolved == Path.home().resolve():
        raise RunDirError(f"run directory {out} is the home directory: choose a directory "
                          "of its own for --out")
    for parent in resolved.parents:
        if parent.exists() and not parent.is_dir():
            raise RunDirError(f"run directory {out} cannot be made: {parent} is a file, not a "
                              "directory: choose another --out")
    if not resolved.exists():
        return []
    if not resolved.is_dir():
        raise RunDirError(f"run directory {out} is a file, not a directory: choose another "
                          "--out")
    try:
        entries = sorted(resolved.iterdir())
    except OSError as exc:
        raise RunDirError(f"cannot read run directory {out}: {exc.strerror or exc}") from None
    if not entries:
        return []
    if not overwrite:
        raise RunDirError(f"run directory {out} is not empty (an earlier run?): choose another "
                          "--out or pass --overwrite")
    foreign = [e.name for e in entries
               if (e.is_dir() and not e.is_symlink()) or not is_run_file(e.name)]
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise RunDirError(f"run directory {out} holds {foreign[0]!r}{more}, which no run "
                          "writes: --overwrite removes only a run's files; choose another --out")
    return entries


def clear_run_dir(out: Path, old_files: Iterable[Path]) -> None:
    """Remove an earlier run's files (from `check_run_dir`) and make sure `out` exists."""
    try:
        for path in old_files:
            path.unlink(missing_ok=True)
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RunDirError(f"cannot prepare run directory {out}: {exc.strerror or exc}") from None


@dataclass
class RunData:
    """A run directory read back: what the figures are drawn from."""

    path: Path
    summary: dict[str, Any]
    events: list[dict[str, Any]]
    trace: list[dict[str, Any]]
    #: What was read around: a last line cut by a crash mid-write (one note a file).
    notes: list[str] = field(default_factory=list)


def _read_jsonl(path: Path, notes: list[str] | None = None) -> list[dict[str, Any]]:
    """One JSON object a line. A last line that does not parse is a write cut short (the
    station killed mid-write): it is left out, with a note; any other bad line is an error."""
    rows = []
    with path.open(encoding="utf-8", errors="replace") as f:
        lines = f.read().split("\n")
    last = max((k for k, line in enumerate(lines) if line.strip()), default=-1)
    for k, line in enumerate(lines[: last + 1]):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if k == last:
                if notes is not None:
                    notes.append(f"{path.name}: the last line was cut short (left out)")
                break
            raise RunDirError(f"{path}: line {k + 1} is not valid JSON") from None
        if not isinstance(row, dict):
            raise RunDirError(f"{path}: line {k + 1} is not a JSON object")
        rows.append(row)
    return rows


def load_run_dir(path: str | Path) -> RunData:
    p = Path(path)
    if not p.is_dir():
        if p.exists():
            raise RunDirError(f"{p} is a file, not a run directory (give the directory that "
                              f"holds {SUMMARY})")
        raise RunDirError(f"run directory {p} not found")
    try:
        summary = json.loads((p / SUMMARY).read_text(encoding="utf-8"))
        if not isinstance(summary, dict) or not isinstance(summary.get("phases"), list):
            raise RunDirError(f"{p / SUMMARY} is not a run summary")
        notes: list[str] = []
        events = _read_jsonl(p / EVENTS, notes)
        trace = _read_jsonl(p / TRACE, notes)
        return RunData(p, summary, events, trace, notes)
    except FileNotFoundError as exc:
        raise RunDirError(f"run directory {p} lacks {Path(exc.filename).name}") from None
    except json.JSONDecodeError:
        raise RunDirError(f"{p / SUMMARY} is not valid JSON") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise RunDirError(f"cannot read run directory {p}: {exc}") from None
