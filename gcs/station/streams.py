"""Asking every vehicle for the telemetry the mission reads, and knowing what never came.

PX4 streams most of it unasked on its GCS link; ArduCopter streams nothing but HEARTBEAT on a
link until a ground station asks (its SRn_* stream rates are 0 there). So the station asks for
every message it reads, on every vehicle, in the ways real autopilots honour:
- MAV_CMD_SET_MESSAGE_INTERVAL for each streamed message (PX4; ArduPilot 4.0 and later);
- for an ArduPilot vehicle that refuses it or does not answer it: the legacy
  REQUEST_DATA_STREAM for the groups that carry those messages (EXTENDED_STATUS: SYS_STATUS,
  GPS_RAW_INT; POSITION: GLOBAL_POSITION_INT, LOCAL_POSITION_NED; EXTRA1: ATTITUDE; EXTRA3),
  which has no answer;
- MAV_CMD_REQUEST_MESSAGE for the one-shot HOME_POSITION.
Preflight then checks that they arrive: a required message still unheard REASK_S after it was
asked is asked again, and when preflight times out the message is named with how it was
asked ("GPS_RAW_INT never came (SET_MESSAGE_INTERVAL: ACCEPTED, REQUEST_DATA_STREAM)").
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.station.commands import CommandError, result_name
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack

log = logging.getLogger(__name__)

#: What the station reads and must hear before take-off, streamed (Hz; LOCAL_POSITION_NED is
#: the mission's own rate, set per run).
REQUIRED_STREAMS_HZ: dict[str, float] = {
    "SYS_STATUS": 1.0,  # the pre-arm bit
    "GPS_RAW_INT": 1.0,  # the fix
    "GLOBAL_POSITION_INT": 5.0,  # the common frame
    "LOCAL_POSITION_NED": 25.0,  # what the guidance flies on
}
#: Read when they come (landing state, attitude for the snapshot), not waited for.
OPTIONAL_STREAMS_HZ: dict[str, float] = {"ATTITUDE": 2.0, "EXTENDED_SYS_STATE": 2.0}
#: Asked once with MAV_CMD_REQUEST_MESSAGE, again while it has not come.
ONE_SHOT = ("HOME_POSITION",)
#: ArduPilot's legacy stream groups for the messages above, and the rate each is asked at.
LEGACY_GROUPS_HZ: dict[int, float] = {
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: 2.0,
    mavlink.MAV_DATA_STREAM_POSITION: 25.0,
    mavlink.MAV_DATA_STREAM_EXTRA1: 2.0,
    mavlink.MAV_DATA_STREAM_EXTRA3: 2.0,
}
#: Simulated seconds after which a required message still not heard is asked for again.
REASK_S = 3.0
#: Tries of one SET_MESSAGE_INTERVAL (an autopilot that ignores it should not hold preflight
#: up for the full retry budget of a command that matters).
INTERVAL_ATTEMPTS = 3


def msg_id(name: str) -> int:
    return int(getattr(mavlink, f"MAVLINK_MSG_ID_{name}"))


@dataclass
class VehicleStreams:
    """How each message was asked of one vehicle, and when it was last asked (station s)."""

    how: dict[str, list[str]] = field(default_factory=dict)
    asked_s: float = -1e9
    legacy_sent: bool = False

    def note(self, name: str, what: str) -> None:
        ways = self.how.setdefault(name, [])
        if what not in ways:
            ways.append(what)


class StreamRequests:
    """The stream requests of one mission's fleet."""

    def __init__(self, station: Station, position_rate_hz: float) -> None:
        self.station = station
        self.rates_hz = {**REQUIRED_STREAMS_HZ, **OPTIONAL_STREAMS_HZ,
                         "LOCAL_POSITION_NED": position_rate_hz}
        self.legacy_hz = {**LEGACY_GROUPS_HZ, mavlink.MAV_DATA_STREAM_POSITION: position_rate_hz}
        self.vehicles: dict[int, VehicleStreams] = {}

    async def ask(self, t: VehicleTrack, names: tuple[str, ...] | None = None) -> None:
        """Ask this vehicle for these streams (default: all), then for HOME_POSITION."""
        st = self.station
        asked = self.vehicles.setdefault(t.vehicle_id, VehicleStreams())
        asked.asked_s = st.clock.now_s()
        refused = unanswered = False
        for name in names or tuple(self.rates_hz):
            if unanswered:  # one unanswered request is enough to know: the rest would wait too
                asked.note(name, "SET_MESSAGE_INTERVAL: not sent (unanswered before)")
                continue
            try:
                result = await st.set_message_interval(t.key, msg_id(name), self.rates_hz[name],
                                                       attempts=INTERVAL_ATTEMPTS)
                asked.note(name, f"SET_MESSAGE_INTERVAL: {result_name(result)}")
                refused |= result != mavlink.MAV_RESULT_ACCEPTED
            except CommandError:
                asked.note(name, "SET_MESSAGE_INTERVAL: no answer")
                refused = unanswered = True
        if t.profile.legacy_stream_fallback and (refused or asked.legacy_sent):
            self._legacy(t, asked, names or tuple(self.rates_hz))
        await self.ask_one_shot(t)

    def _legacy(self, t: VehicleTrack, asked: VehicleStreams, names: tuple[str, ...]) -> None:
        for group, rate_hz in self.legacy_hz.items():
            self.station.request_data_stream(t.key, group, rate_hz)
        for name in names:
            asked.note(name, "REQUEST_DATA_STREAM")
        if not asked.legacy_sent:
            log.info("%s: SET_MESSAGE_INTERVAL not honoured, asked with REQUEST_DATA_STREAM",
                     t.name, extra={"vehicle": t.vehicle_id})
        asked.legacy_sent = True

    async def ask_one_shot(self, t: VehicleTrack) -> None:
        asked = self.vehicles.setdefault(t.vehicle_id, VehicleStreams())
        for name in ONE_SHOT:
            if name in t.heard_s:
                continue
            try:
                result = await self.station.request_message(t.key, msg_id(name),
                                                            attempts=INTERVAL_ATTEMPTS)
                asked.note(name, f"REQUEST_MESSAGE: {result_name(result)}")
            except CommandError:
                asked.note(name, "REQUEST_MESSAGE: no answer")

    def missing(self, t: VehicleTrack) -> list[str]:
        """The required messages (and HOME_POSITION) never heard from this vehicle."""
        return [name for name in (*REQUIRED_STREAMS_HZ, *ONE_SHOT) if name not in t.heard_s]

    async def reask_missing(self, t: VehicleTrack) -> None:
        """Ask again for what has not come REASK_S after the last ask."""
        asked = self.vehicles.get(t.vehicle_id)
        missing = self.missing(t)
        if not missing or (asked and self.station.clock.now_s() - asked.asked_s < REASK_S):
            return
        streamed = tuple(name for name in missing if name in self.rates_hz)
        if streamed:
            await self.ask(t, streamed)
        else:
            await self.ask_one_shot(t)
            self.vehicles.setdefault(t.vehicle_id, VehicleStreams()).asked_s = \
                self.station.clock.now_s()

    def never_came(self, t: VehicleTrack) -> list[str]:
        """One phrase per missing message: its name, that it never came, how it was asked."""
        asked = self.vehicles.get(t.vehicle_id, VehicleStreams())
        return [f"{name} never came ({', '.join(asked.how.get(name, ['not asked']))})"
                for name in self.missing(t)]
