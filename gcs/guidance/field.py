"""The potential field of eq. 11-13, its gradient (eq. 15) and the velocity command (eq. 14).

All functions are vectorised over the n agents: the pairwise terms are (n, n) arrays, with no
Python loop over pairs. Agent i's mate is mates[i] (NO_MATE = -1 for none); repulsion acts
between every pair that is not (i, mates[i]). The flock centre c is the mean of the agents'
positions and, as in eq. 15, is held constant when differentiating.

Coincident non-mated agents have an infinite potential; callers keep agents apart (the
mission validates start positions, and repulsion keeps them apart in flight).
"""

from __future__ import annotations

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


def _repulsion_weights(r: FloatArray, m: NDArray[np.intp], power: int) -> FloatArray:
    """w[i, k] = ||r_i - r_k||^-power (power 2 or 4) for the obstacles k of i, else 0.

    The obstacles of i are every k with k != i and k != mates[i].
    """
    n = r.shape[0]
    dx = r[:, 0, None] - r[None, :, 0]
    dy = r[:, 1, None] - r[None, :, 1]
    d2 = dx * dx + dy * dy
    obstacle = ~np.eye(n, dtype=bool)
    has_mate = m != NO_MATE
    obstacle[np.nonzero(has_mate)[0], m[has_mate]] = False
    with np.errstate(divide="ignore"):
        inv_d2 = np.where(obstacle, 1.0 / np.where(obstacle, d2, 1.0), 0.0)
    w: FloatArray = inv_d2 if power == 2 else inv_d2 * inv_d2
    return w


def _mate_offsets(r: FloatArray, m: NDArray[np.intp]) -> FloatArray:
    """r_i - r_mate(i), zero for agents without a mate."""
    has_mate = (m != NO_MATE)[:, None]
    return np.where(has_mate, r - r[np.where(m == NO_MATE, 0, m)], 0.0)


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
    centre = r.mean(axis=0) if centre_ne_m is None else np.asarray(centre_ne_m, dtype=np.float64)
    to_mate = _mate_offsets(r, m)
    v1 = 0.5 * params.Wa * np.einsum("ij,ij->i", to_mate, to_mate)
    v2 = 0.5 * params.Wr * _repulsion_weights(r, m, 2).sum(axis=1)
    to_centre = r - centre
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
    w4 = _repulsion_weights(r, m, 4)
    # sum_k w_ik (r_i - r_k) = r_i * sum_k w_ik - (w @ r)_i
    repulsion = r * w4.sum(axis=1)[:, None] - w4 @ r
    grad: FloatArray = (
        params.Wa * _mate_offsets(r, m) - params.Wr * repulsion + params.Wf * (r - r.mean(axis=0))
    )
    return grad


def velocity_command(
    positions: FloatArray, mates: NDArray[np.intp], params: GuidanceParams
) -> FloatArray:
    """v_cmd = -K grad V (eq. 14), shape (n, 2), in m/s; clamped if speed_limit_m_s is set."""
    v: FloatArray = -params.K * potential_gradient(positions, mates, params)
    limit = params.speed_limit_m_s
    if limit is not None:
        speed = np.linalg.norm(v, axis=1)
        scale = np.minimum(1.0, limit / np.maximum(speed, 1e-300))
        v = v * scale[:, None]
    return v
