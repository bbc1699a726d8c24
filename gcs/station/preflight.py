"""Before anything flies: which vehicles are the fleet, whether each is ready, and the common
frame they are flown in.

- `wait_for_fleet`: the autopilots heard (compid 1 heartbeats), until `count` of them are, or
  the preflight timeout names who is missing (a second source of a sysid heard meanwhile
  fails it at once). That wait counts wall seconds (the loop's
  clock): a fleet still starting has no simulated time yet, so `--speed 10` must not make a
  60 s wait 6 s of a process's start-up;
- `wait_until_ready`: every message the mission reads asked for (gcs.station.streams: PX4
  and ArduPilot each the way they honour), then each vehicle must have sent them, and have a
  3D fix, a home position, passing pre-arm checks and a position; what never came is named;
- `sample_origins`: each vehicle's local origin in the common frame (the first vehicle's home),
  averaged over ORIGIN_SAMPLES fixes;
- `accuracy_line`: the horizontal accuracy the vehicles report (GPS_RAW_INT) and what it
  lets a distance confirm, said once (nothing when every vehicle reports 0 or none).

One sysid, one vehicle: until the vehicles fly offboard, a second source claiming a mission
vehicle's sysid fails the mission (`refuse_conflicts`); later it is reported (gcs.station.
sightings). One fleet, one ground station: a fleet that another station flies is refused
(gcs.station.takeover), at discovery and all through the checks.
"""

from __future__ import annotations

import asyncio

from gcs.guidance import GuidanceParams
from gcs.guidance.params import pair_sigma
from gcs.loopclock import wall_s
from gcs.mavlink.transport import Address, VehicleKey
from gcs.station.config import RunConfig, StationError, first_ten
from gcs.station.frame import CommonFrame
from gcs.station.station import Station
from gcs.station.streams import StreamRequests
from gcs.station.takeover import refuse_taken_now
from gcs.station.vehicles import GPS_3D_FIX, GlobalFix, PositionAccuracy, VehicleTrack

ORIGIN_SAMPLES = 10
#: How often the wait for the fleet looks at the vehicle table (wall s).
FLEET_POLL_WALL_S = 0.05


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
            raise StationError(f"{step}: " + conflict_text(station, t.key, kept, others[0]))


class Preflight:
    """The checks before take-off, within `preflight_timeout_s` each."""

    def __init__(self, cfg: RunConfig, station: Station) -> None:
        self.cfg = cfg
        self.station = station
        self.streams = StreamRequests(station, cfg.position_rate_hz)

    async def wait_for_fleet(self) -> list[VehicleTrack]:
        """Every autopilot heard, in (network, sysid) order, once there are `count` of them."""
        cfg, table = self.cfg, self.station.table
        deadline_wall_s = wall_s() + cfg.preflight_timeout_s
        while True:
            known = sorted(k for k, t in table.vehicles.items() if t.autopilot is not None)
            refuse_conflicts(self.station, [table.vehicles[k] for k in known], "preflight")
            if len(known) >= cfg.count:
                return [table.vehicles[k] for k in known]
            if wall_s() > deadline_wall_s:
                raise StationError(self._missing_text(known))
            await asyncio.sleep(FLEET_POLL_WALL_S)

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
        await asyncio.gather(*(self.streams.ask(t) for t in fleet))
        deadline = clock.now_s() + cfg.preflight_timeout_s
        while True:
            refuse_conflicts(st, fleet, "preflight")
            refuse_taken_now(st, fleet, "preflight")
            problems = [p for p in map(self._not_ready, fleet) if p]
            if not problems:
                break
            if clock.now_s() > deadline:
                raise StationError(f"preflight: not ready after {cfg.preflight_timeout_s:g} s: "
                                   + "; ".join(problems[:6]))
            await asyncio.gather(*(self.streams.reask_missing(t) for t in fleet))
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

    def _not_ready(self, t: VehicleTrack) -> str | None:
        """Why this vehicle may not take off yet: first the messages that never came (the
        checks that read them cannot say anything), then the checks that failed."""
        why = self.streams.never_came(t)
        heard = t.heard_s
        if "GPS_RAW_INT" in heard and t.gps_fix_type < GPS_3D_FIX:
            why.append("no 3D GPS fix")
        if "SYS_STATUS" in heard and not t.prearm_ok:
            text = t.last_statustext
            why.append("pre-arm checks failing" + (f" ({text})" if text else ""))
        if ("GLOBAL_POSITION_INT" in heard and "LOCAL_POSITION_NED" in heard
                and (t.global_fix is None or t.local_fix is None)):
            why.append("no valid position")
        return f"{t.name}: {', '.join(why)}" if why else None


def accuracy_line(fleet: list[VehicleTrack], params: GuidanceParams) -> str | None:
    """The preflight's account of the reported accuracy (docs/estimators.md): the largest
    sigma of the fleet, where it was read, and how pairs link with it; None when every
    vehicle reports 0 or none (the links are then the paper's, by distance within delta)."""
    reported = [t.accuracy for t in fleet if t.accuracy is not None]
    worst: PositionAccuracy | None = max(reported, key=lambda a: a.sigma_m, default=None)
    if worst is None or worst.sigma_m <= 0.0:
        return None
    sigma = pair_sigma(worst.sigma_m, worst.sigma_m)
    where = worst.source.value
    if len(reported) > 1:
        where += f", the largest of {len(reported)} vehicles"
    head = f"position accuracy: sigma {worst.sigma_m:.3g} m ({where}, fix type {worst.fix_type})"
    if params.distance_confirms(sigma):
        return (f"{head}: pairs link by distance within delta "
                f"{params.link_distance_m:g} m")
    return (f"{head}, too coarse to confirm {params.delta:g} m: pairs with a latch link on "
            f"its capture, pairs without a latch link at a {params.standoff_m(sigma):.2f} m "
            "standoff")
