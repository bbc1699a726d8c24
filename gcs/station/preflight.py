"""Before anything flies: which vehicles are the fleet, whether each is ready, and the common
frame they are flown in.

- `wait_for_fleet`: the autopilots heard (compid 1 heartbeats), until `count` of them are, or
  the preflight timeout names who is missing;
- `wait_until_ready`: the streams the mission uses asked for (SET_MESSAGE_INTERVAL), then each
  vehicle must have a 3D fix, a home position, passing pre-arm checks and a position;
- `sample_origins`: each vehicle's local origin in the common frame (the first vehicle's home),
  averaged over ORIGIN_SAMPLES fixes.

One sysid, one vehicle: until the vehicles fly offboard, a second source claiming a mission
vehicle's sysid fails the mission (`refuse_conflicts`); later it is reported (gcs.station.
sightings).
"""

from __future__ import annotations

import asyncio

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.transport import Address, VehicleKey
from gcs.station.commands import CommandError
from gcs.station.config import MissionError, RunConfig, first_ten
from gcs.station.frame import CommonFrame
from gcs.station.station import Station
from gcs.station.vehicles import GPS_3D_FIX, GlobalFix, VehicleTrack

ORIGIN_SAMPLES = 10
HOME_POSITION_ID = mavlink.MAVLINK_MSG_ID_HOME_POSITION


def conflict_text(station: Station, key: VehicleKey, kept: Address, other: Address) -> str:
    name = station.name(key)
    return (f"two sources claim {name}: {kept[0]}:{kept[1]} (kept) and {other[0]}:{other[1]}"
            " - two vehicles with one sysid, or a spoofer; give every vehicle its own sysid"
            " (and use --signing-key)")


def refuse_conflicts(station: Station, fleet: list[VehicleTrack], step: str) -> None:
    """Until the vehicles fly offboard, a duplicate sysid among the mission's vehicles fails
    the mission (airborne ones then HOLD); later it is reported (gcs.station.sightings)."""
    transport = station.transport
    for t in fleet:
        others = transport.conflicts.get(t.key)
        if others:
            kept = transport.routes.get(t.key, others[0])
            raise MissionError(f"{step}: " + conflict_text(station, t.key, kept, others[0]))


class Preflight:
    """The checks before take-off, within `preflight_timeout_s` each."""

    def __init__(self, cfg: RunConfig, station: Station) -> None:
        self.cfg = cfg
        self.station = station
        self._stream_problems: dict[int, str] = {}

    async def wait_for_fleet(self) -> list[VehicleTrack]:
        """Every autopilot heard, in (network, sysid) order, once there are `count` of them."""
        cfg, clock, table = self.cfg, self.station.clock, self.station.table
        deadline = clock.now_s() + cfg.preflight_timeout_s
        while True:
            known = sorted(k for k, t in table.vehicles.items() if t.autopilot is not None)
            if len(known) >= cfg.count:
                return [table.vehicles[k] for k in known]
            if clock.now_s() > deadline:
                raise MissionError(self._missing_text(known))
            await clock.sleep(0.1)

    def _missing_text(self, known: list[VehicleKey]) -> str:
        """Who is missing: by sysid when the fleet is numbered as PX4 SITL numbers it (1..N on
        one network), else by count."""
        cfg, table = self.cfg, self.station.table
        where = ", ".join(str(e) for e in cfg.endpoints)
        expected = set(range(1, cfg.count + 1))
        missing = f"{cfg.count - len(known)} missing"
        heard_sysids = {sysid for _net, sysid in known}
        if len(cfg.endpoints) == 1 and heard_sysids <= expected:
            missing = "missing sysid " + first_ten(map(str, sorted(expected - heard_sysids)))
        heard = first_ten(table.vehicles[k].name for k in known) or "none"
        return (f"preflight: heard {len(known)} of {cfg.count} vehicles on {where} after "
                f"{cfg.preflight_timeout_s:g} s ({missing}; heard: {heard})")

    async def wait_until_ready(self, fleet: list[VehicleTrack]) -> GlobalFix:
        """Streams asked for, then every vehicle ready; the first vehicle's home (the common
        frame's reference)."""
        cfg, clock, st = self.cfg, self.station.clock, self.station
        await asyncio.gather(*(self._request_streams(t) for t in fleet))
        deadline = clock.now_s() + cfg.preflight_timeout_s
        while True:
            refuse_conflicts(st, fleet, "preflight")
            problems = [p for p in map(self._not_ready, fleet) if p]
            if not problems:
                break
            if clock.now_s() > deadline:
                raise MissionError(f"preflight: not ready after {cfg.preflight_timeout_s:g} s: "
                                   + "; ".join(problems[:6]))
            missing_home = [t for t in fleet if t.home is None]
            if missing_home:
                await asyncio.gather(*(st.request_message(t.key, HOME_POSITION_ID)
                                       for t in missing_home), return_exceptions=True)
            await clock.sleep(0.25)
        reference = fleet[0].home
        assert reference is not None
        return reference

    async def sample_origins(self, fleet: list[VehicleTrack], frame: CommonFrame) -> None:
        """Each vehicle's local origin in the common frame, from ORIGIN_SAMPLES fixes."""
        for _ in range(ORIGIN_SAMPLES):
            for t in fleet:
                assert t.global_fix is not None and t.local_fix is not None
                frame.add_sample(t.vehicle_id, t.global_fix, t.local_fix)
            await self.station.clock.sleep(0.1)

    async def _request_streams(self, t: VehicleTrack) -> None:
        """Ask for what the mission uses, at the rates it needs, on this link: the precise
        local position faster than the guidance rate, the rest slowly (a ground station's
        receive path is the bottleneck of a large fleet: docs/performance.md)."""
        st = self.station
        rates = {
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.cfg.position_rate_hz,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: 2.0,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
        }
        for msg_id, rate_hz in rates.items():
            try:
                await st.set_message_interval(t.key, msg_id, rate_hz)
            except CommandError as exc:  # what arrives anyway decides; say it if not ready
                self._stream_problems[t.vehicle_id] = str(exc)

    def _not_ready(self, t: VehicleTrack) -> str | None:
        why = []
        if t.gps_fix_type < GPS_3D_FIX:
            why.append("no 3D GPS fix")
        if t.home is None:
            why.append("no home position")
        if not t.prearm_ok:
            text = t.last_statustext
            why.append("pre-arm checks failing" + (f" ({text})" if text else ""))
        if t.global_fix is None or t.local_fix is None:
            why.append("no position")
        if why and t.vehicle_id in self._stream_problems:
            why.append(f"streams not set: {self._stream_problems[t.vehicle_id]}")
        return f"{t.name}: {', '.join(why)}" if why else None
