"""The linking phases as a pure state machine (no I/O, no clock).

Agents are ensembles: sorted tuples of vehicle ids. A phase selects mates over the current
agents with Algorithm 1 (an ensemble's position is the centroid of its vehicles), then waits
until every mated pair has come within delta. A pair that once came within delta is linked for
good (the latch holds it). When every pair is linked the phase is complete, and `finish_phase`
merges each pair into one agent; an agent left without a mate (odd count) carries over. Phases
repeat until one agent remains: ceil(log2(n)) phases for n vehicles.

Order of the next phase's agents: walking the agents in index order, a pair appears where its
lower-indexed agent stood, an unmated agent where it stood. Algorithm 1 visits agents in that
order in the next phase.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from gcs.guidance.mates import NO_MATE, select_mates

Ensemble = tuple[int, ...]


class PhaseState(enum.Enum):
    """Where the plan stands."""

    IDLE = "idle"  # between phases (or before the first)
    FLYING = "flying"  # a phase is in progress: some mated pair has not linked yet
    COMPLETE = "complete"  # every mated pair of the phase has linked
    DONE = "done"  # one agent remains: the mission's linking is over


@dataclass(frozen=True)
class Phase:
    """One linking phase: its agents, their mates, and the mated pairs (i < j)."""

    index: int  # 1-based, as in the paper's figures
    agents: tuple[Ensemble, ...]
    mates: tuple[int, ...]
    pairs: tuple[tuple[int, int], ...]

    @property
    def unmated(self) -> tuple[int, ...]:
        """Indices of the agents without a mate (at most one with Algorithm 1)."""
        return tuple(i for i, m in enumerate(self.mates) if m == NO_MATE)

    def pairs_as_ensembles(self) -> list[list[list[int]]]:
        """The pairs as pairs of vehicle-id lists, as summary.json records them."""
        return [[list(self.agents[i]), list(self.agents[j])] for i, j in self.pairs]


def phase_count(n_vehicles: int) -> int:
    """ceil(log2(n)) phases link n vehicles into one (0 for a single vehicle)."""
    if n_vehicles < 1:
        raise ValueError(f"need at least one vehicle, got {n_vehicles}")
    return math.ceil(math.log2(n_vehicles))


class LinkingPlan:
    """Sequences the linking phases over a fixed list of vehicle ids."""

    def __init__(self, vehicle_ids: Sequence[int], delta_m: float) -> None:
        ids = [int(v) for v in vehicle_ids]
        if not ids:
            raise ValueError("a linking plan needs at least one vehicle")
        if len(set(ids)) != len(ids):
            raise ValueError(f"vehicle ids must be unique, got {ids}")
        if not delta_m > 0:
            raise ValueError(f"delta must be positive, got {delta_m}")
        self.vehicle_ids: tuple[int, ...] = tuple(ids)
        self.delta_m = float(delta_m)
        self._row = {vid: k for k, vid in enumerate(ids)}
        self.agents: list[Ensemble] = [(vid,) for vid in ids]
        self._membership: tuple[NDArray[np.float64], NDArray[np.intp]] | None = None
        self.dropped: set[int] = set()
        self.phase: Phase | None = None
        self.history: list[Phase] = []
        self.linked: set[tuple[int, int]] = set()
        self.total_phases = phase_count(len(ids))
        self._rejoining: list[int] = []

    @property
    def state(self) -> PhaseState:
        if self.phase is not None:
            return PhaseState.COMPLETE if self.is_phase_complete() else PhaseState.FLYING
        return PhaseState.DONE if len(self.agents) <= 1 else PhaseState.IDLE

    def _agent_membership(self) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
        """(averaging matrix (agents x vehicles), agent row of each vehicle or -1 for a dropped
        vehicle), cached."""
        if self._membership is None:
            rows = np.full(len(self.vehicle_ids), -1, dtype=np.intp)
            for k, ensemble in enumerate(self.agents):
                for vid in ensemble:
                    rows[self._row[vid]] = k
            average = np.zeros((len(self.agents), len(self.vehicle_ids)))
            member = rows >= 0
            average[rows[member], np.flatnonzero(member)] = 1.0
            average /= average.sum(axis=1, keepdims=True)
            self._membership = (average, rows)
        return self._membership

    def agent_positions(self, vehicle_positions: NDArray[np.float64]) -> NDArray[np.float64]:
        """Centroids of the current agents, from (N, 2) positions in `vehicle_ids` order."""
        pos = np.asarray(vehicle_positions, dtype=np.float64)
        if pos.shape != (len(self.vehicle_ids), 2):
            raise ValueError(f"expected ({len(self.vehicle_ids)}, 2) positions, got {pos.shape}")
        average, rows = self._agent_membership()
        if self.dropped:  # a dropped vehicle's position (maybe NaN) must not leak into sums
            pos = np.where((rows >= 0)[:, None], pos, 0.0)
        centroids: NDArray[np.float64] = average @ pos
        return centroids

    def agent_rows(self) -> NDArray[np.intp]:
        """For each vehicle (in `vehicle_ids` order), the index of its agent (-1: dropped)."""
        return self._agent_membership()[1]

    def start_phase(self, agent_positions: NDArray[np.float64]) -> Phase:
        """Select mates over the current agents and begin the next phase."""
        if self.phase is not None:
            raise RuntimeError("a phase is already in progress")
        if len(self.agents) <= 1:
            raise RuntimeError("linking is complete: no phase to start")
        mates = select_mates(agent_positions)
        pairs = tuple((i, int(j)) for i, j in enumerate(mates) if j > i)
        self.phase = Phase(
            index=len(self.history) + 1,
            agents=tuple(self.agents),
            mates=tuple(int(j) for j in mates),
            pairs=pairs,
        )
        self.linked = set()
        return self.phase

    def pair_distances(self, agent_positions: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance of each mated pair of the current phase, in metres."""
        phase = self._require_phase()
        if not phase.pairs:
            return np.zeros(0)
        idx = np.array(phase.pairs)
        diff = agent_positions[idx[:, 0]] - agent_positions[idx[:, 1]]
        return np.asarray(np.hypot(diff[:, 0], diff[:, 1]), dtype=np.float64)

    def update(self, agent_positions: NDArray[np.float64]) -> list[tuple[int, int]]:
        """Mark the pairs now within delta as linked; return the newly linked ones."""
        phase = self._require_phase()
        newly = [
            pair
            for pair, d in zip(phase.pairs, self.pair_distances(agent_positions), strict=True)
            if pair not in self.linked and d <= self.delta_m
        ]
        self.linked.update(newly)
        return newly

    def mark_linked(self, pair: tuple[int, int]) -> None:
        """Record a pair as linked by other means (e.g. a latch that reported engagement)."""
        phase = self._require_phase()
        if pair not in phase.pairs:
            raise ValueError(f"{pair} is not a pair of phase {phase.index}")
        self.linked.add(pair)

    def is_phase_complete(self) -> bool:
        phase = self._require_phase()
        return all(pair in self.linked for pair in phase.pairs)

    def finish_phase(self) -> list[Ensemble]:
        """Merge every linked pair into one agent and close the phase; returns the new agents."""
        phase = self._require_phase()
        if not self.is_phase_complete():
            raise RuntimeError(f"phase {phase.index} still has unlinked pairs")
        merged: list[Ensemble] = []
        for i, j in enumerate(phase.mates):
            if j == NO_MATE:
                merged.append(phase.agents[i])
            elif j > i:
                merged.append(tuple(sorted(phase.agents[i] + phase.agents[j])))
        self.history.append(phase)
        self.agents = merged
        self._membership = None
        self.phase = None
        self.linked = set()
        self._apply_rejoins()
        return self.agents

    def rejoin_vehicle(self, vehicle_id: int) -> None:
        """A dropped vehicle comes back: it is an agent of its own from the next phase on (at
        once when no phase is in progress)."""
        if vehicle_id not in self.dropped or vehicle_id in self._rejoining:
            return
        self._rejoining.append(vehicle_id)
        if self.phase is None:
            self._apply_rejoins()

    def _apply_rejoins(self) -> None:
        if not self._rejoining:
            return
        for vid in self._rejoining:
            self.dropped.discard(vid)
            self.agents.append((vid,))
        self._rejoining = []
        self._membership = None
        if len(self.agents) > 1:
            self.total_phases = max(self.total_phases,
                                    len(self.history) + phase_count(len(self.agents)))

    def drop_vehicle(self, vehicle_id: int) -> None:
        """Take a lost vehicle out of the plan; the mission goes on without it.

        Its ensemble continues with its other members; an agent left empty disappears, and its
        mate in the current phase becomes unmated (it carries over to the next phase, where it
        pairs again). Pairs already linked stay linked.
        """
        if vehicle_id not in self._row or vehicle_id in self.dropped:
            return
        self.dropped.add(vehicle_id)
        self._membership = None

        def without(agent: Ensemble) -> Ensemble:
            return tuple(v for v in agent if v != vehicle_id)

        if self.phase is None:
            self.agents = [a for a in map(without, self.agents) if a]
            return
        old = self.phase
        keep = [i for i, a in enumerate(old.agents) if without(a)]
        new_index = {old_i: new_i for new_i, old_i in enumerate(keep)}
        mates = tuple(
            new_index.get(old.mates[i], NO_MATE) if old.mates[i] != NO_MATE else NO_MATE
            for i in keep
        )
        self.phase = Phase(
            index=old.index,
            agents=tuple(without(old.agents[i]) for i in keep),
            mates=mates,
            pairs=tuple((i, j) for i, j in enumerate(mates) if j > i),
        )
        self.agents = list(self.phase.agents)
        self.linked = {
            (new_index[i], new_index[j]) for i, j in self.linked
            if i in new_index and j in new_index
        }

    def _require_phase(self) -> Phase:
        if self.phase is None:
            raise RuntimeError("no phase in progress")
        return self.phase
