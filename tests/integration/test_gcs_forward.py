"""`--forward`: the station sends its vehicles' frames on to a second ground station over real
loopback UDP, and sends that station's commands on to the vehicles only with
`--forward-commands` (a pymavlink "vehicle" socket and a "QGC" socket, the real Station)."""

from __future__ import annotations

import asyncio
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.urls import parse_url
from gcs.station.station import Station
from tests.integration.gcs_fixtures import Station as GcsStation
from tests.integration.gcs_fixtures import fleet, read_summary

pytestmark = [pytest.mark.integration]

#: A bound on a wait for something that must happen (generous: a loaded machine is slow);
#: nothing is asserted about how long it takes.
WAIT_S = 30.0


def udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    return sock


async def recv(sock: socket.socket, timeout_s: float = WAIT_S) -> bytes | None:
    try:
        data, _ = await asyncio.wait_for(asyncio.get_running_loop().sock_recvfrom(sock, 4096),
                                         timeout_s)
        return bytes(data)
    except TimeoutError:
        return None


async def recv_type(sock: socket.socket, mav: Any, kind: str,
                    timeout_s: float = WAIT_S) -> Any | None:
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


async def until(done: Callable[[], bool], what: str, timeout_s: float = WAIT_S) -> None:
    """Wait until `done()`, checked as the station's loop runs (a failure names `what`)."""
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout_s
    while not done():
        assert loop.time() < end, f"timed out waiting for {what}"
        await asyncio.sleep(0.01)


def pending_types(sock: socket.socket, mav: Any) -> list[str]:
    """The types of the messages already waiting on a socket (without waiting for more)."""
    kinds: list[str] = []
    while True:
        try:
            data, _ = sock.recvfrom(4096)
        except BlockingIOError:
            return kinds
        kinds += [m.get_type() for m in mav.parse_buffer(data) or []]


def heartbeat(mav: Any) -> bytes:
    return bytes(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3).pack(mav))


def command_long(mav: Any, target: int) -> bytes:
    return bytes(mavlink.MAVLink_command_long_message(
        target, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(mav))


@pytest.mark.asyncio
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
        station_port = station.transport.local_port(0)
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
        stats = station.forwarder.stats
        # The station decides at once, in the order datagrams arrive: once its counters show
        # the command handled, it was sent on or dropped for good.
        await until(lambda: stats.commands_forwarded + stats.dropped_commands_off == 1,
                    "the forwarded command to be handled")
        if forward_commands:
            got = await recv_type(vehicle, mavlink.MAVLink(None, 9, 9), "COMMAND_LONG",
                                  timeout_s=WAIT_S)
            assert got is not None and got.get_srcSystem() == 254, got
            assert bytes(got.get_msgbuf()) == cmd
            assert stats.commands_forwarded == 1 and stats.dropped_commands_off == 0
            # a target no vehicle has is dropped and counted
            qgc.sendto(command_long(qgc_mav, target=42), ("127.0.0.1", forwarder_port))
            await until(lambda: stats.dropped_no_vehicle > 0, "the command to sysid 42 dropped")
            assert stats.dropped_no_vehicle == 1
            assert refused == []
        else:
            assert "COMMAND_LONG" not in pending_types(vehicle, mavlink.MAVLink(None, 9, 9))
            assert stats.commands_forwarded == 0 and stats.dropped_commands_off == 1
            assert len(refused) == 1 and "--forward-commands" in refused[0], refused
            assert "COMMAND_LONG" in refused[0]
    vehicle.close()
    qgc.close()


@pytest.mark.asyncio
async def test_a_listening_forward_endpoint_answers_whoever_spoke_to_it() -> None:
    vehicle, qgc = udp_socket(), udp_socket()
    vehicle_mav, qgc_mav = mavlink.MAVLink(None, 2, 1), mavlink.MAVLink(None, 254, 190)
    station = Station([parse_url("udpin://127.0.0.1:0")],
                      forward=[parse_url("udpin://127.0.0.1:0")])
    async with station:
        assert station.forwarder is not None
        # nobody spoke to the forward endpoint yet: nothing to send to
        vehicle.sendto(heartbeat(vehicle_mav), ("127.0.0.1", station.transport.local_port(0)))
        await until(lambda: bool(station.table.vehicles), "the vehicle's heartbeat")
        assert station.forwarder.stats.frames_out == 0
        qgc.sendto(heartbeat(qgc_mav), ("127.0.0.1", station.forwarder.local_port(0)))
        forwarder = station.forwarder
        await until(lambda: forwarder.targets[0].peer is not None, "the second station heard")
        beat = heartbeat(vehicle_mav)
        vehicle.sendto(beat, ("127.0.0.1", station.transport.local_port(0)))
        assert await recv(qgc) == beat
    vehicle.close()
    qgc.close()


def test_link_gcs_forwards_a_real_fleet_to_a_second_station_and_drops_its_commands(
        tmp_path: Path) -> None:
    """`link-gcs run --forward udpout://...` with a link-sim fleet: the second station hears
    both vehicles all mission long; its command is dropped, counted and said once."""
    qgc = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    qgc.bind(("127.0.0.1", 0))
    qgc.settimeout(0.2)
    frames: list[tuple[bytes, tuple[str, int]]] = []
    stop = threading.Event()

    def listen() -> None:
        sent_command = False
        qgc_mav = mavlink.MAVLink(None, 254, 190)
        while not stop.is_set():
            try:
                data, addr = qgc.recvfrom(65536)
            except TimeoutError:
                continue
            frames.append((data, addr))
            if not sent_command:  # answer the forwarder as QGC would: a command to sysid 1
                qgc.sendto(command_long(qgc_mav, target=1), addr)
                sent_command = True

    listener = threading.Thread(target=listen, daemon=True)
    listener.start()
    out = tmp_path / "run"
    try:
        with forwarding_station(out, qgc.getsockname()[1]) as gcs, fleet(gcs, 2):
            assert gcs.finish(120) == 0, gcs.transcript()
    finally:
        stop.set()
        listener.join(timeout=5)
        qgc.close()
    summary = read_summary(out)
    assert summary["linked"] is True
    forward = summary["mavlink"]["forward"]
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    heard = [m for data, _ in frames for m in parser.parse_buffer(data) or []
             if m.get_type() == "HEARTBEAT"]
    assert {m.get_srcSystem() for m in heard} == {1, 2}
    # summary.json counts what was sent when the mission ended; the station forwards a few
    # frames more until it closes (3177 counted, 3179 heard in one loaded run)
    assert len(frames) > 50 and abs(forward["frames_out"] - len(frames)) <= 50, (
        forward, len(frames))
    assert forward["dropped_commands_off"] >= 1 and forward["commands_forwarded"] == 0
    said = [line for line in gcs.out + gcs.err if "--forward-commands" in line]
    assert len(said) == 1 and "COMMAND_LONG" in said[0], gcs.transcript()
    assert any("forwarding to udpout://127.0.0.1:" in line for line in gcs.out)


def forwarding_station(out: Path, qgc_port: int) -> GcsStation:
    return GcsStation(2, out, "--forward", f"udpout://127.0.0.1:{qgc_port}")
