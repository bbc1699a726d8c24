"""The station asks every vehicle for every message it reads, as real autopilots honour it,
and preflight names what never came. A scripted ArduCopter-like peer over real loopback UDP
stands for the autopilot: HEARTBEAT only until asked, as ArduCopter SITL on a fresh link."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.urls import parse_url
from gcs.station.config import RunConfig, StationError
from gcs.station.preflight import Preflight
from gcs.station.station import Station

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]
SPEED = 10.0


class QuietCopter:
    """An ArduCopter-like peer: HEARTBEAT at 1 Hz; answers SET_MESSAGE_INTERVAL with
    `interval_result` (None: never answers); streams SYS_STATUS, GPS_RAW_INT and the positions
    only once REQUEST_DATA_STREAM asked for their groups; HOME_POSITION on REQUEST_MESSAGE."""

    def __init__(self, station_port: int, interval_result: int | None) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.to = ("127.0.0.1", station_port)
        self.mav = mavlink.MAVLink(None, 1, 1)
        self.interval_result = interval_result
        self.groups: set[int] = set()
        self.commands: list[int] = []
        self.t_ms = 0

    def send(self, msg: Any) -> None:
        self.sock.sendto(msg.pack(self.mav), self.to)

    async def run(self) -> None:
        loop = asyncio.get_running_loop()
        parser = mavlink.MAVLink(None)
        while True:
            self.t_ms += int(100 * SPEED)
            if self.t_ms % 1000 < 100 * SPEED:
                self.send(mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0,
                    5, mavlink.MAV_STATE_STANDBY, 3))
            self._stream()
            try:
                data = await asyncio.wait_for(loop.sock_recv(self.sock, 4096), 0.1)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                self._handle(msg)

    def _stream(self) -> None:
        if mavlink.MAV_DATA_STREAM_EXTENDED_STATUS in self.groups:
            self.send(mavlink.MAVLink_sys_status_message(
                0, 0, mavlink.MAV_SYS_STATUS_PREARM_CHECK, 0, 12000, -1, 90, 0, 0, 0, 0, 0, 0))
            self.send(mavlink.MAVLink_gps_raw_int_message(
                self.t_ms * 1000, 6, -353632610, 1491652300, 584000, 100, 100, 0, 0, 10))
        if mavlink.MAV_DATA_STREAM_POSITION in self.groups:
            self.send(mavlink.MAVLink_global_position_int_message(
                self.t_ms, -353632610, 1491652300, 584000, 0, 0, 0, 0, 0))
            self.send(mavlink.MAVLink_local_position_ned_message(self.t_ms, 0, 0, 0, 0, 0, 0))

    def _handle(self, msg: Any) -> None:
        if msg.get_type() == "REQUEST_DATA_STREAM" and msg.start_stop:
            self.groups.add(int(msg.req_stream_id))
        if msg.get_type() != "COMMAND_LONG":
            return
        self.commands.append(int(msg.command))
        if msg.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            if self.interval_result is not None:
                self.send(mavlink.MAVLink_command_ack_message(msg.command, self.interval_result))
        elif msg.command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            self.send(mavlink.MAVLink_command_ack_message(msg.command,
                                                          mavlink.MAV_RESULT_ACCEPTED))
            if int(msg.param1) == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
                self.send(mavlink.MAVLink_home_position_message(
                    -353632610, 1491652300, 584000, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0))


async def preflight_against(copter_result: int | None, tmp_path: Path,
                            timeout_s: float) -> tuple[Any, QuietCopter, Preflight]:
    station = Station([parse_url("udpin://127.0.0.1:0")], speed=SPEED)
    async with station:
        copter = QuietCopter(station.transport.local_port(0), copter_result)
        task = asyncio.create_task(copter.run())
        cfg = RunConfig(count=1, endpoints=tuple(station.transport.endpoints), out_dir=tmp_path,
                        speed=SPEED, preflight_timeout_s=timeout_s)
        preflight = Preflight(cfg, station)
        try:
            fleet = await preflight.wait_for_fleet()
            try:
                outcome: Any = await preflight.wait_until_ready(fleet)
            except StationError as exc:
                outcome = exc
        finally:
            task.cancel()
            copter.sock.close()
    return outcome, copter, preflight


async def test_an_arducopter_that_refuses_message_intervals_streams_after_the_legacy_request(
        tmp_path: Path) -> None:
    home, copter, _ = await preflight_against(mavlink.MAV_RESULT_UNSUPPORTED, tmp_path, 30.0)
    assert not isinstance(home, StationError), home
    assert abs(home.lat_deg + 35.363261) < 1e-6
    assert {mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
            mavlink.MAV_DATA_STREAM_POSITION} <= copter.groups
    assert mavlink.MAV_CMD_REQUEST_MESSAGE in copter.commands  # HOME_POSITION, one-shot


async def test_an_arducopter_that_never_answers_message_intervals_still_gets_its_streams(
        tmp_path: Path) -> None:
    home, copter, _ = await preflight_against(None, tmp_path, 30.0)
    assert not isinstance(home, StationError), home
    assert mavlink.MAV_DATA_STREAM_POSITION in copter.groups
    # one unanswered SET_MESSAGE_INTERVAL (3 tries), not one per message
    intervals = copter.commands.count(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL)
    assert intervals <= 3 * 2, copter.commands  # the first ask, at most one re-ask


async def test_a_silent_vehicle_is_named_with_every_missing_message(tmp_path: Path) -> None:
    """Heartbeats only, every request ignored (a link that drops everything the station
    sends): each required message is named, with how it was asked."""
    station = Station([parse_url("udpin://127.0.0.1:0")], speed=SPEED)
    async with station:
        copter = QuietCopter(station.transport.local_port(0), None)
        copter._handle = lambda msg: None  # type: ignore[method-assign]  # hears nothing
        task = asyncio.create_task(copter.run())
        cfg = RunConfig(count=1, endpoints=tuple(station.transport.endpoints), out_dir=tmp_path,
                        speed=SPEED, preflight_timeout_s=8.0)
        preflight = Preflight(cfg, station)
        try:
            fleet = await preflight.wait_for_fleet()
            with pytest.raises(StationError) as err:
                await preflight.wait_until_ready(fleet)
        finally:
            task.cancel()
            copter.sock.close()
    text = str(err.value)
    for name in ("SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"):
        assert (f"{name} never came (SET_MESSAGE_INTERVAL: no answer" in text
                or f"{name} never came (SET_MESSAGE_INTERVAL: not sent" in text), text
        assert "REQUEST_DATA_STREAM" in text
    assert "HOME_POSITION never came (REQUEST_MESSAGE: no answer)" in text
    # what cannot be known is not claimed: no "no 3D GPS fix" without a GPS_RAW_INT
    assert "no 3D GPS fix" not in text and "pre-arm" not in text
