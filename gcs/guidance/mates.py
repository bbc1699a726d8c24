"""Mate selection: Algorithm 1 of the paper (greedy, index order, unique pairs).

The paper is 1-based with 0 for "no mate"; here indices are 0-based and NO_MATE (-1) marks the
agent left over when n is odd.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

NO_MATE = -1


def distance_matrix(positions: NDArray[np.float64]) -> NDArray[np.float64]:
    """Step 1 of Algorithm 1: d[i, j] = ||r_i - r_j|| for i != j and inf on the diagonal."""
    r = np.asarray(positions, dtype=np.float64)
    diff = r[:, None, :] - r[None, :, :]
    d: NDArray[np.float64] = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    np.fill_diagonal(d, np.inf)
    return d


def select_mates(positions: NDArray[np.float64]) -> NDArray[np.intp]:
    """Algorithm 1: for i in index order, an unmated agent takes its nearest available agent.

    Returns an (n,) integer array: mates[i] is i's mate, or NO_MATE. Ties resolve to the lowest
    index (numpy argmin), as a literal reading of "minimum column" does.
    """
    r = np.asarray(positions, dtype=np.float64)
    if r.ndim != 2 or r.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2), got {r.shape}")
    n = r.shape[0]
    mates = np.full(n, NO_MATE, dtype=np.intp)
    if n < 2:
        return mates
    d = distance_matrix(r)
    for i in range(n):
        if mates[i] != NO_MATE:
            continue
        j = int(np.argmin(d[i]))
        if not np.isfinite(d[i, j]):
            break  # every other agent is taken: i is the odd one out
        mates[i] = j
        mates[j] = i
        d[:, i] = np.inf
        d[:, j] = np.inf
    return mates
