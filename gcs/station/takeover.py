"""A second ground station never silently takes over, nor is taken over silently
(docs/ground-station.md, "Another ground station").

- Before anything is sent (`refuse_taken_fleet`, at discovery and through preflight): a fleet
  that another station is flying is refused in one line naming the vehicles and the station:
  another station seen commanding them (gcs.station.others), vehicles in PX4's OFFBOARD (a
  setpoint stream: someone is flying them), or vehicles armed or airborne that we did not arm
  with another station heard on their links. Vehicles left hovering by a station that has
  gone are flown on, said once. A station only heard (QGC watching) over a fleet on the
  ground is named in a warning and the mission goes on.
- In flight (gcs.station.supervisor, every guidance tick): each other station is reported
  once when heard and once more when seen commanding the mission's vehicles (an
  OTHER_GROUND_STATION event and a console line), and the `--on-failsafe` policy acts on a
  commanding one: `abort` ends the mission, `drop` takes the vehicles it commanded out of it,
  `reengage` leaves it to the failsafe watchdog, which takes a vehicle it switched out of
  offboard back once and drops it the second time (`OtherStations.failsafe_note`): the two
  stations never fight over a vehicle, and the failsafe names the other station.
"""

from __future__ import annotations

import logging

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.loopclock import wall_s
from gcs.station.config import StationError, first_ten
from gcs.station.others import OtherStation
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack

log = logging.getLogger(__name__)

#: A fleet found flown waits this long (simulated s, and wall s: a GCS heartbeat comes at
#: 1 Hz, of the fleet's time from another link-gcs, of the wall clock from QGC or MAVSDK) to
#: hear who flies it, so that the refusal can name the station.
NAME_WAIT_S = 2.0
AIRBORNE_STATES = (mavlink.MAV_LANDED_STATE_IN_AIR, mavlink.MAV_LANDED_STATE_TAKEOFF,
                   mavlink.MAV_LANDED_STATE_LANDING)


def flown_text(t: VehicleTrack) -> str | None:
    """Why this vehicle looks flown already (None: it is on the ground, disarmed)."""
    why = []
    if t.armed:
        why.append("armed")
    if t.landed_state in AIRBORNE_STATES:
        why.append("airborne")
    if t.in_offboard and t.profile.offboard_means_streaming:
        why.append(f"in {t.mode}")
    return " and ".join(why) or None


def _names(station: Station, others: list[OtherStation]) -> str:
    return "; ".join(o.describe(station.name) for o in others[:3])


def flown(fleet: list[VehicleTrack]) -> list[tuple[VehicleTrack, str]]:
    """The vehicles that look flown already, each with why."""
    return [(t, why) for t in fleet if (why := flown_text(t)) is not None]


def taken_fleet_text(station: Station, fleet: list[VehicleTrack], step: str) -> str | None:
    """The one line refusing a fleet that another station flies, or None. Flown means
    commanded by another station seen doing it; in PX4's OFFBOARD (a setpoint stream is
    live: PX4 leaves OFFBOARD within COM_OF_LOSS_T of its end); or armed or airborne with
    another station heard on their links. Vehicles left hovering by a station that has gone
    (no other station heard) are taken over."""
    keys = {t.key for t in fleet}
    station.others.reattribute(station.transport.routes)
    commanding = station.others.commanding(keys)
    if commanding:
        return (f"{step}: another ground station is commanding the fleet: "
                f"{_names(station, commanding)}; not taking it over (stop that station first)")
    found = flown(fleet)
    if not found:
        return None
    heard = [o for o in station.others.stations.values()
             if o.via & keys or any(o.network == k.network for k in keys)]
    streamed = any(t.in_offboard and t.profile.offboard_means_streaming for t, _ in found)
    if not heard and not streamed:
        return None
    vehicles = first_ten(f"{t.name} {why}" for t, why in found)
    who = (f"another ground station flies them: {_names(station, heard)}" if heard
           else "another ground station or a companion computer streams their setpoints "
                "(no other station heard)")
    return (f"{step}: {vehicles}, and we did not arm them: {who}; not taking them over "
            "(stop that station, or land and disarm them first)")


async def refuse_taken_fleet(station: Station, fleet: list[VehicleTrack], step: str) -> None:
    """At discovery, before anything is sent to the fleet: refuse one that another station
    flies (StationError, one line). A fleet that looks flown waits NAME_WAIT_S to hear who
    flies it; one left hovering by a station that has gone is flown on from where it is
    (said once)."""
    found = flown(fleet)
    if not found:
        return
    clock = station.clock
    deadline_s, deadline_wall = clock.now_s() + NAME_WAIT_S, wall_s() + NAME_WAIT_S
    while not station.others.stations and (clock.now_s() < deadline_s
                                           or wall_s() < deadline_wall):
        await clock.sleep(0.1)
    text = taken_fleet_text(station, fleet, step)
    if text is not None:
        raise StationError(text)
    log.warning("%s: %s, and no other ground station is heard: flying them on from where "
                "they are", step, first_ten(f"{t.name} {why}" for t, why in found))


def refuse_taken_now(station: Station, fleet: list[VehicleTrack], step: str) -> None:
    """Through preflight: the same refusal, at once (EXTENDED_SYS_STATE may come only now)."""
    text = taken_fleet_text(station, fleet, step)
    if text is not None:
        raise StationError(text)
