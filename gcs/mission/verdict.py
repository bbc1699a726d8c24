"""The mission's verdict: did the fleet link, and may the program say so (exit 0)?

Sans-I/O: the verdict is judged from the controller's plan and from what the backend
observed; the run directory and the exit status only report it (docs/ground-station.md,
"What the station promises").

- LINKED (exit 0): linking completed, the final ensemble holds every vehicle that started,
  none was lost, every latch that was armed engaged (where latches exist; a pair without one
  flies as a virtual link), and the end (HOLD or LAND) was confirmed by every vehicle.
- PARTIAL (exit 3): the vehicles still in the mission linked into one ensemble, but some were
  lost or dropped on the way; they are named. Never plain success.
- FAILED (exit 1): anything else; `reasons` says why, naming vehicles.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from gcs.mission.controller import LinkingController, MissionState


class Outcome(enum.Enum):
    LINKED = "linked"
    PARTIAL = "partial"
    FAILED = "failed"


#: The exit status of each outcome (2 is bad input, 130 an interruption).
EXIT_STATUS = {Outcome.LINKED: 0, Outcome.FAILED: 1, Outcome.PARTIAL: 3}


@dataclass(frozen=True)
class Verdict:
    outcome: Outcome
    #: True only with LINKED: every vehicle that started is in the final ensemble.
    linked: bool
    final_ensemble: list[int]
    reasons: list[str] = field(default_factory=list)


def _names(ids: Sequence[int], limit: int = 10) -> str:
    shown = ", ".join(str(v) for v in ids[:limit])
    return shown + (f" and {len(ids) - limit} more" if len(ids) > limit else "")


def judge(
    controller: LinkingController | None,
    *,
    dropped: Mapping[int, str] | None = None,
    latches: Mapping[str, int] | None = None,
    end_unconfirmed: Sequence[int] = (),
    error: str | None = None,
) -> Verdict:
    """The verdict of a mission.

    dropped: vehicle id -> why it left the mission (lost, failsafe, rebooted ...);
    latches: the runner's latch counts (physical, virtual, refused, unengaged), None without
    latches (in process); end_unconfirmed: vehicles whose final HOLD or LAND neither was
    acknowledged nor showed in their heartbeat; error: the mission's own failure, if any.
    """
    if controller is None:
        return Verdict(Outcome.FAILED, False, [], [error or "the linking phases never started"])
    plan = controller.plan
    started = list(plan.vehicle_ids)
    gone = dict(dropped or {})
    for vid in sorted(plan.dropped):
        gone.setdefault(vid, "dropped")
    reasons: list[str] = []
    if error:
        reasons.append(error)
    completed = controller.state is MissionState.COMPLETED
    final = sorted(plan.agents[0]) if completed and len(plan.agents) == 1 else []
    if not completed:
        if not error:
            reasons.append(controller.abort_reason or f"linking {controller.state.value}")
    elif not final:
        reasons.append("no vehicle is left in the mission")
    if latches is not None:
        if latches.get("refused", 0):
            reasons.append(f"{latches['refused']} latch(es) refused")
        if latches.get("unengaged", 0):
            reasons.append(f"{latches['unengaged']} latch(es) armed but never engaged")
    if end_unconfirmed:
        reasons.append("the end was not confirmed by vehicle(s) " + _names(list(end_unconfirmed)))
    all_in = completed and final == sorted(started)
    if all_in and not gone and not reasons:
        return Verdict(Outcome.LINKED, True, final, [])
    remaining = sorted(set(started) - set(gone))
    if completed and len(final) >= 2 and final == remaining and gone and not reasons:
        lost = "; ".join(f"{vid}: {why}" for vid, why in sorted(gone.items())[:10])
        return Verdict(Outcome.PARTIAL, False, final,
                       [f"{len(final)} of {len(started)} vehicles linked; left the mission: "
                        f"{lost}"])
    if gone and completed:
        reasons.append("left the mission: " + _names(sorted(gone)))
    return Verdict(Outcome.FAILED, False, final, reasons or ["not linked"])


def judge_run(controller: LinkingController, meta: dict[str, Any]) -> Verdict:
    """The verdict of a run from its controller and what the backend recorded in its summary's
    `meta` (`left_mission`, `latches`, `end_unconfirmed`, `error`; absent in process): the
    one judgement both summary.json and the MAVLink runner's `verdict` event come from."""
    left = {int(vid): str(why) for vid, why in dict(meta.get("left_mission") or {}).items()}
    return judge(controller, dropped=left, latches=meta.get("latches"),
                 end_unconfirmed=list(meta.get("end_unconfirmed") or []),
                 error=meta.get("error"))
