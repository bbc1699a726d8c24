"""The formation keeper (gcs/station/formation.py): a linked agent's members are pulled back to
the offsets they linked at, without moving the agent's centroid; single vehicles untouched."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.station.formation import KEEP_GAIN_1_S, MAX_KEEP_M_S, FormationKeeper, kept_together


def test_members_that_drift_apart_are_pulled_back_and_the_centroid_is_not_moved() -> None:
    keeper = FormationKeeper([1, 2, 3])
    agents = [(1, 2), (3,)]
    vel = np.array([[0.5, 0.0], [0.5, 0.0], [0.2, 0.1]])
    linked = np.array([[0.0, 0.0], [0.0, 0.04], [10.0, 0.0]])
    np.testing.assert_allclose(keeper.correct(agents, linked, vel), vel)  # offsets taken
    drifted = np.array([[0.0, -1.0], [0.0, 1.04], [10.0, 0.0]])  # 1 m each way
    out = keeper.correct(agents, drifted, vel)
    assert out[0, 1] == pytest.approx(KEEP_GAIN_1_S * 1.0)  # vehicle 1 back east
    assert out[1, 1] == pytest.approx(-KEEP_GAIN_1_S * 1.0)  # vehicle 2 back west
    np.testing.assert_allclose(out[:2].mean(axis=0), vel[:2].mean(axis=0))  # centroid kept
    np.testing.assert_allclose(out[2], vel[2])  # a single vehicle is flown as it was
    assert keeper.max_drift_m == pytest.approx(1.0)


def test_the_pull_is_bounded_and_a_new_agent_takes_new_offsets() -> None:
    keeper = FormationKeeper([1, 2])
    vel = np.zeros((2, 2))
    keeper.correct([(1, 2)], np.array([[0.0, 0.0], [0.0, 1.0]]), vel)
    out = keeper.correct([(1, 2)], np.array([[0.0, -50.0], [0.0, 51.0]]), vel)
    assert np.hypot(*out.T).max() == pytest.approx(MAX_KEEP_M_S)
    # the agent is gone (a vehicle left): its offsets are forgotten, nothing is pulled
    np.testing.assert_allclose(keeper.correct([(1,), (2,)], np.zeros((2, 2)), vel), vel)


def test_a_member_without_a_position_leaves_its_agent_as_commanded() -> None:
    keeper = FormationKeeper([1, 2])
    vel = np.ones((2, 2))
    out = keeper.correct([(1, 2)], np.array([[0.0, 0.0], [np.nan, np.nan]]), vel)
    np.testing.assert_allclose(out, vel)


def test_a_pair_linked_in_the_open_phase_is_kept_as_the_agent_it_becomes() -> None:
    agents = [(1,), (2,), (3,), (4,)]
    assert kept_together(agents, {(2, 3)}) == [(3, 4), (1,), (2,)]
    assert kept_together([(1, 5), (2,), (3, 4)], {(0, 2)}) == [(1, 3, 4, 5), (2,)]
    assert kept_together(agents, set()) == agents


def test_a_standoff_link_is_kept_its_separation_apart_never_closer() -> None:
    """Linked 1.0 m apart at a 1.7 m standoff: the two are pushed apart to 1.7 m, the
    centroid kept; linked beyond it, kept where they were."""
    keeper = FormationKeeper([1, 2, 3, 4])
    keeper.hold_apart([1], [2], 1.7)
    vel = np.zeros((4, 2))
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [12.0, 0.0]])
    out = keeper.correct([(1, 2), (3, 4)], pos, vel)
    assert out[0, 0] == pytest.approx(-KEEP_GAIN_1_S * 0.35)  # 0.35 m each way, apart
    assert out[1, 0] == pytest.approx(KEEP_GAIN_1_S * 0.35)
    np.testing.assert_allclose(out[:2].mean(axis=0), 0.0)
    keeper.hold_apart([3], [4], 1.7)  # told after the agent formed: its offsets stand
    np.testing.assert_allclose(out[2:], 0.0)
    keeper2 = FormationKeeper([1, 2])
    keeper2.hold_apart([1], [2], 1.7)
    far = np.array([[0.0, 0.0], [2.0, 0.0]])
    np.testing.assert_allclose(keeper2.correct([(1, 2)], far, np.zeros((2, 2))), 0.0)
