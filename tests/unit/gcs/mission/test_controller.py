"""The sans-I/O linking controller: event sequence, commands per vehicle, aborts, safety."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.guidance import GuidanceParams, select_mates, velocity_command
from gcs.mission import EventKind, LinkingController, MissionState
from gcs.mission.events import Collision
from gcs.report.rundir import linking_time_s


def kinds(events: list) -> list[str]:  # type: ignore[type-arg]
    return [e.kind.value for e in events]


def test_ensemble_members_fly_their_agents_command() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    pos = np.array([[0.0, 0.0], [0.0, 0.04], [20.0, 0.0], [20.0, 0.03]])
    out = ctrl.tick(0.0, pos)
    assert kinds(out.events) == [
        "mission_started", "phase_started", "pair_linked", "pair_linked",
        "phase_completed", "phase_started",
    ]
    assert [list(map(list, r)) for r in out.latch_requests] == [[[1], [2]], [[3], [4]]]
    # Phase 2 runs over the two ensembles: each vehicle flies its ensemble's command.
    centroids = np.array([[0.0, 0.02], [20.0, 0.015]])
    expected = velocity_command(centroids, select_mates(centroids), GuidanceParams())
    np.testing.assert_allclose(out.vel_cmd_ne_m_s, expected[[0, 0, 1, 1]])
    assert out.sample is not None and out.sample.phase == 2


def test_mission_completes_when_one_agent_remains() -> None:
    ctrl = LinkingController([5, 6], GuidanceParams())
    out = ctrl.tick(0.0, np.array([[0.0, 0.0], [3.0, 0.0]]))
    assert ctrl.state is MissionState.LINKING
    assert out.vel_cmd_ne_m_s[0, 0] > 0 > out.vel_cmd_ne_m_s[1, 0]
    out = ctrl.tick(1.0, np.array([[0.0, 0.0], [0.01, 0.0]]))
    assert kinds(out.events) == ["pair_linked", "phase_completed", "mission_completed"]
    assert ctrl.finished and ctrl.phase_durations_s == [1.0]
    assert np.all(ctrl.tick(2.0, np.zeros((2, 2))).vel_cmd_ne_m_s == 0)


def test_single_vehicle_mission_is_complete_at_once() -> None:
    ctrl = LinkingController([1], GuidanceParams())
    out = ctrl.tick(0.0, np.array([[4.0, 2.0]]))
    assert kinds(out.events) == ["mission_started", "mission_completed"]
    assert ctrl.state is MissionState.COMPLETED


def test_phase_timeout_aborts_to_hold() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams(), phase_timeout_s=5.0)
    pos = np.array([[0.0, 0.0], [10.0, 0.0]])
    ctrl.tick(0.0, pos)
    out = ctrl.tick(5.5, pos)
    assert kinds(out.events) == ["mission_aborted"]
    assert "phase 1 exceeded its timeout of 5 s" in out.events[0].reason
    assert ctrl.state is MissionState.ABORTED
    assert np.all(out.vel_cmd_ne_m_s == 0)


def test_non_finite_position_aborts_instead_of_commanding() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams())
    out = ctrl.tick(0.0, np.array([[0.0, np.nan], [10.0, 0.0]]))
    assert kinds(out.events) == ["mission_aborted"]
    assert np.all(out.vel_cmd_ne_m_s == 0)


def test_separation_watch_ignores_mates_and_counts_collisions_once() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams(), collision_radius_m=0.3)
    pos = np.array([[0.0, 0.0], [0.2, 0.0], [30.0, 0.0], [30.0, 5.0]])  # 1 and 2 are mates
    out = ctrl.tick(0.0, pos)
    assert EventKind.COLLISION not in [e.kind for e in out.events]
    assert ctrl.min_nonmate_separation_m == pytest.approx(np.hypot(29.8, 0.0))
    pos[2] = [0.3, 0.1]  # vehicle 3 (mate of 4) brushes vehicle 2
    out = ctrl.tick(0.05, pos)
    assert [e.vehicles for e in out.events if isinstance(e, Collision)] == [[2, 3]]
    ctrl.tick(0.1, pos)  # still in contact: not a new collision
    assert ctrl.collisions == 1
    assert ctrl.min_nonmate_separation_m == pytest.approx(np.hypot(0.1, 0.1))


def test_lost_vehicle_is_dropped_and_its_nan_position_ignored() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    pos = np.array([[0.0, 0.0], [0.0, 5.0], [30.0, 0.0], [30.0, 5.0]])
    ctrl.tick(0.0, pos)
    event = ctrl.drop_vehicle(0.5, 2, "silent for 3 s")
    assert event.kind is EventKind.VEHICLE_LOST and event.vehicle == 2
    pos[1] = np.nan
    out = ctrl.tick(1.0, pos)
    assert ctrl.state is MissionState.LINKING
    assert np.all(np.isfinite(out.vel_cmd_ne_m_s))
    assert np.all(out.vel_cmd_ne_m_s[1] == 0.0)  # nothing is commanded to the lost vehicle
    assert np.isfinite(ctrl.min_nonmate_separation_m)
    pos[3] = pos[2]  # 3 and 4 meet; 1 is alone now and carries over
    out = ctrl.tick(1.5, pos)
    assert "phase_completed" in kinds(out.events)
    pos[0] = pos[2] + [0.0, 0.01]
    out = ctrl.tick(2.0, pos)
    done = [e for e in out.events if e.kind is EventKind.MISSION_COMPLETED]
    assert done and done[0].ensemble == [1, 3, 4]


def test_a_pause_is_no_phase_time() -> None:
    """pause/resume: the phase timeout and the phase's duration leave the pause out, and the
    phase keeps its true start (the runner used to move phase_started_t_s instead)."""
    ctrl = LinkingController([1, 2], GuidanceParams(), phase_timeout_s=10.0)
    far = np.array([[0.0, 0.0], [10.0, 0.0]])
    ctrl.tick(1.0, far)  # phase 1 starts
    ctrl.pause(3.0)
    assert ctrl.paused
    assert ctrl.resume(50.0) == 47.0 and not ctrl.paused
    assert ctrl.resume(51.0) == 0.0  # not paused: nothing to resume
    assert kinds(ctrl.tick(55.0, far).events) == []  # 7 s of linking, not 54
    assert ctrl.phase_started_t_s == 1.0 and ctrl.paused_s == 47.0
    out = ctrl.tick(57.0, np.array([[0.0, 0.0], [0.01, 0.0]]))
    done = [e for e in out.events if e.kind is EventKind.PHASE_COMPLETED]
    assert done and done[0].duration_s == 9.0
    assert ctrl.phase_durations_s == [9.0] and ctrl.phase_paused_s == [47.0]


def test_a_pause_does_not_stop_the_timeout_after_it() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams(), phase_timeout_s=10.0)
    far = np.array([[0.0, 0.0], [10.0, 0.0]])
    ctrl.tick(0.0, far)
    ctrl.pause(2.0)
    ctrl.resume(100.0)
    out = ctrl.tick(108.5, far)  # 10.5 s of linking
    assert kinds(out.events) == ["mission_aborted"]
    assert "phase 1 exceeded its timeout of 10 s" in out.events[0].reason


def test_an_abort_while_paused_ends_the_pause() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.tick(1.0, np.array([[0.0, 0.0], [10.0, 0.0]]))
    ctrl.pause(4.0)
    ctrl.abort(10.0, "abort from the operator")
    assert not ctrl.paused and ctrl.paused_s == 6.0 and ctrl.phase_started_t_s == 1.0


def test_total_time_counts_to_the_tick_that_ended_the_mission() -> None:
    """A pair linked at its first tick whose latch engages by the next: the mission ends at
    a tick that steers no one (no sample), and its total time is still that tick's time."""
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.await_latches = True
    pos = np.array([[0.0, 0.0], [0.0, 0.04]])
    first = ctrl.tick(10.0, pos)
    ctrl.latch_settled((1,), (2,))
    last = ctrl.tick(10.05, pos)
    assert kinds(last.events) == ["phase_completed", "mission_completed"]
    samples = [s for s in (first.sample, last.sample) if s is not None]
    assert len(samples) == 1
    events = first.events + last.events
    assert linking_time_s(events, samples) == pytest.approx(0.05)
    assert linking_time_s(first.events, samples) == 0.0  # not ended: to its last sample
    assert linking_time_s([], []) == 0.0  # the phases never began


def test_an_aborted_mission_counts_to_its_abort() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams())
    out = ctrl.tick(2.0, np.array([[0.0, 0.0], [3.0, 0.0]]))
    events = [*out.events, ctrl.abort(9.5, "abort from the test")]
    assert linking_time_s(events, [out.sample] if out.sample else []) == 7.5


# --- the link rule on the reported accuracy (docs/estimators.md, "The link rule") -----------
def pair_at(ctrl: LinkingController, t_s: float, d_m: float) -> list:  # type: ignore[type-arg]
    """One tick of two vehicles d_m apart (north); the pair_linked events."""
    out = ctrl.tick(t_s, np.array([[0.0, 0.0], [d_m, 0.0]]))
    return [e for e in out.events if e.kind is EventKind.PAIR_LINKED]


def test_sigma_0_links_by_distance_within_delta_as_the_paper() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams())
    ctrl.position_sigmas_m = {1: 0.0, 2: 0.0}
    assert pair_at(ctrl, 0.0, 0.06) == []
    (linked,) = pair_at(ctrl, 0.1, 0.04)
    assert (linked.by, linked.separation_m) == ("distance", None)
    assert "separation_m" not in linked.to_json()


def test_rtk_grade_accuracy_links_by_distance() -> None:
    """sigma 0.02 m, delta 0.05 m, k 1: 1 x sqrt(2) x 0.02 = 0.028 m <= delta."""
    ctrl = LinkingController([1, 2], GuidanceParams(proximity_sigmas=1.0))
    ctrl.position_sigmas_m = {1: 0.02, 2: 0.02}
    assert ctrl.distance_confirms((1,), (2,))
    (linked,) = pair_at(ctrl, 0.0, 0.04)
    assert linked.by == "distance"


def test_gnss_grade_without_a_latch_is_a_standoff_link_never_closer_on_estimates() -> None:
    """sigma 0.6 m: no distance confirms 5 cm. An estimate within delta declares nothing (the
    latch is asked for); without a latch (UNSUPPORTED: latch_settled, never engaged) the pair
    links within s = max(delta, k sqrt(2) sigma) = 1.697 m, by "standoff", at separation s."""
    params = GuidanceParams()
    s_m = max(params.delta, 2.0 * np.sqrt(2.0) * 0.6)
    assert params.standoff_m(0.6) == pytest.approx(s_m) == pytest.approx(1.697, abs=1e-3)
    ctrl = LinkingController([1, 2], params)
    ctrl.position_sigmas_m = {1: 0.6, 2: 0.6}
    assert not ctrl.distance_confirms((1,), (2,))
    out = ctrl.tick(0.0, np.array([[0.0, 0.0], [0.03, 0.0]]))
    assert [e for e in out.events if e.kind is EventKind.PAIR_LINKED] == []
    assert [list(map(list, r)) for r in out.latch_requests] == [[[1], [2]]]
    assert pair_at(ctrl, 0.1, 0.01) == []  # never on an estimate alone
    ctrl = LinkingController([1, 2], params)
    ctrl.position_sigmas_m = {1: 0.6, 2: 0.6}
    assert pair_at(ctrl, 0.0, 5.0) == []
    ctrl.latch_settled((1,), (2,))  # UNSUPPORTED, answered at the phase's start
    assert pair_at(ctrl, 0.1, s_m + 0.01) == []
    (linked,) = pair_at(ctrl, 0.2, s_m - 0.01)
    assert linked.by == "standoff" and linked.separation_m == pytest.approx(s_m)
    assert linked.to_json()["separation_m"] == pytest.approx(s_m)
    assert ctrl.finished


def test_gnss_grade_with_a_latch_links_only_on_its_capture() -> None:
    """A pair whose latch is there links on its capture, whatever its estimated distance, in
    link_on distance as in latch; its latch is asked for within the standoff distance."""
    for link_on in ("distance", "latch"):
        ctrl = LinkingController([1, 2], GuidanceParams(link_on=link_on))
        ctrl.await_latches = True
        ctrl.position_sigmas_m = {1: 0.6, 2: 0.6}
        out = ctrl.tick(0.0, np.array([[0.0, 0.0], [1.5, 0.0]]))
        assert [list(map(list, r)) for r in out.latch_requests] == [[[1], [2]]]
        assert pair_at(ctrl, 0.1, 0.01) == []  # an estimate within delta confirms nothing
        ctrl.latch_engaged((1,), (2,))
        ctrl.latch_settled((1,), (2,))
        (linked,) = pair_at(ctrl, 0.2, 0.4)
        assert (linked.by, linked.separation_m) == ("latch", None)


def test_the_pairs_sigma_is_the_rms_of_its_agents_least_accurate_members() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams())
    ctrl.position_sigmas_m = {1: 0.3, 2: 0.0, 3: 0.4}
    assert ctrl.pair_sigma_m((1, 2), (3, 4)) == pytest.approx(np.sqrt((0.09 + 0.16) / 2))
    assert ctrl.pair_sigma_m((2,), (4,)) == 0.0


def test_latch_pairs_at_sigma_0_are_unaffected() -> None:
    ctrl = LinkingController([1, 2], GuidanceParams(link_on="latch"))
    ctrl.position_sigmas_m = {1: 0.0, 2: 0.0}
    out = ctrl.tick(0.0, np.array([[0.0, 0.0], [0.04, 0.0]]))
    assert [list(map(list, r)) for r in out.latch_requests] == [[[1], [2]]]
    assert [e for e in out.events if e.kind is EventKind.PAIR_LINKED] == []
    ctrl.latch_engaged((1,), (2,))
    (linked,) = pair_at(ctrl, 0.1, 0.04)
    assert linked.by == "latch"
