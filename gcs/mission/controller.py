"""The linking mission's guidance tick: positions in, velocity commands and events out.

Sans-I/O and clock-free: the caller passes the time and every vehicle's horizontal position
(north, east, metres, one common frame) at each guidance tick. The controller sequences the
phases with `LinkingPlan`, computes eq. 14 over the current agents, and gives every vehicle
its agent's command (an ensemble flies as one). A pair that comes within delta is reported
once (PAIR_LINKED, with a latch request for the backend); when every pair has linked, the
next phase starts in the same tick.

A pair is declared linked only on what can be confirmed (docs/estimators.md, "The link
rule"): by its distance when the pair's reported accuracy (`position_sigmas_m`, the pair's
sigma `pair_sigma`) lets one, k sqrt(2) sigma <= delta (none reported, RTK grade); else on
its latch's capture, or, with no latch (UNSUPPORTED, refused), as a standoff link within
`GuidanceParams.standoff_m`, flown as one agent from there, never closer on estimates.

It also watches safety: the smallest separation between vehicles of different agents that are
not mates, and collisions (such vehicles closer than collision_radius_m; mates are meant to
meet, so they are not collisions), each kept as a `Contact` (the pair, when it began, how
close it came) for the verdict.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping, Sequence, Set
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from gcs.guidance import GuidanceParams, LinkingPlan, Phase, potential, velocity_command
from gcs.guidance.params import pair_sigma
from gcs.guidance.phases import Ensemble
from gcs.guidance.sweep import SWEEP_GAIN_PER_S, SWEEP_MAX_FACTOR, sweep_offset
from gcs.mission.events import (
    Collision,
    MissionAborted,
    MissionCompleted,
    MissionEvent,
    MissionStarted,
    PairLinked,
    PhaseCompleted,
    PhaseStarted,
    VehicleLost,
)

FloatArray = NDArray[np.float64]

#: link_on "latch": how often (s) a pair of ensembles whose latch has not engaged is asked to
#: latch again, to the members then closest.
LATCH_REARM_S = 5.0


class MissionState(enum.Enum):
    READY = "ready"
    LINKING = "linking"
    COMPLETED = "completed"
    ABORTED = "aborted"


@dataclass(frozen=True)
class TickSample:
    """What one guidance tick saw, for the figures (recorded by the edges)."""

    t_s: float
    phase: int
    agent_pos_ne_m: FloatArray
    agent_potential: FloatArray
    pair_distance_m: FloatArray
    agent_vel_cmd_ne_m_s: FloatArray


@dataclass
class Contact:
    """One collision the station saw: two vehicles not meant to meet, closer than the
    collision radius from t_s on; distance_m is the closest they came while in contact."""

    vehicles: tuple[int, int]
    t_s: float
    distance_m: float


@dataclass
class TickOutput:
    """The controller's answer to one tick."""

    vel_cmd_ne_m_s: FloatArray  # (N, 2) in the order of vehicle_ids
    events: list[MissionEvent] = field(default_factory=list)
    latch_requests: list[tuple[Ensemble, Ensemble]] = field(default_factory=list)
    sample: TickSample | None = None


class LinkingController:
    """Runs the linking phases over a fixed set of vehicles."""

    def __init__(
        self,
        vehicle_ids: Sequence[int],
        params: GuidanceParams,
        phase_timeout_s: float = 600.0,
        collision_radius_m: float = 0.3,
    ) -> None:
        if phase_timeout_s <= 0:
            raise ValueError(f"phase timeout must be positive, got {phase_timeout_s}")
        self.params = params
        #: params.link_on: "distance" (the paper): a pair links within
        #: params.link_distance_m (delta unless position_sigma_m is set). "latch": a pair
        #: within that distance gets its latch request, and links only when the backend
        #: reports the latch engaged (`latch_engaged`), which a physical latch does on the
        #: true distance; a pair whose latch will not engage (`latch_settled` first: no
        #: latch, a refusal) links by distance.
        self.link_on = params.link_on
        self.plan = LinkingPlan(vehicle_ids, params.link_distance_m)
        self.phase_timeout_s = float(phase_timeout_s)
        self.collision_radius_m = float(collision_radius_m)
        self.state = MissionState.READY
        self.abort_reason: str | None = None
        #: When the current phase started (its first tick), pauses included.
        self.phase_started_t_s = 0.0
        #: Each finished phase's linking time: its span less the time it was paused.
        self.phase_durations_s: list[float] = []
        #: Each finished phase's paused time (`pause` to `resume`).
        self.phase_paused_s: list[float] = []
        #: The current phase's paused time so far (pauses that ended).
        self.paused_s = 0.0
        self._paused_since_t_s: float | None = None
        self.min_nonmate_separation_m = float("inf")
        self.collisions = 0
        #: Every collision seen, in the order they began (`collisions` counts them).
        self.contacts: list[Contact] = []
        self._in_contact: dict[tuple[int, int], Contact] = {}
        self._n = len(self.plan.vehicle_ids)
        self._last_pair_distance: dict[tuple[int, int], float] = {}
        #: With await_latches (a backend with physical latches), a pair linked by distance
        #: waits for `latch_settled`: its phase stays open and the guidance keeps pulling the
        #: two in, so that the latch can engage before the pair is flown as one agent.
        self.await_latches = False
        self._awaiting_latch: set[frozenset[Ensemble]] = set()
        #: link_on "latch": pairs whose latch was requested, engaged, or will not engage.
        self._latch_requested: set[frozenset[Ensemble]] = set()
        self._latch_engaged: set[frozenset[Ensemble]] = set()
        self._latch_absent: set[frozenset[Ensemble]] = set()
        self._latch_requested_t: dict[frozenset[Ensemble], float] = {}
        #: params.sweep_m_s: when each armed pair's sweep began.
        self._sweep_t0: dict[frozenset[Ensemble], float] = {}
        #: Each vehicle's reported horizontal accuracy (1-sigma per axis, m; the caller keeps
        #: it current); a vehicle absent reports 0. A pair's decides how it may link.
        self.position_sigmas_m: Mapping[int, float] = {}

    @property
    def vehicle_ids(self) -> tuple[int, ...]:
        return self.plan.vehicle_ids

    @property
    def pair_distances_m(self) -> Mapping[tuple[int, int], float]:
        """The current phase's pairs (agent indices) and their distances (m) at the last tick
        that steered; read-only."""
        return MappingProxyType(self._last_pair_distance)

    @property
    def finished(self) -> bool:
        return self.state in (MissionState.COMPLETED, MissionState.ABORTED)

    @property
    def paused(self) -> bool:
        return self._paused_since_t_s is not None

    def pause(self, t_s: float) -> None:
        """The operator paused the mission at t_s: the caller holds the vehicles and does not
        tick until `resume`; the time in between is no phase time (timeout, duration)."""
        if self._paused_since_t_s is None:
            self._paused_since_t_s = t_s

    def resume(self, t_s: float) -> float:
        """The pause ends at t_s; how long it lasted (s), 0 when there was none."""
        if self._paused_since_t_s is None:
            return 0.0
        paused_for = t_s - self._paused_since_t_s
        self._paused_since_t_s = None
        self.paused_s += paused_for
        return paused_for

    def _phase_time(self, t_s: float) -> float:
        """How long the current phase has been linking at t_s: since its start, less pauses."""
        ongoing = 0.0 if self._paused_since_t_s is None else t_s - self._paused_since_t_s
        return t_s - (self.phase_started_t_s + self.paused_s + ongoing)

    def abort(self, t_s: float, reason: str) -> MissionAborted:
        """Stop linking: every later tick commands zero velocity (hold)."""
        self.resume(t_s)  # a pause ends with the mission
        self.state = MissionState.ABORTED
        self.abort_reason = reason
        return MissionAborted(t_s, reason=reason)

    def latch_settled(self, a: Ensemble, b: Ensemble) -> None:
        """The backend's latch between these two agents engaged, or will not (no latch, a
        refusal, a timeout): their phase may complete."""
        key = frozenset((tuple(a), tuple(b)))
        self._awaiting_latch.discard(key)
        if key not in self._latch_engaged:
            self._latch_absent.add(key)  # link_on "latch": this pair links by distance

    def latch_engaged(self, a: Ensemble, b: Ensemble) -> None:
        """The backend's latch between these two agents engaged (a physical capture, on the
        true distance): with link_on "latch" the pair links at the next tick."""
        key = frozenset((tuple(a), tuple(b)))
        self._latch_engaged.add(key)
        self._latch_absent.discard(key)

    def pair_sigma_m(self, a: Ensemble, b: Ensemble) -> float:
        """The reported sigma of a pair of agents: each agent's is its least accurate
        member's, the pair's `pair_sigma` of the two."""
        sigmas = self.position_sigmas_m
        return pair_sigma(max(sigmas.get(v, 0.0) for v in a), max(sigmas.get(v, 0.0) for v in b))

    def distance_confirms(self, a: Ensemble, b: Ensemble) -> bool:
        """Whether an estimated distance can confirm this pair's link (else its latch, or a
        standoff link without one)."""
        return self.params.distance_confirms(self.pair_sigma_m(a, b))

    def _unconfirmable(self, phase: Phase) -> set[tuple[int, int]]:
        """The phase's pairs (agent indices) whose distance cannot confirm their link."""
        if not any(self.position_sigmas_m.values()):
            return set()
        return {pair for pair in phase.pairs
                if not self.distance_confirms(phase.agents[pair[0]], phase.agents[pair[1]])}

    def _link_on_latch(self, t_s: float, phase: Phase, distances: FloatArray,
                       out: TickOutput, *, pairs: Set[tuple[int, int]] | None = None,
                       standoff: bool = False) -> None:
        """Request the latch of a pair within its link distance; link a pair whose latch
        engaged, or, without a latch, one within that distance: by "distance" (link_on
        "latch", within the plan's link distance), or with `standoff` by "standoff" (within
        `GuidanceParams.standoff_m` of the pair's sigma). `pairs`: only these (None: all)."""
        plan = self.plan
        for k, pair in enumerate(phase.pairs):
            if pair in plan.linked or (pairs is not None and pair not in pairs):
                continue
            a, b = phase.agents[pair[0]], phase.agents[pair[1]]
            key, d = frozenset((a, b)), float(distances[k])
            reach_m = (self.params.standoff_m(self.pair_sigma_m(a, b)) if standoff
                       else plan.delta_m)
            by = None
            if key in self._latch_engaged:
                by = "latch"
            elif d <= reach_m:
                if key in self._latch_absent:
                    by = "standoff" if standoff else "distance"
                elif key not in self._latch_requested:
                    self._latch_requested.add(key)
                    self._latch_requested_t[key] = t_s
                    out.latch_requests.append((a, b))
            if (by is None and key in self._latch_requested and key not in self._latch_absent
                    and (len(a) > 1 or len(b) > 1)
                    and t_s - self._latch_requested_t.get(key, t_s) >= LATCH_REARM_S):
                # An ensemble's closest members change as it turns about its mate: the latch
                # request again, to the members closest now (the earlier ones stay armed).
                self._latch_requested_t[key] = t_s
                out.latch_requests.append((a, b))
            if by is not None:
                plan.mark_linked(pair)
                out.events.append(PairLinked(
                    t_s, phase=phase.index, pair=[list(a), list(b)], distance_m=d, by=by,
                    separation_m=reach_m if by == "standoff" else None))

    def _update(self, phase: Phase, agent_pos: FloatArray,
                unconfirmable: Set[tuple[int, int]]) -> list[tuple[int, int]]:
        """link_on "distance": the pairs now within the link distance, linked (those whose
        distance cannot confirm a link left out)."""
        if not unconfirmable:
            return self.plan.update(agent_pos)
        newly = [pair for pair, d in zip(phase.pairs, self.plan.pair_distances(agent_pos),
                                         strict=True)
                 if pair not in self.plan.linked and pair not in unconfirmable
                 and d <= self.plan.delta_m]
        for pair in newly:
            self.plan.mark_linked(pair)
        return newly

    def _latch_pending(self) -> bool:
        """Whether a pair of the current phase still waits for its latch."""
        phase = self.plan.phase
        if phase is None or not self._awaiting_latch:
            return False
        return any(frozenset((phase.agents[i], phase.agents[j])) in self._awaiting_latch
                   for i, j in phase.pairs)

    def drop_vehicle(self, t_s: float, vehicle_id: int, reason: str) -> VehicleLost:
        """A vehicle is lost: the mission goes on without it (see LinkingPlan.drop_vehicle)."""
        self.plan.drop_vehicle(vehicle_id)
        return VehicleLost(t_s, vehicle=vehicle_id, reason=reason)

    def tick(self, t_s: float, vehicle_pos_ne_m: FloatArray) -> TickOutput:
        """One guidance tick. Rows of dropped vehicles are ignored (they may be NaN)."""
        pos = np.asarray(vehicle_pos_ne_m, dtype=np.float64)
        out = TickOutput(vel_cmd_ne_m_s=np.zeros((self._n, 2)))
        if self.finished:
            return out
        active = self.plan.agent_rows() >= 0
        if not np.all(np.isfinite(pos[active])):
            out.events.append(self.abort(t_s, "non-finite vehicle position"))
            return out
        plan = self.plan
        if self.state is MissionState.READY:
            self.state = MissionState.LINKING
            out.events.append(
                MissionStarted(t_s, vehicles=list(plan.vehicle_ids), phases=plan.total_phases)
            )
        if not plan.agents:  # never complete vacuously: nobody is left to link
            out.events.append(self.abort(t_s, "every vehicle left the mission"))
            return out
        agent_pos = plan.agent_positions(pos)
        if plan.phase is None and len(plan.agents) > 1:
            out.events.append(self._start_phase(t_s, agent_pos))

        # Link the pairs now within delta; close the phase (and open the next) when all are.
        while plan.phase is not None:
            phase = plan.phase
            distances = plan.pair_distances(agent_pos)
            unconfirmable = self._unconfirmable(phase)
            if unconfirmable:  # their latch's capture, or a standoff link without a latch
                self._link_on_latch(t_s, phase, distances, out, pairs=unconfirmable,
                                    standoff=True)
            if self.link_on == "latch":
                self._link_on_latch(t_s, phase, distances, out,
                                    pairs=set(phase.pairs) - unconfirmable)
            for pair in (self._update(phase, agent_pos, unconfirmable)
                         if self.link_on == "distance" else ()):
                a, b = phase.agents[pair[0]], phase.agents[pair[1]]
                out.latch_requests.append((a, b))
                if self.await_latches:
                    self._awaiting_latch.add(frozenset((a, b)))
                d = float(distances[phase.pairs.index(pair)])
                out.events.append(
                    PairLinked(t_s, phase=phase.index, pair=[list(a), list(b)], distance_m=d,
                               by="distance")
                )
            if not plan.is_phase_complete() or self._latch_pending():
                break
            duration = self._phase_time(t_s)
            self.phase_durations_s.append(duration)
            self.phase_paused_s.append(self.paused_s)
            plan.finish_phase()
            out.events.append(PhaseCompleted(t_s, phase=phase.index, duration_s=duration))
            agent_pos = plan.agent_positions(pos)
            if len(plan.agents) > 1:
                out.events.append(self._start_phase(t_s, agent_pos))

        if plan.phase is None:
            self.state = MissionState.COMPLETED
            ensemble = sorted(plan.agents[0]) if plan.agents else []
            out.events.append(
                MissionCompleted(t_s, phases=len(plan.history), ensemble=ensemble)
            )
            return out

        phase = plan.phase
        if self._phase_time(t_s) > self.phase_timeout_s:
            out.events.append(
                self.abort(
                    t_s,
                    f"phase {phase.index} exceeded its timeout of {self.phase_timeout_s:g} s "
                    f"({len(phase.pairs) - len(plan.linked)} pair(s) not linked)",
                )
            )
            return out

        mates = np.asarray(phase.mates, dtype=np.intp)
        agent_cmd = velocity_command(agent_pos, mates, self.params)
        if self.params.sweep_m_s is not None:
            self._sweep(t_s, phase, agent_pos, agent_cmd)
        rows = plan.agent_rows()
        out.vel_cmd_ne_m_s[active] = agent_cmd[rows[active]]
        out.events.extend(self._watch_separation(t_s, pos, rows, mates))
        pair_distance = plan.pair_distances(agent_pos)
        self._last_pair_distance = dict(zip(phase.pairs, map(float, pair_distance), strict=True))
        out.sample = TickSample(
            t_s=t_s,
            phase=phase.index,
            agent_pos_ne_m=agent_pos,
            agent_potential=potential(agent_pos, mates, self.params),
            pair_distance_m=pair_distance,
            agent_vel_cmd_ne_m_s=agent_cmd,
        )
        return out

    def _sweep(self, t_s: float, phase: Phase, agent_pos: FloatArray,
               agent_cmd: FloatArray) -> None:
        """params.sweep_m_s: each pair of two single vehicles whose latch is armed, not
        engaged, flies its relative position along the sweep (gcs.guidance.sweep); the
        pair's mean command is kept. Ensembles (rigid groups) are left to the law: they
        answer a command seconds late, and a spiral flown so diverged (docs/estimators.md)."""
        speed, radius = self.params.sweep_m_s, self.params.sweep_radius_m
        assert speed is not None
        for i, j in phase.pairs:
            key = frozenset((phase.agents[i], phase.agents[j]))
            if ((i, j) in self.plan.linked or key not in self._latch_requested
                    or key in self._latch_absent
                    or len(phase.agents[i]) > 1 or len(phase.agents[j]) > 1):
                continue
            q, q_rate = sweep_offset(t_s - self._sweep_t0.setdefault(key, t_s), speed, radius)
            u = q_rate + SWEEP_GAIN_PER_S * (q - (agent_pos[i] - agent_pos[j]))
            u *= min(1.0, SWEEP_MAX_FACTOR * speed / max(float(np.hypot(*u)), 1e-9))
            mean = 0.5 * (agent_cmd[i] + agent_cmd[j])
            agent_cmd[i], agent_cmd[j] = mean + 0.5 * u, mean - 0.5 * u

    def _start_phase(self, t_s: float, agent_pos: FloatArray) -> PhaseStarted:
        phase: Phase = self.plan.start_phase(agent_pos)
        self.phase_started_t_s = t_s
        self.paused_s = 0.0
        return PhaseStarted(
            t_s,
            phase=phase.index,
            of=self.plan.total_phases,
            agents=[list(a) for a in phase.agents],
            pairs=phase.pairs_as_ensembles(),
            unmated=[list(phase.agents[i]) for i in phase.unmated],
        )

    def _watch_separation(
        self, t_s: float, pos: FloatArray, rows: NDArray[np.intp], mates: NDArray[np.intp]
    ) -> list[MissionEvent]:
        """Track the closest non-mated approach and report new collisions."""
        dx = pos[:, 0, None] - pos[None, :, 0]
        dy = pos[:, 1, None] - pos[None, :, 1]
        dist = np.hypot(dx, dy)
        agent_i, agent_j = rows[:, None], rows[None, :]
        both_active = (agent_i >= 0) & (agent_j >= 0)
        nonmate = both_active & (agent_i != agent_j) & (mates[agent_i] != agent_j)
        if not nonmate.any():
            return []
        self.min_nonmate_separation_m = min(
            self.min_nonmate_separation_m, float(dist[nonmate].min())
        )
        close = np.argwhere(np.triu(nonmate & (dist < self.collision_radius_m), 1))
        touching = {(self.vehicle_ids[i], self.vehicle_ids[j]): float(dist[i, j])
                    for i, j in close}
        events: list[MissionEvent] = []
        still: dict[tuple[int, int], Contact] = {}
        for (a, b), d_m in sorted(touching.items()):
            contact = self._in_contact.get((a, b))
            if contact is None:
                self.collisions += 1
                contact = Contact((a, b), t_s, d_m)
                self.contacts.append(contact)
                events.append(Collision(t_s, vehicles=[a, b], radius_m=self.collision_radius_m))
            contact.distance_m = min(contact.distance_m, d_m)
            still[(a, b)] = contact
        self._in_contact = still
        return events
