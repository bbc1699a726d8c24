"""The mission's verdict: did the fleet link, and may the program say so (exit 0)?

Sans-I/O: the verdict is judged from the controller's plan and from what the backend
observed; the run directory and the exit status only report it (docs/ground-station.md,
"What the station promises").

- LINKED (exit 0): linking completed, the final ensemble holds every vehicle that started,
  none was lost, every latch that was armed engaged (where latches exist; a pair without one
  flies as a virtual link), and the end (HOLD or LAND) was confirmed by every vehicle.
- PARTIAL (exit 3): the vehicles still in the mission linked into one ensemble, but some were
  lost or dropped on the way; they are named. Never plain success.
- COLLIDED (exit 4): two vehicles not meant to meet came closer than the collision radius,
  as the station saw it (its own separation check, `LinkingController.contacts`) or as a
  vehicle reported it (link-sim's STATUSTEXT, summary meta `vehicle_collisions`). It outranks
  every other outcome: however the linking went, a mid-air contact is never success. The
  reasons name each pair, how close it came and when ("vehicles 3 and 8 collided at 0.05 m,
  t=41.2 s"), then whatever else went wrong.
- FAILED (exit 1): anything else; `reasons` says why, naming vehicles.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from gcs.mission.controller import LinkingController, MissionState


class RunOutcome(enum.Enum):
    LINKED = "linked"
    PARTIAL = "partial"
    FAILED = "failed"
    COLLIDED = "collided"


#: The exit status of each outcome (2 is bad input, 130 an interruption).
EXIT_STATUS = {RunOutcome.LINKED: 0, RunOutcome.FAILED: 1, RunOutcome.PARTIAL: 3,
               RunOutcome.COLLIDED: 4}
#: At most this many collisions are named in the reasons (the rest are counted).
NAMED_COLLISIONS = 10


@dataclass(frozen=True)
class CollisionSeen:
    """One collision, from the station's check or a vehicle's report."""

    vehicles: tuple[int, int]
    distance_m: float
    t_s: float
    source: str  # "station" or "vehicle"


@dataclass(frozen=True)
class Verdict:
    outcome: RunOutcome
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
    reported_collisions: Sequence[CollisionSeen] = (),
) -> Verdict:
    """The verdict of a mission.

    dropped: vehicle id -> why it left the mission (lost, failsafe, rebooted ...);
    latches: the runner's latch counts (physical, virtual, refused, unengaged), None without
    latches (in process); end_unconfirmed: vehicles whose final HOLD or LAND neither was
    acknowledged nor showed in their heartbeat; error: the mission's own failure, if any;
    reported_collisions: the vehicles' own collision reports (the station's own check is the
    controller's `contacts`).
    """
    collided = collision_reasons(controller, reported_collisions)
    verdict = _judge_linking(controller, dropped=dropped, latches=latches,
                             end_unconfirmed=end_unconfirmed, error=error)
    if collided:
        return Verdict(RunOutcome.COLLIDED, False, verdict.final_ensemble,
                       collided + [r for r in verdict.reasons if r != "not linked"])
    return verdict


def collision_reasons(controller: LinkingController | None,
                      reported: Sequence[CollisionSeen] = ()) -> list[str]:
    """One line per collision pair (the closest approach, its first time), the station's and
    the vehicles' reports merged; empty without a collision."""
    seen = [CollisionSeen(c.vehicles, c.distance_m, c.t_s, "station")
            for c in (controller.contacts if controller is not None else [])]
    by_pair: dict[tuple[int, int], CollisionSeen] = {}
    first_t: dict[tuple[int, int], float] = {}
    for c in [*seen, *reported]:
        pair = (min(c.vehicles), max(c.vehicles))
        first_t[pair] = min(first_t.get(pair, c.t_s), c.t_s)
        best = by_pair.get(pair)
        if best is None or c.distance_m < best.distance_m:
            by_pair[pair] = c
    pairs = sorted(by_pair, key=lambda p: (first_t[p], p))
    lines = [f"vehicles {a} and {b} collided at {by_pair[(a, b)].distance_m:.2f} m, "
             f"t={first_t[(a, b)]:.1f} s" for a, b in pairs[:NAMED_COLLISIONS]]
    if len(pairs) > NAMED_COLLISIONS:
        lines.append(f"and {len(pairs) - NAMED_COLLISIONS} more pair(s) collided")
    return lines


def _judge_linking(
    controller: LinkingController | None,
    *,
    dropped: Mapping[int, str] | None,
    latches: Mapping[str, int] | None,
    end_unconfirmed: Sequence[int],
    error: str | None,
) -> Verdict:
    """The verdict of the linking alone (collisions aside): linked, partial or failed."""
    if controller is None:
        return Verdict(RunOutcome.FAILED, False, [], [error or "the linking phases never started"])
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
        return Verdict(RunOutcome.LINKED, True, final, [])
    remaining = sorted(set(started) - set(gone))
    if completed and len(final) >= 2 and final == remaining and gone and not reasons:
        lost = "; ".join(f"{vid}: {why}" for vid, why in sorted(gone.items())[:10])
        return Verdict(RunOutcome.PARTIAL, False, final,
                       [f"{len(final)} of {len(started)} vehicles linked; left the mission: "
                        f"{lost}"])
    if gone and completed:
        reasons.append("left the mission: " + _names(sorted(gone)))
    return Verdict(RunOutcome.FAILED, False, final, reasons or ["not linked"])


def reported_collisions(meta: Mapping[str, Any]) -> list[CollisionSeen]:
    """The vehicles' collision reports recorded in a summary's meta (`vehicle_collisions`)."""
    out = []
    for c in meta.get("vehicle_collisions") or []:
        a, b = (int(v) for v in c["vehicles"])
        out.append(CollisionSeen((a, b), float(c["distance_m"]), float(c["t_s"]), "vehicle"))
    return out


def judge_run(controller: LinkingController, meta: dict[str, Any]) -> Verdict:
    """The verdict of a run from its controller and what the backend recorded in its summary's
    `meta` (`left_mission`, `latches`, `end_unconfirmed`, `vehicle_collisions`, `error`;
    absent in process): the one judgement both summary.json and the MAVLink runner's
    `verdict` event come from."""
    left = {int(vid): str(why) for vid, why in dict(meta.get("left_mission") or {}).items()}
    return judge(controller, dropped=left, latches=meta.get("latches"),
                 end_unconfirmed=list(meta.get("end_unconfirmed") or []),
                 error=meta.get("error"), reported_collisions=reported_collisions(meta))
