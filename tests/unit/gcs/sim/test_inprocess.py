"""The paper's Section IV experiment in process: every vehicle flies the full vehicle model.

Safety distance: no two vehicles of different, non-mated agents come closer than 1.0 m
(measured minimum over these seeds: docs/paper-reproduction.md).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.guidance import select_mates
from gcs.mission import EventKind
from gcs.sim import random_positions, run_inprocess
from gcs.sim.inprocess import RunRecord

SAFETY_DISTANCE_M = 1.0
DELTA_M = 0.05


def check_linked(record: RunRecord, n: int) -> None:
    ctrl = record.controller
    assert ctrl is not None
    assert ctrl.state.value == "completed", ctrl.abort_reason
    assert len(ctrl.plan.history) == math.ceil(math.log2(n))
    assert ctrl.plan.agents == [tuple(range(1, n + 1))]
    linked = [e for e in record.events if e.kind is EventKind.PAIR_LINKED]
    assert len(linked) == n - 1  # every link joins two agents into one
    assert all(e.distance_m <= DELTA_M for e in linked)
    # Every phase ends with all its mated pairs within delta (the latch holds them).
    for phase in ctrl.plan.history:
        last = [s for s in record.samples if s.phase == phase.index][-1]
        assert np.all(last.pair_distance_m <= DELTA_M + 1e-3), phase.index
    assert ctrl.min_nonmate_separation_m >= SAFETY_DISTANCE_M
    assert ctrl.collisions == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sixteen_vehicles_link_in_four_phases(seed: int) -> None:
    record = run_inprocess(random_positions(16, seed), seed=seed)
    check_linked(record, 16)
    # The final potential is ~0: the last two agents sit within delta of each other.
    assert record.samples[-1].agent_potential.max() < 0.01


@pytest.mark.parametrize("n", [2, 3, 5, 7, 12])
def test_odd_and_non_power_of_two_counts_link(n: int) -> None:
    check_linked(run_inprocess(random_positions(n, 40 + n), seed=40 + n), n)


def test_first_phase_pairs_are_algorithm1_on_the_start_positions() -> None:
    start = random_positions(8, 3)
    record = run_inprocess(start)
    first = next(e for e in record.events if e.kind is EventKind.PHASE_STARTED)
    mates = select_mates(start)
    expected = [[[i + 1], [int(j) + 1]] for i, j in enumerate(mates) if j > i]
    assert first.pairs == expected


def test_run_is_deterministic() -> None:
    a = run_inprocess(random_positions(5, 9))
    b = run_inprocess(random_positions(5, 9))
    assert [e.to_json() for e in a.events] == [e.to_json() for e in b.events]
    assert a.sim_time_s == b.sim_time_s


def test_vehicles_closer_than_the_minimum_are_refused() -> None:
    with pytest.raises(ValueError, match=r"vehicles 1 and 2 start 0\.10 m apart"):
        run_inprocess(np.array([[0.0, 0.0], [0.1, 0.0], [20.0, 0.0]]))
