"""Literal, loop-by-loop transcriptions of Algorithm 1 and eq. 11-15, for tests and benchmarks.

These follow the paper's text line by line (1-based indices and 0 for "no mate" inside, as
the paper writes them) and are deliberately slow. The vectorised functions of this package
are checked against them, and benchmarks/ measures the speed-up over them.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from gcs.guidance.params import GuidanceParams


def select_mates_literal(positions: NDArray[np.float64]) -> list[int]:
    """Algorithm 1 exactly as printed; returns 0-based mates with -1 for none."""
    r = [(float(x), float(y)) for x, y in positions]
    n = len(r)
    d = [[0.0] * (n + 1) for _ in range(n + 1)]  # 1-based: row/column 0 unused
    for i in range(1, n + 1):
        for j in range(1, n + 1):
            if j != i:
                d[i][j] = math.hypot(r[i - 1][0] - r[j - 1][0], r[i - 1][1] - r[j - 1][1])
            else:
                d[i][j] = math.inf
    m = [0] * (n + 1)
    for i in range(1, n + 1):
        if m[i] == 0:
            best, best_j = math.inf, 0
            for j in range(1, n + 1):  # "minimum column of the i-th row of d"
                if d[i][j] < best:
                    best, best_j = d[i][j], j
            if best_j == 0:
                continue  # the row is all inf: i is the agent left over (odd n)
            m[i] = best_j
            m[best_j] = i
            for k in range(1, n + 1):
                d[k][i] = math.inf
                d[k][best_j] = math.inf
    return [mi - 1 for mi in m[1:]]


def gradient_literal(
    positions: NDArray[np.float64], mates: NDArray[np.intp], params: GuidanceParams
) -> NDArray[np.float64]:
    """Eq. 15 agent by agent, obstacle by obstacle, in plain Python."""
    r = [(float(x), float(y)) for x, y in positions]
    n = len(r)
    cx = sum(p[0] for p in r) / n
    cy = sum(p[1] for p in r) / n
    out = np.zeros((n, 2))
    for i in range(n):
        j = int(mates[i])
        gx = params.Wf * (r[i][0] - cx)
        gy = params.Wf * (r[i][1] - cy)
        if j >= 0:
            gx += params.Wa * (r[i][0] - r[j][0])
            gy += params.Wa * (r[i][1] - r[j][1])
        for k in range(n):
            if k in (i, j):
                continue
            dx, dy = r[i][0] - r[k][0], r[i][1] - r[k][1]
            inv = (dx * dx + dy * dy) ** -2
            gx -= params.Wr * inv * dx
            gy -= params.Wr * inv * dy
        out[i] = gx, gy
    return out


def velocity_command_literal(
    positions: NDArray[np.float64], mates: NDArray[np.intp], params: GuidanceParams
) -> NDArray[np.float64]:
    """Eq. 14 over the literal eq. 15."""
    return -params.K * gradient_literal(positions, mates, params)
