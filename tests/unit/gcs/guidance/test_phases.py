"""The phase state machine: mates over ensembles, completion at delta, merging, phase count."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.guidance import LinkingPlan, PhaseState, select_mates
from gcs.guidance.phases import phase_count


def fly_to_mates(plan: LinkingPlan, pos: np.ndarray) -> np.ndarray:
    """Teleport every mated pair of the current phase onto its midpoint (an ideal phase)."""
    assert plan.phase is not None
    rows = plan.agent_rows()
    out = pos.copy()
    agent_pos = plan.agent_positions(pos)
    for i, j in plan.phase.pairs:
        mid = 0.5 * (agent_pos[i] + agent_pos[j])
        for agent in (i, j):
            out[rows == agent] += mid - agent_pos[agent]
    return out


@pytest.mark.parametrize("n", [*range(1, 34), 64, 100, 257])
def test_phase_count_is_ceil_log2_n(n: int) -> None:
    rng = np.random.default_rng(n)
    pos = rng.uniform(0, 100, (n, 2))
    plan = LinkingPlan(range(1, n + 1), delta_m=0.05)
    phases = 0
    while plan.state is not PhaseState.DONE:
        plan.start_phase(plan.agent_positions(pos))
        assert plan.state is PhaseState.FLYING or not plan.phase.pairs  # type: ignore[union-attr]
        pos = fly_to_mates(plan, pos)
        plan.update(plan.agent_positions(pos))
        assert plan.state is PhaseState.COMPLETE
        plan.finish_phase()
        phases += 1
    expected = math.ceil(math.log2(n)) if n > 1 else 0
    assert phases == expected == phase_count(n) == plan.total_phases
    assert plan.agents == [tuple(range(1, n + 1))]


def test_phase_selects_mates_over_ensemble_centroids() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 0.04], [10.0, 0.0], [10.0, 0.04], [3.0, 0.0], [3.0, 0.04]])
    plan = LinkingPlan([1, 2, 3, 4, 5, 6], delta_m=0.05)
    first = plan.start_phase(plan.agent_positions(pos))
    assert first.pairs == ((0, 1), (2, 3), (4, 5))
    plan.update(plan.agent_positions(pos))
    assert plan.finish_phase() == [(1, 2), (3, 4), (5, 6)]
    centroids = plan.agent_positions(pos)
    np.testing.assert_allclose(centroids, [[0.0, 0.02], [10.0, 0.02], [3.0, 0.02]])
    second = plan.start_phase(centroids)
    assert second.mates == tuple(select_mates(centroids).tolist())
    assert second.pairs_as_ensembles() == [[[1, 2], [5, 6]]]
    assert second.unmated == (1,)


def test_pair_links_once_within_delta_and_stays_linked() -> None:
    plan = LinkingPlan([7, 9], delta_m=0.05)
    plan.start_phase(np.array([[0.0, 0.0], [1.0, 0.0]]))
    assert plan.update(np.array([[0.0, 0.0], [0.06, 0.0]])) == []
    assert plan.state is PhaseState.FLYING
    assert plan.update(np.array([[0.0, 0.0], [0.05, 0.0]])) == [(0, 1)]
    assert plan.update(np.array([[0.0, 0.0], [0.2, 0.0]])) == []  # already linked
    assert plan.state is PhaseState.COMPLETE
    assert plan.finish_phase() == [(7, 9)]
    assert plan.state is PhaseState.DONE


def test_unmated_agent_carries_over_in_place() -> None:
    pos = np.array([[0.0, 0.0], [50.0, 50.0], [0.0, 1.0]])
    plan = LinkingPlan([1, 2, 3], delta_m=0.05)
    phase = plan.start_phase(plan.agent_positions(pos))
    assert phase.mates == (2, -1, 0)
    plan.mark_linked((0, 2))
    assert plan.finish_phase() == [(1, 3), (2,)]


def test_misuse_is_refused() -> None:
    with pytest.raises(ValueError, match="unique"):
        LinkingPlan([1, 1], delta_m=0.05)
    with pytest.raises(ValueError, match="at least one"):
        LinkingPlan([], delta_m=0.05)
    plan = LinkingPlan([1, 2], delta_m=0.05)
    with pytest.raises(RuntimeError, match="no phase"):
        plan.finish_phase()
    plan.start_phase(np.array([[0.0, 0.0], [5.0, 0.0]]))
    with pytest.raises(RuntimeError, match="already"):
        plan.start_phase(np.array([[0.0, 0.0], [5.0, 0.0]]))
    with pytest.raises(RuntimeError, match="unlinked"):
        plan.finish_phase()
    with pytest.raises(ValueError, match="not a pair"):
        plan.mark_linked((0, 3))


def test_dropped_vehicle_leaves_its_mate_unmated_and_the_plan_goes_on() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 1.0], [30.0, 0.0], [30.0, 1.0]])
    plan = LinkingPlan([1, 2, 3, 4], delta_m=0.05)
    plan.start_phase(plan.agent_positions(pos))  # pairs (1,2) and (3,4)
    plan.drop_vehicle(2)
    assert plan.phase is not None
    assert plan.phase.agents == ((1,), (3,), (4,))
    assert plan.phase.mates == (-1, 2, 1)
    assert plan.phase.pairs == ((1, 2),)
    pos[1] = np.nan  # the lost vehicle's position is unknown
    centroids = plan.agent_positions(pos)
    assert np.all(np.isfinite(centroids))
    assert plan.agent_rows().tolist() == [0, -1, 1, 2]
    pos[3] = pos[2]
    plan.update(plan.agent_positions(pos))
    assert plan.finish_phase() == [(1,), (3, 4)]
    phase = plan.start_phase(plan.agent_positions(pos))
    assert phase.pairs_as_ensembles() == [[[1], [3, 4]]]


def test_dropping_a_member_keeps_its_ensemble() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 0.04], [30.0, 0.0], [30.0, 0.04]])
    plan = LinkingPlan([1, 2, 3, 4], delta_m=0.05)
    plan.start_phase(plan.agent_positions(pos))
    plan.update(plan.agent_positions(pos))
    plan.finish_phase()
    plan.drop_vehicle(4)
    assert plan.agents == [(1, 2), (3,)]
    np.testing.assert_allclose(plan.agent_positions(pos)[1], [30.0, 0.0])
