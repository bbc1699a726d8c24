"""The station's TCP and serial links (gcs.mavlink.stream_links through gcs.mavlink.transport), on
loopback sockets and a pty the tests own: frames cut anywhere are joined, a tcpin peer is a
route, a tcp client reconnects and says each outage once, a serial port is read and written."""

from __future__ import annotations

import asyncio
import os
import socket
from collections.abc import Awaitable, Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.mavlink import stream_links as streams
from gcs.mavlink.transport import EndpointError, MavlinkTransport, VehicleKey
from gcs.mavlink.urls import parse_url
from linkwire.codec import LinkCodec
from linkwire.fdstream import open_pty

#: A wall-clock bound on what the loopback takes (never a wait for physics).
DEADLINE_WALL_S = 10.0


def heartbeat(sysid: int) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 1)
    return bytes(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 3, 3).pack(mav))


def gcs_heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                             0, 0, 0, 3)


async def until(condition: Callable[[], bool]) -> None:
    async def poll() -> None:
        while not condition():
            await asyncio.sleep(0.01)
    await asyncio.wait_for(poll(), DEADLINE_WALL_S)


def run(coro: Callable[[], Awaitable[None]]) -> None:
    asyncio.run(coro())  # type: ignore[arg-type]


def test_a_tcpin_peer_is_a_route_and_its_frames_may_come_cut_anywhere() -> None:
    async def go() -> None:
        got: list[tuple[VehicleKey, str]] = []
        said: list[str] = []
        links = MavlinkTransport([parse_url("tcpin://127.0.0.1:0")],
                                 lambda key, msg: got.append((key, msg.get_type())),
                                 say=said.append)
        await links.open()
        try:
            reader, writer = await asyncio.open_connection("127.0.0.1", links.local_port(0))
            data = heartbeat(7) * 3
            for k in range(len(data)):  # one byte per write
                writer.write(data[k:k + 1])
                await writer.drain()
            await until(lambda: len(got) == 3)
            assert got == [(VehicleKey(0, 7), "HEARTBEAT")] * 3
            assert links.stats.dropped == 0
            assert list(links.routes) == [VehicleKey(0, 7)]
            links.broadcast(gcs_heartbeat())  # the route's peer hears the station
            parser = LinkCodec(7, 1, stream=True)
            heard: list[Any] = []
            while not heard:
                heard += parser.parse(await asyncio.wait_for(reader.read(4096),
                                                             DEADLINE_WALL_S))
            assert heard[0].get_type() == "HEARTBEAT" and heard[0].get_srcSystem() == 255
            writer.close()
            await until(lambda: any("disconnected" in line for line in said))
            assert said[0].startswith("link tcpin://127.0.0.1:0: peer 127.0.0.1:")
            assert said[0].endswith(" connected")
        finally:
            links.close()

    run(go)


def test_a_tcp_client_waits_for_its_peer_reconnects_and_says_each_outage_once(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(streams, "RECONNECT_FIRST_WALL_S", 0.02)
    monkeypatch.setattr(streams, "RECONNECT_MAX_WALL_S", 0.05)

    async def go() -> None:
        probe = socket.socket()
        probe.bind(("127.0.0.1", 0))  # a port nobody listens on yet (held, not listening)
        port = probe.getsockname()[1]
        got: list[VehicleKey] = []
        said: list[str] = []
        links = MavlinkTransport([parse_url(f"tcp://127.0.0.1:{port}")],
                                 lambda key, _msg: got.append(key), say=said.append)
        await links.open()  # the peer is not up: open() still succeeds, the link retries
        try:
            await until(lambda: len(said) == 1)
            await asyncio.sleep(0.2)  # several retries fail meanwhile: said once
            assert len(said) == 1 and said[0].startswith(
                f"link tcp://127.0.0.1:{port} is down: ")
            probe.close()
            connections: list[asyncio.StreamWriter] = []

            async def accept(_r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
                connections.append(w)
                w.write(heartbeat(3))

            server = await asyncio.start_server(accept, "127.0.0.1", port)
            await until(lambda: len(got) == 1)
            assert said[1] == f"link tcp://127.0.0.1:{port} is up again"
            links.broadcast(gcs_heartbeat())  # a fixed address, as udpout's
            connections[0].close()  # the vehicle drops the link, then comes back
            await until(lambda: len(got) == 2)
            assert said[2].startswith(f"link tcp://127.0.0.1:{port} is down: ")
            assert said[3] == f"link tcp://127.0.0.1:{port} is up again"
            assert got == [VehicleKey(0, 3)] * 2 and len(connections) == 2
            server.close()
        finally:
            links.close()

    run(go)


def test_a_tcpin_port_in_use_is_one_line() -> None:
    async def go() -> None:
        taken = socket.socket()
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        links = MavlinkTransport([parse_url(f"tcpin://127.0.0.1:{port}")], lambda *_: None)
        with pytest.raises(EndpointError, match=f"cannot open tcpin://127.0.0.1:{port}: "):
            await links.open()
        taken.close()

    run(go)


def test_a_serial_port_is_read_and_written_as_a_stream() -> None:
    async def go() -> None:
        controller, follower, path = open_pty()
        got: list[VehicleKey] = []
        links = MavlinkTransport([parse_url(f"{path},115200")],
                                 lambda key, _msg: got.append(key))
        await links.open()
        try:
            # opening a serial port flushes what waited in it (pyserial): write once open
            await until(lambda: links.stream_links()[0].opened == 1)
            data = heartbeat(9) * 2
            os.write(controller, data[:5])
            await asyncio.sleep(0.05)
            os.write(controller, data[5:])
            await until(lambda: len(got) == 2)
            assert got == [VehicleKey(0, 9)] * 2 and links.stats.dropped == 0
            links.broadcast(gcs_heartbeat())
            parser = LinkCodec(9, 1, stream=True)
            heard: list[Any] = []

            async def read() -> None:
                while not heard:
                    try:
                        heard.extend(parser.parse(os.read(controller, 4096)))
                    except BlockingIOError:
                        await asyncio.sleep(0.01)
            await asyncio.wait_for(read(), DEADLINE_WALL_S)
            assert heard[0].get_srcSystem() == 255
        finally:
            links.close()
            os.close(controller)
            os.close(follower)

    run(go)


def test_ipv6_udp_links_carry_frames_both_ways() -> None:
    if not socket.has_ipv6:
        pytest.skip("no IPv6")

    async def go() -> None:
        got: list[VehicleKey] = []
        station = MavlinkTransport([parse_url("udpin://[::1]:0")],
                                   lambda key, _msg: got.append(key))
        try:
            await station.open()
        except EndpointError as exc:
            pytest.skip(f"no IPv6 loopback: {exc}")
        try:
            vehicle = socket.socket(socket.AF_INET6, socket.SOCK_DGRAM)
            vehicle.bind(("::1", 0))
            vehicle.setblocking(False)
            vehicle.sendto(heartbeat(4), ("::1", station.local_port(0)))
            await until(lambda: got == [VehicleKey(0, 4)])
            assert station.routes[VehicleKey(0, 4)] == ("::1", vehicle.getsockname()[1])
            station.broadcast(gcs_heartbeat())
            loop = asyncio.get_running_loop()
            data = await asyncio.wait_for(loop.sock_recv(vehicle, 4096), DEADLINE_WALL_S)
            assert LinkCodec(4, 1).parse(data)[0].get_srcSystem() == 255
            vehicle.close()
        finally:
            station.close()

    run(go)
