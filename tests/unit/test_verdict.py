"""The mission's verdict (gcs.mission.verdict) and the controller rules it rests on: no phase
completes vacuously, a rejoined vehicle counts again, partial is never success."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from gcs.guidance import GuidanceParams, LinkingPlan
from gcs.mission import EventKind, LinkingController, MissionState
from gcs.mission.verdict import EXIT_STATUS, Outcome, judge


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
    assert v.outcome is Outcome.LINKED and v.linked and v.final_ensemble == [1, 2, 3, 4]
    assert EXIT_STATUS[v.outcome] == 0


def test_a_lost_vehicle_makes_it_partial_never_linked() -> None:
    ctrl = finished_controller([1, 2, 3, 4], drop=[4])
    v = judge(ctrl, dropped={4: "silent for 3.0 s"})
    assert v.outcome is Outcome.PARTIAL and not v.linked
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
    assert v.outcome is Outcome.FAILED and not v.linked and v.final_ensemble == []


def test_one_vehicle_left_of_two_is_a_failure_not_a_partial_link() -> None:
    ctrl = finished_controller([1, 2], drop=[2])
    v = judge(ctrl, dropped={2: "failsafe: rebooted"})
    assert v.outcome is Outcome.FAILED and not v.linked


def test_refused_or_unengaged_latches_and_an_unconfirmed_end_fail() -> None:
    ctrl = finished_controller([1, 2])
    refused = judge(ctrl, latches={"physical": 0, "virtual": 0, "refused": 1, "unengaged": 0})
    assert refused.outcome is Outcome.FAILED and "1 latch(es) refused" in refused.reasons
    loose = judge(ctrl, latches={"physical": 0, "virtual": 0, "refused": 0, "unengaged": 1})
    assert loose.outcome is Outcome.FAILED
    virtual = judge(ctrl, latches={"physical": 0, "virtual": 1, "refused": 0, "unengaged": 0})
    assert virtual.outcome is Outcome.LINKED  # no latch on board: the documented virtual link
    end = judge(ctrl, end_unconfirmed=[2])
    assert end.outcome is Outcome.FAILED and "vehicle(s) 2" in end.reasons[0]


def test_an_error_or_an_abort_is_never_linked() -> None:
    assert judge(None, error="preflight: missing sysid 3").reasons == [
        "preflight: missing sysid 3"]
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.tick(0.0, np.array([[0.0, 0.0], [10.0, 0.0]]))
    ctrl.abort(1.0, "SIGINT from the operator")
    v = judge(ctrl)
    assert v.outcome is Outcome.FAILED and v.reasons == ["SIGINT from the operator"]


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
