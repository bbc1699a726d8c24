"""`--forward`: the station sends its vehicles' frames on to a second ground station over real
loopback UDP, and sends that station's commands on to the vehicles only with
`--forward-commands` (a pymavlink "vehicle" socket and a "QGC" socket, the real Station)."""

from __future__ import annotations

import asyncio
import socket
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link.urls import parse_url
from gcs.station.station import Station

pytestmark = [pytest.mark.integration, pytest.mark.asyncio]


def udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


async def recv(sock: socket.socket, timeout_s: float = 5.0) -> bytes | None:
    try:
        data, _ = await asyncio.wait_for(asyncio.get_running_loop().sock_recvfrom(sock, 4096),
                                         timeout_s)
        return bytes(data)
    except TimeoutError:
        return None


async def recv_type(sock: socket.socket, mav: Any, kind: str,
                    timeout_s: float = 5.0) -> Any | None:
    """The first message of that type to arrive (others, such as the GCS heartbeat, skipped)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while (left := end - loop.time()) > 0:
        data = await recv(sock, left)
        if data is None:
            return None
        for msg in mav.parse_buffer(data) or []:
            if msg.get_type() == kind:
                return msg
    return None


def heartbeat(mav: Any) -> bytes:
    return bytes(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3).pack(mav))


def command_long(mav: Any, target: int) -> bytes:
    return bytes(mavlink.MAVLink_command_long_message(
        target, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))


@pytest.mark.parametrize("forward_commands", [False, True], ids=["telemetry", "commands"])
async def test_vehicle_frames_reach_the_second_station_and_its_commands_only_when_asked(
        forward_commands: bool) -> None:
    vehicle, qgc = udp_socket(), udp_socket()
    vehicle_mav = mavlink.MAVLink(None, 1, 1)
    qgc_mav = mavlink.MAVLink(None, 254, 190)
    refused: list[str] = []
    qgc_port = qgc.getsockname()[1]
    station = Station([parse_url("udpin://127.0.0.1:0")],
                      forward=[parse_url(f"udpout://127.0.0.1:{qgc_port}")],
                      forward_commands=forward_commands, on_forward_refused=refused.append)
    async with station:
        station_port = station.links.local_port(0)
        beat = heartbeat(vehicle_mav)
        vehicle.sendto(beat, ("127.0.0.1", station_port))
        # the second station gets the vehicle's frame byte for byte
        assert await recv(qgc) == beat
        assert station.forwarder is not None
        assert station.forwarder.stats.frames_out == 1

        # its command goes on to sysid 1 only with --forward-commands
        forwarder_port = station.forwarder.local_port(0)
        cmd = command_long(qgc_mav, target=1)
        qgc.sendto(cmd, ("127.0.0.1", forwarder_port))
        got = await recv_type(vehicle, mavlink.MAVLink(None, 9, 9), "COMMAND_LONG",
                              timeout_s=2.0 if forward_commands else 0.5)
        stats = station.forwarder.stats
        if forward_commands:
            assert got is not None and got.get_srcSystem() == 254, got
            assert bytes(got.get_msgbuf()) == cmd
            assert stats.commands_forwarded == 1 and stats.dropped_commands_off == 0
            # a target no vehicle has is dropped and counted
            qgc.sendto(command_long(qgc_mav, target=42), ("127.0.0.1", forwarder_port))
            for _ in range(50):
                if stats.dropped_no_vehicle:
                    break
                await asyncio.sleep(0.02)
            assert stats.dropped_no_vehicle == 1
            assert refused == []
        else:
            assert got is None
            assert stats.commands_forwarded == 0 and stats.dropped_commands_off == 1
            assert len(refused) == 1 and "--forward-commands" in refused[0], refused
            assert "COMMAND_LONG" in refused[0]
    vehicle.close()
    qgc.close()


async def test_a_listening_forward_endpoint_answers_whoever_spoke_to_it() -> None:
    vehicle, qgc = udp_socket(), udp_socket()
    vehicle_mav, qgc_mav = mavlink.MAVLink(None, 2, 1), mavlink.MAVLink(None, 254, 190)
    station = Station([parse_url("udpin://127.0.0.1:0")],
                      forward=[parse_url("udpin://127.0.0.1:0")])
    async with station:
        assert station.forwarder is not None
        # nobody spoke to the forward endpoint yet: nothing to send to
        vehicle.sendto(heartbeat(vehicle_mav), ("127.0.0.1", station.links.local_port(0)))
        for _ in range(50):
            if station.table.vehicles:
                break
            await asyncio.sleep(0.02)
        assert station.forwarder.stats.frames_out == 0
        qgc.sendto(heartbeat(qgc_mav), ("127.0.0.1", station.forwarder.local_port(0)))
        for _ in range(50):
            if station.forwarder.targets[0].peer is not None:
                break
            await asyncio.sleep(0.02)
        beat = heartbeat(vehicle_mav)
        vehicle.sendto(beat, ("127.0.0.1", station.links.local_port(0)))
        assert await recv(qgc) == beat
    vehicle.close()
    qgc.close()
