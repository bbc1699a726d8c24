"""Writing and reading a run directory.

Files (ARCHITECTURE.md's contract, plus trace.jsonl, which is this project's):
- summary.json: linked, vehicles, phases (index, start_t_s, duration_s, agents, mates, pairs,
  unmated), total_time_s, min_nonmate_separation_m, collisions, final_potential, and the
  parameters of the run;
- events.jsonl: one mission event a line;
- trace.jsonl: one guidance tick a line (phase, agent positions, potentials, pair distances,
  velocity commands), enough to redraw every figure (`link-gcs report DIR`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample

SUMMARY = "summary.json"
EVENTS = "events.jsonl"
TRACE = "trace.jsonl"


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


def build_summary(
    controller: LinkingController,
    events: Sequence[MissionEvent],
    samples: Sequence[TickSample],
    total_time_s: float,
    meta: dict[str, Any],
) -> dict[str, Any]:
    """summary.json's content from the controller's history and the recorded events."""
    plan = controller.plan
    starts = {e.details["phase"]: e.t_s for e in events if e.kind.value == "phase_started"}
    phases = []
    for phase, duration in zip(plan.history, controller.phase_durations_s, strict=False):
        phases.append(
            {
                "index": phase.index,
                "start_t_s": round(starts.get(phase.index, math.nan), 4),
                "duration_s": round(duration, 4),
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
                "agents": [list(a) for a in phase.agents],
                "mates": list(phase.mates),
                "pairs": phase.pairs_as_ensembles(),
                "unmated": [list(phase.agents[i]) for i in phase.unmated],
            }
        )
    final_potential = float(samples[-1].agent_potential.max()) if samples else 0.0
    min_sep = controller.min_nonmate_separation_m
    return {
        "linked": controller.state.value == "completed",
        "state": controller.state.value,
        "abort_reason": controller.abort_reason,
        "vehicles": list(plan.vehicle_ids),
        "phases": phases,
        "phases_expected": plan.total_phases,
        "total_time_s": round(total_time_s, 4),
        "min_nonmate_separation_m": round(min_sep, 4) if math.isfinite(min_sep) else None,
        "collisions": controller.collisions,
        "collision_radius_m": controller.collision_radius_m,
        "final_potential": final_potential,
        "guidance": controller.params.as_dict(),
        **meta,
    }


def build_failed_summary(
    vehicles: Sequence[int], events: Sequence[MissionEvent], error: str, meta: dict[str, Any]
) -> dict[str, Any]:
    """The summary of a mission that ended before its linking phases (a preflight timeout, a
    refused arm ...): the same required keys, nothing linked, the reason."""
    return {
        "linked": False,
        "state": "failed",
        "abort_reason": error,
        "vehicles": list(vehicles),
        "phases": [],
        "phases_expected": None,
        "total_time_s": 0.0,
        "min_nonmate_separation_m": None,
        "collisions": 0,
        "events": len(events),
        **meta,
    }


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


@dataclass
class RunData:
    """A run directory read back: what the figures are drawn from."""

    path: Path
    summary: dict[str, Any]
    events: list[dict[str, Any]]
    trace: list[dict[str, Any]]


def _read_jsonl(path: Path) -> list[dict[str, Any]]:
    rows = []
    with path.open(encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            if not line.strip():
                continue
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError:
                raise RunDirError(f"{path}: line {lineno} is not valid JSON") from None
    return rows


def load_run_dir(path: str | Path) -> RunData:
    p = Path(path)
    if not p.is_dir():
        raise RunDirError(f"run directory {p} not found")
    try:
        summary = json.loads((p / SUMMARY).read_text(encoding="utf-8"))
        if not isinstance(summary, dict) or "phases" not in summary:
            raise RunDirError(f"{p / SUMMARY} is not a run summary")
        return RunData(p, summary, _read_jsonl(p / EVENTS), _read_jsonl(p / TRACE))
    except FileNotFoundError as exc:
        raise RunDirError(f"run directory {p} lacks {Path(exc.filename).name}") from None
    except json.JSONDecodeError:
        raise RunDirError(f"{p / SUMMARY} is not valid JSON") from None
