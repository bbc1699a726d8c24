"""The potential field of eq. 11-13, its gradient (eq. 15) and the velocity command (eq. 14).

All functions are vectorised over the n agents: the pairwise terms are (n, n) arrays, computed
in cache-sized row blocks, with no Python loop over pairs. Agent i's mate is mates[i]
(NO_MATE = -1 for none); repulsion acts between every pair that is not (i, mates[i]). The
flock centre c is the mean of the agents' positions and, as in eq. 15, is held constant when
differentiating.

Coincident non-mated agents have an infinite potential; callers keep agents apart (the
mission validates start positions, and repulsion keeps them apart in flight).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import NDArray

from gcs.guidance.mates import NO_MATE
from gcs.guidance.params import GuidanceParams

FloatArray = NDArray[np.float64]


def _check(positions: FloatArray, mates: NDArray[np.intp]) -> tuple[FloatArray, NDArray[np.intp]]:
    r = np.asarray(positions, dtype=np.float64)
    m = np.asarray(mates, dtype=np.intp)
    if r.ndim != 2 or r.shape[1] != 2:
        raise ValueError(f"positions must have shape (n, 2), got {r.shape}")
    if m.shape != (r.shape[0],):
        raise ValueError(f"mates must have shape ({r.shape[0]},), got {m.shape}")
    if np.any((m < NO_MATE) | (m >= r.shape[0])):
        raise ValueError("mates must hold agent indices or -1")
    return r, m


#: Pairwise terms are computed in row blocks of about this many (i, k) entries: one float64
#: (rows, n) array of 2^17 x 8 bytes = 1 MiB per block, on which d^2, 1/d^2 and (for the
#: gradient) 1/d^4 are computed in place, so that the passes over a block run in a core's L2
#: cache (2 MiB on the benchmark machine) instead of streaming an (n, n) array through memory
#: (docs/performance.md, "One guidance step").
_BLOCK_ENTRIES = 1 << 17


def _inverse_sq_distance_blocks(
    rc: FloatArray, m: NDArray[np.intp], *, clamp_negative: bool
) -> Iterator[tuple[slice, FloatArray]]:
    """Yield (rows, w) with w[a, k] = ||r_i - r_k||^-2 for i = rows.start + a and every
    obstacle k of i (k != i, k != mates[i]), and w = 0 for the others.

    rc are the positions centred on their mean (r - c, which eq. 13 needs too): squared
    distances come from their Gram matrix (one BLAS product per block), on which |r - c|^2
    stays small and the subtraction stays exact to ~1e-12 m^2 over kilometre-wide flocks.
    Only coincident agents can round to a tiny negative d^2; clamp_negative makes their w
    +inf instead of hugely negative (the potential needs the sign; the gradient squares w
    and skips this pass).
    """
    n = rc.shape[0]
    sq = np.einsum("ij,ij->i", rc, rc)
    rows_per_block = max(1, _BLOCK_ENTRIES // n)
    for start in range(0, n, rows_per_block):
        stop = min(n, start + rows_per_block)
        d2 = (-2.0 * rc[start:stop]) @ rc.T
        d2 += sq[start:stop, None]
        d2 += sq[None, :]
        local = np.arange(stop - start)
        d2[local, local + start] = np.inf  # not an obstacle of itself
        mate = m[start:stop]
        has_mate = mate != NO_MATE
        d2[local[has_mate], mate[has_mate]] = np.inf  # nor of its mate
        if clamp_negative:
            np.maximum(d2, 0.0, out=d2)
        with np.errstate(divide="ignore"):
            np.divide(1.0, d2, out=d2)
        yield slice(start, stop), d2


def _mate_offsets(r: FloatArray, m: NDArray[np.intp]) -> FloatArray:
    """r_i - r_mate(i), zero for agents without a mate."""
    offsets: FloatArray = r - r[m]  # NO_MATE (-1) reads the last row: those rows are zeroed
    offsets[m == NO_MATE] = 0.0
    return offsets


def potential(
    positions: FloatArray,
    mates: NDArray[np.intp],
    params: GuidanceParams,
    *,
    centre_ne_m: FloatArray | None = None,
) -> FloatArray:
    """V_i = V1 + V2 + V3 of every agent (eq. 11-13), shape (n,).

    centre_ne_m overrides the flock centre c (default: the agents' mean), so that V can be
    evaluated with c held fixed, the convention of eq. 15.
    """
    r, m = _check(positions, mates)
    if r.shape[0] == 0:
        return np.zeros(0)
    centred = r - r.mean(axis=0)
    to_centre = (centred if centre_ne_m is None
                 else r - np.asarray(centre_ne_m, dtype=np.float64))
    to_mate = _mate_offsets(r, m)
    v1 = 0.5 * params.Wa * np.einsum("ij,ij->i", to_mate, to_mate)
    v2 = np.empty(r.shape[0])
    for rows, w in _inverse_sq_distance_blocks(centred, m, clamp_negative=True):
        v2[rows] = w.sum(axis=1)
    v2 *= 0.5 * params.Wr
    v3 = 0.5 * params.Wf * np.einsum("ij,ij->i", to_centre, to_centre)
    result: FloatArray = v1 + v2 + v3
    return result


def potential_gradient(
    positions: FloatArray, mates: NDArray[np.intp], params: GuidanceParams
) -> FloatArray:
    """grad V(r_i) of eq. 15 for every agent, shape (n, 2), with c held constant."""
    r, m = _check(positions, mates)
    if r.shape[0] == 0:
        return np.zeros((0, 2))
    repulsion = np.empty_like(r)
    r_and_one = np.column_stack([r, np.ones(r.shape[0])])
    to_centre = r - r.mean(axis=0)
    for rows, inv_d2 in _inverse_sq_distance_blocks(to_centre, m, clamp_negative=False):
        w4 = np.square(inv_d2, out=inv_d2)  # ||r_i - r_k||^-4
        # sum_k w_ik (r_i - r_k) = r_i * sum_k w_ik - (w @ r)_i: one product gives both sums
        sums = w4 @ r_and_one
        repulsion[rows] = r[rows] * sums[:, 2:3] - sums[:, :2]
    grad: FloatArray = (
        params.Wa * _mate_offsets(r, m) - params.Wr * repulsion + params.Wf * to_centre
    )
    return grad


def velocity_command(
    positions: FloatArray, mates: NDArray[np.intp], params: GuidanceParams
) -> FloatArray:
    """v_cmd = -K grad V (eq. 14), shape (n, 2), in m/s; raised to approach_floor_m_s for an
    agent farther than delta from its mate if that is set, clamped if speed_limit_m_s is set."""
    v: FloatArray = -params.K * potential_gradient(positions, mates, params)
    floor = params.approach_floor_m_s
    if floor is not None and v.shape[0]:
        r, m = _check(positions, mates)
        offset = _mate_offsets(r, m)
        far = (m >= 0) & (np.hypot(offset[:, 0], offset[:, 1]) > params.delta)
        speed = np.linalg.norm(v, axis=1)
        raise_to = far & (speed < floor) & (speed > 0)
        v[raise_to] *= (floor / speed[raise_to])[:, None]
    limit = params.speed_limit_m_s
    if limit is not None:
        speed = np.linalg.norm(v, axis=1)
        scale = np.minimum(1.0, limit / np.maximum(speed, 1e-300))
        v = v * scale[:, None]
    return v
