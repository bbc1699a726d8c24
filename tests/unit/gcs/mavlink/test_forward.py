"""`Forwarder` on real loopback UDP sockets (OS-chosen ports): the vehicles' frames on to a
second ground station byte for byte, and what it sends back dropped and counted, or with
forward_commands sent on by target_system. Nothing sleeps: a receive has a timeout, and the
station side waits for the callback a datagram leads to."""

from __future__ import annotations

import asyncio
import socket
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink.codec import PeerCodec
from gcs.mavlink.forward import Forwarder, ForwardStats
from gcs.mavlink.transport import EndpointError
from gcs.mavlink.urls import Endpoint, EndpointMode

HOST = "127.0.0.1"
RECV_TIMEOUT_S = 2.0  # a bound, never a wait: loopback datagrams are there at once

VEHICLE = PeerCodec(sysid=2, compid=1)
QGC = PeerCodec()  # sysid 255, compid 190, like the station


def heartbeat(codec: PeerCodec) -> bytes:
    return codec.encode(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3))


def command_long(target_sysid: int) -> bytes:
    return QGC.encode(mavlink.MAVLink_command_long_message(
        target_sysid, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))


def set_mode(target_sysid: int) -> bytes:
    return QGC.encode(mavlink.MAVLink_set_mode_message(target_sysid, 1, 0))


def udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((HOST, 0))
    sock.settimeout(RECV_TIMEOUT_S)
    return sock


@pytest.fixture
def qgc() -> Iterator[socket.socket]:
    """The second ground station's socket."""
    sock = udp_socket()
    yield sock
    sock.close()


class Vehicles:
    """`send_to_vehicles`: records each (target, frame), reaches the sysids in `present`."""

    def __init__(self, present: tuple[int, ...] = (1, 2)) -> None:
        self.present = present
        self.sent: list[tuple[int, bytes]] = []
        self.heard = asyncio.Event()
        self.refusals: list[str] = []

    def send(self, target_sysid: int, frame: bytes) -> int:
        self.sent.append((target_sysid, frame))
        self.heard.set()
        return len(self.present) if target_sysid == 0 else int(target_sysid in self.present)

    def refused(self, line: str) -> None:
        self.refusals.append(line)
        self.heard.set()

    async def wait(self) -> None:
        """Until the forwarder handled a datagram that reached a callback."""
        await asyncio.wait_for(self.heard.wait(), RECV_TIMEOUT_S)
        self.heard.clear()


def test_vehicle_frames_go_byte_for_byte_to_every_udpout_endpoint(qgc: socket.socket) -> None:
    second = udp_socket()
    frame = heartbeat(VEHICLE)

    async def main() -> ForwardStats:
        fwd = Forwarder([Endpoint(EndpointMode.SEND, HOST, qgc.getsockname()[1]),
                         Endpoint(EndpointMode.SEND, HOST, second.getsockname()[1])],
                        forward_commands=False, send_to_vehicles=Vehicles().send)
        await fwd.open()
        try:
            fwd.vehicle_frame(frame)
            return fwd.stats
        finally:
            fwd.close()

    try:
        stats = asyncio.run(main())
        assert qgc.recv(2048) == frame and second.recv(2048) == frame
    finally:
        second.close()
    assert stats.frames_out == 2 and stats.send_errors == 0


def test_a_udpin_endpoint_sends_to_whoever_spoke_to_it_last(qgc: socket.socket) -> None:
    other = udp_socket()
    vehicles = Vehicles()

    async def main() -> ForwardStats:
        fwd = Forwarder([Endpoint(EndpointMode.LISTEN, HOST, 0)], forward_commands=True,
                        send_to_vehicles=vehicles.send)
        await fwd.open()
        try:
            address = (HOST, fwd.local_port(0))
            fwd.vehicle_frame(heartbeat(VEHICLE))  # nobody spoke yet: nowhere to send
            assert fwd.stats.frames_out == 0
            qgc.sendto(heartbeat(QGC), address)
            await vehicles.wait()
            fwd.vehicle_frame(b"first")
            other.sendto(heartbeat(QGC), address)
            await vehicles.wait()
            fwd.vehicle_frame(b"second")
            return fwd.stats
        finally:
            fwd.close()

    try:
        stats = asyncio.run(main())
        assert qgc.recv(2048) == b"first"
        assert other.recv(2048) == b"second"
        qgc.setblocking(False)
        with pytest.raises(BlockingIOError):
            qgc.recv(2048)  # the second frame went to the last speaker only
    finally:
        other.close()
    assert stats.frames_out == 2 and stats.frames_in == 2


def test_without_forward_commands_everything_is_dropped_and_said_once(
        qgc: socket.socket) -> None:
    vehicles = Vehicles()

    async def main() -> ForwardStats:
        fwd = Forwarder([Endpoint(EndpointMode.LISTEN, HOST, 0)], forward_commands=False,
                        send_to_vehicles=vehicles.send, on_refused=vehicles.refused)
        await fwd.open()
        try:
            address = (HOST, fwd.local_port(0))
            qgc.sendto(heartbeat(QGC), address)  # a heartbeat is no command: not said
            qgc.sendto(command_long(2) + set_mode(2) + command_long(1), address)
            await vehicles.wait()
            return fwd.stats
        finally:
            fwd.close()

    stats = asyncio.run(main())
    port = qgc.getsockname()[1]
    assert vehicles.refusals == [f"forward: dropped COMMAND_LONG from {HOST}:{port} (commands "
                                 "are forwarded only with --forward-commands)"]
    assert vehicles.sent == []
    assert stats.frames_in == 4 and stats.dropped_commands_off == 4
    assert stats.commands_forwarded == 0


def test_with_forward_commands_a_message_goes_to_its_target_system(qgc: socket.socket) -> None:
    vehicles = Vehicles(present=(1, 2))
    to_two, to_nobody, beat = command_long(2), command_long(9), heartbeat(QGC)

    async def main() -> ForwardStats:
        fwd = Forwarder([Endpoint(EndpointMode.LISTEN, HOST, 0)], forward_commands=True,
                        send_to_vehicles=vehicles.send, on_refused=vehicles.refused)
        await fwd.open()
        try:
            qgc.sendto(to_two + to_nobody + beat, (HOST, fwd.local_port(0)))
            await vehicles.wait()
            return fwd.stats
        finally:
            fwd.close()

    stats = asyncio.run(main())
    # As they came, byte for byte; a message without target_system goes to every vehicle (0).
    assert vehicles.sent == [(2, to_two), (9, to_nobody), (0, beat)]
    assert stats.commands_forwarded == 2 and stats.dropped_no_vehicle == 1
    assert stats.frames_in == 3 and stats.dropped_commands_off == 0
    assert vehicles.refusals == []


def test_a_datagram_with_nothing_valid_in_is_counted_undecodable(qgc: socket.socket) -> None:
    vehicles = Vehicles()

    async def main() -> ForwardStats:
        fwd = Forwarder([Endpoint(EndpointMode.LISTEN, HOST, 0)], forward_commands=True,
                        send_to_vehicles=vehicles.send)
        await fwd.open()
        try:
            address = (HOST, fwd.local_port(0))
            qgc.sendto(b"not mavlink at all", address)
            qgc.sendto(heartbeat(QGC), address)  # what the wait sees, after the garbage
            await vehicles.wait()
            return fwd.stats
        finally:
            fwd.close()

    stats = asyncio.run(main())
    assert stats.undecodable == 1 and stats.frames_in == 1
    assert stats.as_dict() == {"frames_out": 0, "frames_in": 1, "commands_forwarded": 1,
                               "dropped_commands_off": 0, "dropped_no_vehicle": 0,
                               "send_errors": 0, "undecodable": 1}


def test_an_endpoint_that_cannot_open_is_one_line_naming_it_and_closes_the_others(
        qgc: socket.socket) -> None:
    taken = qgc.getsockname()[1]
    fwd = Forwarder([Endpoint(EndpointMode.SEND, HOST, 9),
                     Endpoint(EndpointMode.LISTEN, HOST, taken)],
                    forward_commands=False, send_to_vehicles=Vehicles().send)
    with pytest.raises(EndpointError) as exc:
        asyncio.run(fwd.open())
    assert str(exc.value).startswith(f"cannot open --forward udpin://{HOST}:{taken}: ")
    assert "\n" not in str(exc.value)
    assert [t.transport for t in fwd.targets] == [None, None]


def test_a_tcpin_forward_sends_to_every_connected_ground_station_and_hears_them() -> None:
    """QGroundControl's TCP comm link connects to `--forward tcpin://HOST:0`: the vehicles'
    frames reach it byte for byte; its commands, cut anywhere, are heard whole and sent on."""
    async def go() -> None:
        vehicles = Vehicles()
        said: list[str] = []
        fwd = Forwarder([Endpoint(EndpointMode.TCP_SERVER, HOST, 0)], forward_commands=True,
                        send_to_vehicles=vehicles.send, say=said.append)
        await fwd.open()
        try:
            reader, writer = await asyncio.open_connection(HOST, fwd.local_port(0))

            async def connected() -> None:
                while not said:
                    await asyncio.sleep(0.01)
            await asyncio.wait_for(connected(), RECV_TIMEOUT_S)
            frame = heartbeat(VEHICLE)
            fwd.vehicle_frame(frame)
            got = await asyncio.wait_for(reader.readexactly(len(frame)), RECV_TIMEOUT_S)
            assert got == frame and fwd.stats.frames_out == 1
            command = command_long(2)
            writer.write(command[:4])
            await writer.drain()
            await asyncio.sleep(0.02)
            writer.write(command[4:])
            await writer.drain()

            await vehicles.wait()
            assert vehicles.sent == [(2, command)]
            assert said[0].startswith("link tcpin://127.0.0.1:0: peer 127.0.0.1:")
            writer.close()
        finally:
            fwd.close()

    asyncio.run(go())


def test_a_serial_forward_is_refused_in_one_line() -> None:
    from gcs.mavlink.forward import parse_forward_url  # noqa: PLC0415
    from gcs.mavlink.urls import UrlError  # noqa: PLC0415

    with pytest.raises(UrlError, match="a serial port cannot be a forward") as err:
        parse_forward_url("/dev/ttyUSB0,57600")
    assert "\n" not in str(err.value) and "'/dev/ttyUSB0,57600'" in str(err.value)
    assert parse_forward_url("tcpin:0.0.0.0:5762").mode is EndpointMode.TCP_SERVER
    assert parse_forward_url("udpout://[::1]:14551").host == "::1"
