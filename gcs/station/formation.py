"""Keeping a linked agent's members where they linked (sans-I/O).

An agent of several vehicles is one vehicle to the guidance: every member gets the agent's
velocity. A physically latched group is one rigid body and stays together; a pair flown as a
virtual link (no latch) flies that command open loop, so each member's estimate drifts on its
own and the members part: over real PX4 SITL, 3.1 m after linking (docs/real-sitl.md).

`FormationKeeper` adds to each member's command a pull back to the offset from its agent's
centroid that it had when the agent formed: KEEP_GAIN_1_S x (offset then - offset now), at
most MAX_KEEP_M_S a member. The corrections of an agent sum to zero, so neither the agent's
centroid (what the guidance flies) nor a latched group (which flies the mean of its members'
commands) is moved by them. `max_drift_m` is the largest a member strayed from its offset.
A pair that linked in the open phase is kept together from then on (`kept_together`), not
only once the phase closes and merges it: over real PX4 SITL the first-linked pair of a phase
wandered 0.3-1.5 m apart while the other pair was still closing.

A standoff link (`hold_apart`: a pair without a latch whose estimates cannot confirm a closer
link, docs/estimators.md) is kept at least its separation apart: when the agent forms closer
than that, its two sides' offsets are moved apart along their line to the separation.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence, Set

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: How fast a member is pulled back to its offset (1/s): a 2 s time constant, 5 times faster
#: than the paper's law (K = 0.1) so the pair stays one while the agent flies.
KEEP_GAIN_1_S = 0.5
#: The largest correction a member gets (m/s).
MAX_KEEP_M_S = 1.0


class FormationKeeper:
    """Each multi-vehicle agent's member offsets, taken when it formed, and the corrections."""

    def __init__(self, vehicle_ids: Sequence[int]) -> None:
        self._row = {vid: k for k, vid in enumerate(vehicle_ids)}
        self._offsets_m: dict[tuple[int, ...], FloatArray] = {}
        self.max_drift_m = 0.0
        #: Standoff links: the merged agent -> (one side's members, the separation, m).
        self._standoffs: dict[tuple[int, ...], tuple[frozenset[int], float]] = {}

    def hold_apart(self, a: Sequence[int], b: Sequence[int], separation_m: float) -> None:
        """The agents a and b linked as a standoff: keep their centroids separation_m apart."""
        self._standoffs[tuple(sorted((*a, *b)))] = (frozenset(a), float(separation_m))

    def _reference(self, agent: tuple[int, ...], offset: FloatArray) -> FloatArray:
        """The offsets an agent forming now is kept at: where its members are, a standoff's
        two sides moved apart to its separation if they are closer."""
        ref = offset.copy()
        standoff = self._standoffs.get(agent)
        if standoff is None:
            return ref
        side_a = np.array([vid in standoff[0] for vid in agent])
        if side_a.all() or not side_a.any():
            return ref
        apart = ref[side_a].mean(axis=0) - ref[~side_a].mean(axis=0)
        gap = float(np.hypot(*apart))
        if gap >= standoff[1]:
            return ref
        unit = apart / gap if gap > 1e-9 else np.array([1.0, 0.0])
        shift = (standoff[1] - gap) * unit
        ref[side_a] += shift * (~side_a).mean()  # the centroid stays where it is
        ref[~side_a] -= shift * side_a.mean()
        return ref

    def correct(self, agents: Iterable[tuple[int, ...]], positions_ne_m: FloatArray,
                vel_cmd_ne_m_s: FloatArray) -> FloatArray:
        """The commands (a row a vehicle, in vehicle_ids order) with each agent's members
        pulled back to their offsets; single vehicles' rows as they were."""
        out = np.array(vel_cmd_ne_m_s, dtype=np.float64, copy=True)
        present: set[tuple[int, ...]] = set()
        for agent in agents:
            if len(agent) < 2:
                continue
            present.add(agent)
            rows = [self._row[vid] for vid in agent]
            pos = positions_ne_m[rows]
            if not np.isfinite(pos).all():
                continue
            offset = pos - pos.mean(axis=0)
            ref = self._offsets_m.get(agent)
            if ref is None:
                ref = self._offsets_m[agent] = self._reference(agent, offset)
            error = ref - offset
            self.max_drift_m = max(self.max_drift_m, float(np.hypot(*error.T).max()))
            pull = KEEP_GAIN_1_S * error
            speed = np.hypot(*pull.T)[:, None]
            pull = np.where(speed > MAX_KEEP_M_S, pull * (MAX_KEEP_M_S / np.maximum(speed, 1e-9)),
                            pull)
            out[rows] += pull - pull.mean(axis=0)  # the agent's centroid is not moved
        for gone in set(self._offsets_m) - present:
            del self._offsets_m[gone]
        return out


def kept_together(agents: Sequence[tuple[int, ...]],
                  linked: Set[tuple[int, int]]) -> list[tuple[int, ...]]:
    """The agents to keep together: each pair linked in the open phase (indices into
    `agents`) as the one agent it becomes when the phase closes, the others as they are."""
    out: list[tuple[int, ...]] = []
    used: set[int] = set()
    for i, j in sorted(linked):
        out.append(tuple(sorted(agents[i] + agents[j])))
        used |= {i, j}
    out.extend(agent for k, agent in enumerate(agents) if k not in used)
    return out
