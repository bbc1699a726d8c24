"""The physical latches of a linking mission over MAVLink: which two vehicles of a pair to
latch, the latch command to each (docs/mavlink.md, MAV_CMD_USER_1), their answers, and the
vehicles' LATCH reports that confirm an engagement.

APPROACH goes out when a phase pairs two agents (their meeting is then no collision in
`link-sim`), ARM when the pair is within delta. The controller (with `await_latches`) keeps
the pair's phase open until `settle`: the latch engaged, will not (no latch: a virtual link;
a refusal), or was given up after LATCH_ENGAGE_TIMEOUT_S. A missing acknowledgement is no
refusal: the 1 Hz LATCH reports decide. `counts` (physical, virtual, refused, unengaged) go
into summary.json and the verdict.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mission import LinkingController, MissionEvent
from gcs.mission.events import LatchEngaged, LatchNotEngaged, VirtualLink
from gcs.station.commands import CommandError, result_name
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack
from linkwire.latch import LatchAction

#: How long (simulated s) a pair linked by distance waits for its latch to engage, the guidance
#: still pulling the two in, before its phase goes on without it (counted `unengaged`).
LATCH_ENGAGE_TIMEOUT_S = 15.0

Pair = tuple[tuple[int, ...], tuple[int, ...]]


class LatchCoordinator:
    """The latches of one mission's phases."""

    def __init__(self, station: Station, fleet: list[VehicleTrack],
                 controller: LinkingController, record: Callable[[MissionEvent], None],
                 counts: dict[str, int]) -> None:
        self.station = station
        self.fleet = fleet
        self.controller = controller
        self.record = record
        #: physical: engaged; virtual: no latch (UNSUPPORTED), flown as one; refused: the latch
        #: answered otherwise; unengaged: armed at delta, never confirmed (see `finish`).
        self.counts = counts
        self.tasks: set[asyncio.Task[None]] = set()
        self.armed: dict[Pair, tuple[VehicleTrack, VehicleTrack]] = {}
        self.armed_at_s: dict[Pair, float] = {}
        self.engaged: set[Pair] = set()
        self.virtual: set[Pair] = set()
        self.given_up: set[Pair] = set()
        #: The member pairs the latch went to: meant to meet, their contact is no collision.
        self.docking: set[frozenset[int]] = set()

    def _now(self) -> float:
        return self.station.clock.now_s()

    def _settle(self, pair: Pair) -> None:
        """The pair's latch engaged or will not: its phase may complete."""
        self.controller.latch_settled(*pair)

    async def drain(self, timeout_wall_s: float) -> None:
        """Wait (at most timeout_wall_s) for the latch commands still in flight."""
        if self.tasks:
            await asyncio.wait(self.tasks, timeout=timeout_wall_s)

    def finish(self) -> None:
        """The mission's linking is over: count the latches armed and never confirmed."""
        self.counts["unengaged"] = len(set(self.armed) - self.engaged)

    def start(
        self, a: tuple[int, ...], b: tuple[int, ...], pos: NDArray[np.float64],
        action: LatchAction,
    ) -> None:
        """Send the latch command to the two closest members of a pair's ensembles, each
        towards the other (docs/mavlink.md): APPROACH when the phase pairs them (their meeting
        is then no collision), ARM once the pair is within delta (it engages within the
        vehicle's capture distance, at once if already there). Engaging only at delta keeps
        the paper's rule: ensembles link when their centroids are within delta, which a rigid
        latch made earlier, at the closest members' capture distance, would freeze short of.
        Vehicles that answered UNSUPPORTED once are flown as a virtual link, not asked again."""
        pair = (a, b)
        by_id = {t.vehicle_id: k for k, t in enumerate(self.fleet)}
        members_a = [v for v in a if not self.fleet[by_id[v]].lost]
        members_b = [v for v in b if not self.fleet[by_id[v]].lost]
        if not members_a or not members_b:
            self._settle(pair)
            return
        va, vb = min(((x, y) for x in members_a for y in members_b),
                     key=lambda xy: float(np.hypot(*(pos[by_id[xy[0]]] - pos[by_id[xy[1]]]))))
        self.docking.add(frozenset((va, vb)))  # these two are meant to meet: no collision
        if pair in self.virtual or pair in self.engaged:
            self._settle(pair)
            return
        ta, tb = self.fleet[by_id[va]], self.fleet[by_id[vb]]
        if ta.key.network != tb.key.network:  # a sysid means nothing on the other network
            if action is LatchAction.ARM:
                self.virtual.add(pair)
                self.counts["virtual"] += 1
                self.record(VirtualLink(
                    self._now(), pair=[list(a), list(b)],
                    reason=f"{ta.name} and {tb.name} are on different networks: no physical "
                    "latch, the pair flies one command"))
                self._settle(pair)
            return
        if action is LatchAction.ARM:
            self.armed[pair] = (ta, tb)
            self.armed_at_s.setdefault(pair, self.station.clock.now_s())
        task = asyncio.create_task(self._latch(ta, tb, pair, action))
        self.tasks.add(task)
        task.add_done_callback(self.tasks.discard)

    async def _latch(self, ta: VehicleTrack, tb: VehicleTrack,
                     pair: tuple[tuple[int, ...], tuple[int, ...]],
                     action: LatchAction) -> None:
        ensembles = [list(pair[0]), list(pair[1])]
        try:
            results = await asyncio.gather(self.station.latch(ta.key, tb.sysid, action),
                                           self.station.latch(tb.key, ta.sysid, action))
        except CommandError:
            # No acknowledgement (a lossy link) is no refusal: the ARM may well have arrived.
            # The vehicles' LATCH reports decide (confirm), or the engage timeout.
            return
        if mavlink.MAV_RESULT_UNSUPPORTED in results:
            self._not_armed(pair)
            self._settle(pair)
            self.virtual.add(pair)
            self.counts["virtual"] += 1
            self.record(VirtualLink(
                self._now(), pair=ensembles,
                reason="no physical latch (UNSUPPORTED): the pair flies one command"))
        elif action is LatchAction.APPROACH:
            return  # a refusal is reported by the ARM at delta
        elif any(r != mavlink.MAV_RESULT_ACCEPTED for r in results):
            self._not_armed(pair)
            self.counts["refused"] += 1
            self.record(VirtualLink(self._now(), pair=ensembles, reason="latch answered "
                                    + "/".join(result_name(r) for r in results)))
            self._settle(pair)

    def _not_armed(self, pair: Pair) -> None:
        """A latch that answered it will not engage (virtual, refused) is counted so, once:
        never again `unengaged`, nor given up on."""
        self.armed.pop(pair, None)
        self.armed_at_s.pop(pair, None)

    def confirm(self) -> None:
        """A latch report that puts both armed vehicles in one rigid group: engaged."""
        for pair, (ta, tb) in list(self.armed.items()):
            if pair in self.engaged or ta.latch_group_sysid is None:
                continue
            # Both are on one network (start arms no other pair), where a group's
            # lowest sysid names it.
            if ta.latch_group_sysid == tb.latch_group_sysid:
                self.engaged.add(pair)
                self.counts["physical"] += 1
                self.record(LatchEngaged(self._now(), pair=[list(pair[0]), list(pair[1])],
                                         vehicles=[ta.vehicle_id, tb.vehicle_id]))
                self.controller.latch_engaged(*pair)
                self._settle(pair)

    def expire(self, now: float) -> None:
        """A latch armed LATCH_ENGAGE_TIMEOUT_S ago and still open: give up waiting (the
        pair stays `unengaged`, and the verdict says so). With link_on "latch" nobody gives
        up: the pair links on its capture or the phase times out; nor for a pair whose
        distance cannot confirm its link (its capture is the only confirmation)."""
        if self.controller.link_on == "latch":
            return
        for pair, since in list(self.armed_at_s.items()):
            if (pair in self.engaged or pair in self.given_up
                    or not self.controller.distance_confirms(*pair)):
                continue
            if now - since > LATCH_ENGAGE_TIMEOUT_S:
                self.given_up.add(pair)
                ta, tb = self.armed[pair]
                self.record(LatchNotEngaged(
                    self._now(), pair=[list(pair[0]), list(pair[1])],
                    vehicles=[ta.vehicle_id, tb.vehicle_id],
                    reason=f"armed {LATCH_ENGAGE_TIMEOUT_S:g} s ago, no LATCH report puts them "
                    "in one group"))
                self._settle(pair)

