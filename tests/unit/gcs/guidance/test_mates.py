"""Algorithm 1 (mate selection) against a literal transcription of the paper's listing."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.guidance import NO_MATE, select_mates
from gcs.guidance.mates import distance_matrix
from gcs.guidance.reference import select_mates_literal


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 12, 16, 31, 64])
def test_algorithm1_equals_literal_transcription(n: int) -> None:
    rng = np.random.default_rng(n)
    for _ in range(40 if n <= 16 else 8):
        pos = rng.uniform(0, 100, (n, 2))
        assert select_mates(pos).tolist() == select_mates_literal(pos)


def test_algorithm1_equals_literal_on_integer_grids_with_ties() -> None:
    rng = np.random.default_rng(11)
    for _ in range(200):
        n = int(rng.integers(1, 12))
        pos = rng.choice(25, size=n, replace=False)
        grid = np.column_stack([pos // 5, pos % 5]).astype(float)  # many equal distances
        assert select_mates(grid).tolist() == select_mates_literal(grid)


@pytest.mark.parametrize("n", [2, 3, 6, 9, 16, 17])
def test_pairs_are_unique_and_symmetric(n: int) -> None:
    pos = np.random.default_rng(n + 50).uniform(0, 100, (n, 2))
    mates = select_mates(pos)
    for i, j in enumerate(mates):
        if j != NO_MATE:
            assert j != i and mates[j] == i
    assert np.count_nonzero(mates == NO_MATE) == n % 2


def test_greedy_in_index_order_not_a_minimum_matching() -> None:
    # Agent 0's nearest is 1, so (0, 1) is taken even though (1, 2) is the closest pair overall.
    pos = np.array([[0.0, 0.0], [1.5, 0.0], [2.4, 0.0], [10.0, 0.0]])
    assert select_mates(pos).tolist() == [1, 0, 3, 2]


def test_odd_agent_out_is_the_last_unmated_and_gets_minus_one() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 1.0], [50.0, 50.0]])
    assert select_mates(pos).tolist() == [1, 0, NO_MATE]


def test_distance_matrix_has_infinite_diagonal() -> None:
    d = distance_matrix(np.array([[0.0, 0.0], [3.0, 4.0]]))
    assert np.isinf(d[0, 0]) and np.isinf(d[1, 1])
    assert d[0, 1] == pytest.approx(5.0) and d[1, 0] == pytest.approx(5.0)


def test_empty_and_malformed_input() -> None:
    assert select_mates(np.zeros((0, 2))).tolist() == []
    with pytest.raises(ValueError, match="shape"):
        select_mates(np.zeros((4, 3)))
