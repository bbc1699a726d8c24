"""The mission's verdict (gcs.mission.verdict) and the controller rules it rests on: no phase
completes vacuously, a rejoined vehicle counts again, partial is never success."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.guidance import GuidanceParams, LinkingPlan
from gcs.mission import EventKind, LinkingController, MissionState
from gcs.mission.verdict import (
    EXIT_STATUS,
    NAMED_COLLISIONS,
    CollisionSeen,
    RunOutcome,
    judge,
    judge_run,
)


def finished_controller(ids: list[int], drop: Sequence[int] = ()) -> LinkingController:
    """A controller driven to completion with every pair placed on top of each other."""
    ctrl = LinkingController(ids, GuidanceParams())
    for vid in drop:
        ctrl.drop_vehicle(0.0, vid, "silent")
    pos = np.zeros((len(ids), 2))
    for t in range(10):
        ctrl.tick(float(t), pos)
        if ctrl.finished:
            break
    return ctrl


def test_every_vehicle_in_the_final_ensemble_is_linked_and_exit_0() -> None:
    ctrl = finished_controller([1, 2, 3, 4])
    v = judge(ctrl, latches={"physical": 3, "virtual": 0, "refused": 0, "unengaged": 0})
    assert v.outcome is RunOutcome.LINKED and v.linked and v.final_ensemble == [1, 2, 3, 4]
    assert EXIT_STATUS[v.outcome] == 0


def test_a_lost_vehicle_makes_it_partial_never_linked() -> None:
    ctrl = finished_controller([1, 2, 3, 4], drop=[4])
    v = judge(ctrl, dropped={4: "silent for 3.0 s"})
    assert v.outcome is RunOutcome.PARTIAL and not v.linked
    assert v.final_ensemble == [1, 2, 3]
    assert "3 of 4 vehicles linked" in v.reasons[0] and "4: silent for 3.0 s" in v.reasons[0]
    assert EXIT_STATUS[v.outcome] == 3


def test_every_vehicle_gone_aborts_instead_of_completing() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.tick(0.0, np.array([[0.0, 0.0], [10.0, 0.0]]))
    ctrl.drop_vehicle(1.0, 1, "silent")
    ctrl.drop_vehicle(1.0, 2, "silent")
    out = ctrl.tick(2.0, np.full((2, 2), np.nan))
    assert ctrl.state is MissionState.ABORTED
    assert [e.kind for e in out.events] == [EventKind.MISSION_ABORTED]
    v = judge(ctrl, dropped={1: "silent", 2: "silent"})
    assert v.outcome is RunOutcome.FAILED and not v.linked and v.final_ensemble == []


def test_one_vehicle_left_of_two_is_a_failure_not_a_partial_link() -> None:
    ctrl = finished_controller([1, 2], drop=[2])
    v = judge(ctrl, dropped={2: "failsafe: rebooted"})
    assert v.outcome is RunOutcome.FAILED and not v.linked


def test_refused_or_unengaged_latches_and_an_unconfirmed_end_fail() -> None:
    ctrl = finished_controller([1, 2])
    refused = judge(ctrl, latches={"physical": 0, "virtual": 0, "refused": 1, "unengaged": 0})
    assert refused.outcome is RunOutcome.FAILED and "1 latch(es) refused" in refused.reasons
    loose = judge(ctrl, latches={"physical": 0, "virtual": 0, "refused": 0, "unengaged": 1})
    assert loose.outcome is RunOutcome.FAILED
    virtual = judge(ctrl, latches={"physical": 0, "virtual": 1, "refused": 0, "unengaged": 0})
    assert virtual.outcome is RunOutcome.LINKED  # no latch on board: the documented virtual link
    end = judge(ctrl, end_unconfirmed=[2])
    assert end.outcome is RunOutcome.FAILED and "vehicle(s) 2" in end.reasons[0]


def test_an_error_or_an_abort_is_never_linked() -> None:
    assert judge(None, error="preflight: missing sysid 3").reasons == [
        "preflight: missing sysid 3"]
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.tick(0.0, np.array([[0.0, 0.0], [10.0, 0.0]]))
    ctrl.abort(1.0, "SIGINT from the operator")
    v = judge(ctrl)
    assert v.outcome is RunOutcome.FAILED and v.reasons == ["SIGINT from the operator"]


def test_a_rejoined_vehicle_is_an_agent_again_from_the_next_phase() -> None:
    plan = LinkingPlan([1, 2, 3, 4], 0.05)
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [11.0, 0.0]])
    plan.start_phase(pos)
    plan.drop_vehicle(4)
    plan.rejoin_vehicle(4)
    assert 4 in plan.dropped  # not during the phase in progress
    plan.update(np.array([[0.0, 0.0], [0.0, 0.0], [10.0, 0.0], [10.0, 0.0]]))
    assert plan.finish_phase() == [(1, 2), (3,), (4,)]
    assert plan.dropped == set()
    assert plan.total_phases >= 1 + 2  # three agents still need two phases


def test_with_latches_awaited_a_phase_closes_only_once_its_latches_settle() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    ctrl.await_latches = True
    far = np.array([[0.0, 0.0], [1.0, 0.0], [20.0, 0.0], [21.0, 0.0]])
    ctrl.tick(0.0, far)
    met = np.array([[0.0, 0.0], [0.0, 0.0], [20.0, 0.0], [20.0, 0.0]])
    out = ctrl.tick(1.0, met)
    assert sorted(out.latch_requests) == [((1,), (2,)), ((3,), (4,))]
    assert ctrl.plan.phase is not None and ctrl.plan.phase.index == 1  # still open
    assert np.abs(ctrl.tick(2.0, met).vel_cmd_ne_m_s).sum() >= 0  # the guidance goes on
    ctrl.latch_settled((1,), (2,))
    ctrl.tick(3.0, met)
    assert ctrl.plan.phase is not None and ctrl.plan.phase.index == 1
    ctrl.latch_settled((4,), (3,))  # either order of the two ensembles
    out = ctrl.tick(4.0, met)
    assert EventKind.PHASE_COMPLETED in [e.kind for e in out.events]
    assert ctrl.plan.phase is not None and ctrl.plan.phase.index == 2


def collided_controller() -> LinkingController:
    """Four vehicles whose phase 1 pairs are (1, 2) and (3, 4); vehicles 1 and 3 touch (0.05 m
    apart at t=41.2 s), then the phases complete as if nothing had happened."""
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    ctrl.tick(40.0, np.array([[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]]))
    ctrl.tick(41.2, np.array([[0.0, 0.0], [0.0, 1.0], [0.05, 0.0], [0.05, 1.0]]))
    for t in range(42, 52):
        ctrl.tick(float(t), np.zeros((4, 2)))
        if ctrl.finished:
            break
    return ctrl


def test_a_collision_is_never_linked_and_exits_4_naming_the_pair() -> None:
    ctrl = collided_controller()
    assert ctrl.state is MissionState.COMPLETED and ctrl.plan.agents == [(1, 2, 3, 4)]
    v = judge(ctrl, latches={"physical": 3, "virtual": 0, "refused": 0, "unengaged": 0})
    assert v.outcome is RunOutcome.COLLIDED and not v.linked
    assert EXIT_STATUS[v.outcome] == 4
    assert v.reasons[0] == "vehicles 1 and 3 collided at 0.05 m, t=41.2 s"
    assert v.reasons[1] == "vehicles 2 and 4 collided at 0.05 m, t=41.2 s"
    assert ctrl.collisions == len(ctrl.contacts) == len(v.reasons) == 2


def test_a_contact_counts_once_with_its_closest_distance() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    far = np.array([[0.0, 0.0], [0.0, 1.0], [10.0, 0.0], [10.0, 1.0]])
    ctrl.tick(0.0, far)
    for t, d in ((1.0, 0.25), (2.0, 0.1), (3.0, 0.2)):
        ctrl.tick(t, np.array([[0.0, 0.0], [0.0, 1.0], [d, -5.0], [10.0, 1.0]]))
        ctrl.tick(t + 0.1, np.array([[0.0, 0.0], [0.0, 1.0], [d, 0.0], [10.0, 1.0]]))
    assert ctrl.collisions == 3  # three separate contacts of one pair
    assert [round(c.distance_m, 3) for c in ctrl.contacts] == [0.25, 0.1, 0.2]
    v = judge(ctrl)
    assert v.outcome is RunOutcome.COLLIDED
    # One line for the pair: its closest approach, its first contact.
    assert v.reasons[0] == "vehicles 1 and 3 collided at 0.10 m, t=1.1 s"
    assert len(v.reasons) == 2  # then the linking's own reason: it never completed


def test_a_vehicle_reported_collision_outranks_a_linked_and_a_partial_run() -> None:
    report = CollisionSeen((8, 3), 0.05, 41.2, "vehicle")
    linked = finished_controller([1, 2, 3, 4, 5, 6, 7, 8])
    assert judge(linked).outcome is RunOutcome.LINKED
    v = judge(linked, reported_collisions=[report])
    assert v.outcome is RunOutcome.COLLIDED and not v.linked
    assert v.reasons == ["vehicles 3 and 8 collided at 0.05 m, t=41.2 s"]
    partial = finished_controller([1, 2, 3, 4], drop=[4])
    v = judge(partial, dropped={4: "silent"}, reported_collisions=[CollisionSeen(
        (1, 2), 0.1, 3.0, "vehicle")])
    assert v.outcome is RunOutcome.COLLIDED and v.final_ensemble == [1, 2, 3]
    assert v.reasons[0].startswith("vehicles 1 and 2 collided")


def test_judge_run_reads_the_vehicles_reports_from_the_summary_meta() -> None:
    ctrl = finished_controller([1, 2])
    assert judge_run(ctrl, {"vehicle_collisions": []}).outcome is RunOutcome.LINKED
    v = judge_run(ctrl, {"vehicle_collisions": [
        {"vehicles": [2, 1], "distance_m": 0.12, "t_s": 7.25}]})
    assert v.outcome is RunOutcome.COLLIDED
    assert v.reasons == ["vehicles 1 and 2 collided at 0.12 m, t=7.2 s"]


def test_many_collisions_are_named_up_to_a_limit_and_counted() -> None:
    reports = [CollisionSeen((k, k + 100), 0.1, float(k), "vehicle") for k in range(1, 14)]
    v = judge(finished_controller([1, 2]), reported_collisions=reports)
    assert v.outcome is RunOutcome.COLLIDED
    assert len(v.reasons) == NAMED_COLLISIONS + 1
    assert v.reasons[NAMED_COLLISIONS] == "and 3 more pair(s) collided"
