"""The flight around the linking phases: take-off, offboard control, and the end (HOLD for
everyone, or LAND), each end confirmed by every vehicle (docs/ground-station.md).

- `take_off`: ArduCopter to GUIDED first, then arm and MAV_CMD_NAV_TAKEOFF for each vehicle;
  every one must reach the mission's altitude within `takeoff_timeout_s` (a vehicle that
  disarmed on the ground is armed and sent off again, three times at most);
- `enter_offboard`: hold setpoints streamed for 1 s (PX4 needs more than 2 Hz before it
  accepts OFFBOARD), then PX4 to OFFBOARD (ArduCopter already is in GUIDED);
- `hold_all`, `land_all`: the end; a vehicle that neither acknowledges the HOLD nor shows it in
  its heartbeat within END_CONFIRM_S is named in `end_unconfirmed` (and by the verdict); the
  landing must end disarmed within `landing_timeout_s`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable, Sequence
from typing import Any

from gcs.loopclock import wall_s
from gcs.mission import MissionEvent
from gcs.mission.events import EndConfirmed, Hold, Landed, OffboardEntered, TakeoffComplete
from gcs.station.commands import CommandError
from gcs.station.config import RunConfig, StationError, first_ten
from gcs.station.frame import CommonFrame
from gcs.station.preflight import refuse_conflicts
from gcs.station.setpoints import Setpoints
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack

log = logging.getLogger(__name__)

#: How long (simulated s) the end waits for every heartbeat to show HOLD.
END_CONFIRM_S = 3.0
#: The slowest default landing descent of the autopilots flown: ArduCopter's LAND_SPEED
#: (50 cm/s; PX4's MPC_LAND_SPEED is 0.7 m/s).
LAND_DESCENT_M_S = 0.5
#: What a landing takes beyond the descent (simulated s): touchdown, the autopilot's landing
#: detector, its disarm. From the default 10 m: 20 s + 50 s = 70 s.
LAND_MARGIN_S = 50.0


def landing_timeout_s(altitude_m: float) -> float:
    """How long (simulated s) a landing from altitude_m may take until every vehicle
    disarmed: the descent at LAND_DESCENT_M_S, then LAND_MARGIN_S."""
    return altitude_m / LAND_DESCENT_M_S + LAND_MARGIN_S


def raise_first(results: Sequence[Any]) -> None:
    """The first failure of a gather: a refused command as a StationError (it names its
    vehicle), anything else as it is."""
    for r in results:
        if isinstance(r, CommandError):
            raise StationError(str(r))
        if isinstance(r, BaseException):
            raise r


async def on_each(fleet: Sequence[VehicleTrack], action: Callable[[VehicleTrack], Any]) -> None:
    """Run an action on every vehicle still in the mission at once; the first failure names
    its vehicle."""
    results = await asyncio.gather(*(action(t) for t in fleet if not t.lost),
                                   return_exceptions=True)
    raise_first(results)


class Flight:
    """Take-off, offboard and the end of one mission's fleet."""

    def __init__(self, cfg: RunConfig, station: Station,
                 record: Callable[[MissionEvent], None]) -> None:
        self.cfg = cfg
        self.station = station
        self.record = record
        #: Vehicles whose final HOLD or LAND was neither acknowledged nor seen in a heartbeat.
        self.end_unconfirmed: list[int] = []

    def _now(self) -> float:
        return self.station.clock.now_s()

    async def take_off(self, fleet: list[VehicleTrack], frame: CommonFrame,
                       setpoints: Setpoints) -> None:
        cfg, st, clock = self.cfg, self.station, self.station.clock
        amsl = frame.reference.alt_m + cfg.altitude_m

        #: When each vehicle's ARM was acknowledged: only a heartbeat sent after it can say
        #: that the vehicle disarmed again (the one before still says disarmed).
        armed_ack_s: dict[int, float] = {}

        async def one(t: VehicleTrack) -> None:
            if t.profile.takes_off_in_offboard:  # ArduCopter: GUIDED, arm, then take off
                await st.set_mode(t.key, t.profile.offboard_mode())
            await st.arm(t.key)
            armed_ack_s[t.vehicle_id] = clock.now_s()
            await st.takeoff(t, amsl, cfg.altitude_m)

        await on_each(fleet, one)
        deadline = clock.now_s() + cfg.takeoff_timeout_s
        retakes: dict[int, int] = {}
        while True:
            low = [t for t in fleet
                   if not t.lost and setpoints.altitude_of(t) < cfg.altitude_m - 0.5]
            if not low:
                break
            # A vehicle that disarmed on the ground before it took off (PX4's auto-disarm when
            # the take-off came late, e.g. over a lossy link) is armed and sent off again.
            grounded = [t for t in low if not t.armed and retakes.get(t.vehicle_id, 0) < 3
                        and t.heartbeat_s > armed_ack_s.get(t.vehicle_id, math.inf)]
            for t in grounded:
                retakes[t.vehicle_id] = retakes.get(t.vehicle_id, 0) + 1
                log.warning("%s disarmed on the ground: arming and taking off again", t.name,
                            extra={"vehicle": t.vehicle_id})
            if grounded:
                raise_first(await asyncio.gather(*(one(t) for t in grounded),
                                                 return_exceptions=True))
            refuse_conflicts(st, fleet, "take-off")
            if clock.now_s() > deadline:
                names = ", ".join(f"{t.name} at {setpoints.altitude_of(t):.1f} m"
                                  for t in low[:6])
                raise StationError(f"take-off: not at {cfg.altitude_m:g} m after "
                                   f"{cfg.takeoff_timeout_s:g} s: {names}")
            await clock.sleep(0.2)
        self.record(TakeoffComplete(self._now(), altitude_m=cfg.altitude_m))

    async def enter_offboard(self, fleet: list[VehicleTrack], setpoints: Setpoints) -> None:
        """Stream hold setpoints for 1 s (PX4 needs > 2 Hz before OFFBOARD), then switch."""
        clock = self.station.clock
        t_end = clock.now_s() + 1.0
        while clock.now_s() < t_end:
            for t in fleet:
                setpoints.hold(t)
            await clock.sleep(1.0 / self.cfg.rate_hz)

        async def one(t: VehicleTrack) -> None:
            if not t.profile.takes_off_in_offboard:  # PX4: OFFBOARD once setpoints stream
                await self.station.set_mode(t.key, t.profile.offboard_mode())

        stream = asyncio.create_task(self.stream_hold(fleet, setpoints))
        try:
            await on_each(fleet, one)
            deadline = clock.now_s() + 5.0
            while not all(t.in_offboard for t in fleet):
                refuse_conflicts(self.station, fleet, "offboard")
                if clock.now_s() > deadline:
                    names = ", ".join(f"{t.name} in {t.mode}" for t in fleet
                                      if not t.in_offboard)
                    raise StationError(f"offboard: not following setpoints: {names}")
                await clock.sleep(0.1)
        finally:
            stream.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await stream
        self.record(OffboardEntered(self._now()))

    async def stream_hold(self, fleet: list[VehicleTrack], setpoints: Setpoints) -> None:
        """Hold setpoints to every vehicle at the guidance rate, until cancelled."""
        while True:
            for t in fleet:
                setpoints.hold(t)
            await self.station.clock.sleep(1.0 / self.cfg.rate_hz)

    # --- the end ----------------------------------------------------------------------------
    async def hold_all(self, flying: list[VehicleTrack], reason: str) -> None:
        """HOLD for every vehicle in the mission; each must acknowledge it or show it in its
        heartbeat within END_CONFIRM_S, else it is named in `end_unconfirmed`."""
        sent_s = self.station.clock.now_s()
        results = await asyncio.gather(*(self.station.hold(t) for t in flying),
                                       return_exceptions=True)
        failed = [str(r) for r in results if isinstance(r, BaseException)]
        acked = {t.vehicle_id for t, r in zip(flying, results, strict=True)
                 if not isinstance(r, BaseException)}
        self.record(Hold(self._now(), reason=reason, failed=failed))
        await self._confirm_end(flying, acked, "HOLD",
                                lambda t: t.in_hold and t.heartbeat_s > sent_s)

    async def _confirm_end(self, flying: list[VehicleTrack], acked: set[int], what: str,
                           shows: Callable[[VehicleTrack], bool]) -> None:
        clock = self.station.clock
        deadline = clock.now_s() + END_CONFIRM_S
        wall_deadline = wall_s() + max(END_CONFIRM_S / self.cfg.speed, 1.0)
        while True:
            missing = [t for t in flying if t.vehicle_id not in acked and not shows(t)]
            if not missing or clock.now_s() > deadline or wall_s() > wall_deadline:
                break
            await clock.sleep(0.1)
        unconfirmed = sorted(t.vehicle_id for t in missing)
        self.end_unconfirmed = sorted(set(self.end_unconfirmed) | set(unconfirmed))
        if unconfirmed:
            names = first_ten(t.name for t in missing)
            log.warning("warning: %s not confirmed (no acknowledgement, not in the heartbeat) "
                        "by %s", what, names, extra={"vehicles": unconfirmed})
        self.record(EndConfirmed(
            self._now(), what=what,
            confirmed=sorted(t.vehicle_id for t in flying if t not in missing),
            unconfirmed=unconfirmed))

    async def land_all(self, flying: list[VehicleTrack]) -> None:
        """LAND for every vehicle in the mission, until each disarmed."""
        clock = self.station.clock
        await on_each(flying, self.station.land)
        deadline = clock.now_s() + landing_timeout_s(self.cfg.altitude_m)
        while any(t.armed for t in flying):
            if clock.now_s() > deadline:
                names = ", ".join(t.name for t in flying if t.armed)
                raise StationError(f"land: still armed after the landing timeout: {names}")
            await clock.sleep(0.25)
        self.record(Landed(self._now(), vehicles=[t.vehicle_id for t in flying]))
