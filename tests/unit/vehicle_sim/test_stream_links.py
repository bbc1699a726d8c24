"""link-sim's stream GCS links (vehicle_sim.stream_links through vehicle_sim.udp): the
ArduPilot-SITL port numbering, the plan's checks, and a fleet whose GCS links are TCP servers
and ptys, read and written on loopback (frames cut anywhere are joined; one ground station
at a time on a TCP server)."""

from __future__ import annotations

import asyncio
import os
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.codec import LinkCodec
from vehicle_sim.stream_links import TcpServerLink
from vehicle_sim.udp import ChannelPlan, FleetServer
from vehicle_sim.world import World, WorldConfig

DEADLINE_WALL_S = 10.0  # a bound on loopback I/O, never a wait for physics


def gcs_heartbeat() -> bytes:
    mav = mavlink.MAVLink(None, 255, 190)
    return bytes(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3).pack(mav))


def test_tcp_ports_follow_ardupilot_sitl_s_numbering() -> None:
    plan = ChannelPlan(tcp_base_port=5760)
    assert [plan.tcp_port(i) for i in range(3)] == [5760, 5770, 5780]
    assert ChannelPlan(tcp_base_port=0).tcp_port(7) == 0


def test_the_plan_refuses_tcp_ports_past_65535_and_a_wrong_number_of_devices() -> None:
    assert ChannelPlan(tcp_base_port=65000, api_channels=False).check(0, 100)[0] == (
        "instance 99's TCP port 65990 (--tcp-base-port + 10 x instance) is outside 1-65535")
    problems = ChannelPlan(serial=("/dev/ttyS1",), api_channels=False).check(0, 2)
    assert problems == ["--serial names 1 device(s) for 2 vehicle(s): one per vehicle, or pty"]
    assert ChannelPlan(serial=("pty",), api_channels=False).check(0, 2) == []


def fleet(plan: ChannelPlan) -> FleetServer:
    world = World(np.array([[0.0, 0.0], [10.0, 0.0]]), WorldConfig(), log=lambda _t: None)
    return FleetServer(world, plan, log=lambda _t: None)


async def read_until(read: Any, parser: LinkCodec, want: int) -> list[Any]:
    got: list[Any] = []

    async def loop() -> None:
        while len(got) < want:
            got.extend(parser.parse(await read()))
    await asyncio.wait_for(loop(), DEADLINE_WALL_S)
    return got


def test_a_tcp_gcs_link_joins_cut_frames_and_serves_one_ground_station_at_a_time() -> None:
    async def go() -> None:
        server = fleet(ChannelPlan(tcp_base_port=0, api_channels=False))
        await server.open()
        try:
            lines = server.link_lines()
            assert len(lines) == 2 and lines[0].startswith("sysid 1 GCS link: tcp server ")
            port = int(lines[0].split("(connect tcp://127.0.0.1:")[1].rstrip(")"))
            reader, writer = await asyncio.open_connection("127.0.0.1", port)
            data = gcs_heartbeat()
            for k in range(len(data)):
                writer.write(data[k:k + 1])
                await writer.drain()
            channel = server.channels[0][0]

            async def heard() -> None:
                while channel.messages_received < 1:
                    await asyncio.sleep(0.01)
            await asyncio.wait_for(heard(), DEADLINE_WALL_S)
            assert channel.codec.rx.dropped == 0
            server.world.tick()
            server.flush_all()
            got = await read_until(lambda: reader.read(65536), LinkCodec(255, 190, stream=True),
                                   1)
            assert {m.get_srcSystem() for m in got} == {1}
            # a second ground station takes the link over; the first is closed
            _reader2, writer2 = await asyncio.open_connection("127.0.0.1", port)

            async def closed() -> None:
                while await reader.read(65536):
                    pass
            await asyncio.wait_for(closed(), DEADLINE_WALL_S)  # the first one's end of file
            link = channel.stream_link
            assert isinstance(link, TcpServerLink) and link.connections == 2
            writer.close()
            writer2.close()
        finally:
            server.close()

    asyncio.run(go())


def test_a_pty_gcs_link_is_read_and_written() -> None:
    async def go() -> None:
        server = fleet(ChannelPlan(serial=("pty",), api_channels=False))
        await server.open()
        try:
            lines = server.link_lines()
            assert lines[1].startswith("sysid 2 GCS link: serial pty /dev/")
            path = lines[1].split("(connect serial:")[1].rsplit(":", 1)[0]
            fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            try:
                data = gcs_heartbeat() * 2
                os.write(fd, data[:7])
                os.write(fd, data[7:])
                channel = server.channels[1][0]

                async def heard() -> None:
                    while channel.messages_received < 2:
                        await asyncio.sleep(0.01)
                await asyncio.wait_for(heard(), DEADLINE_WALL_S)
                server.world.tick()
                server.flush_all()

                async def read() -> bytes:
                    while True:
                        try:
                            return os.read(fd, 65536)
                        except BlockingIOError:
                            await asyncio.sleep(0.01)
                got = await read_until(read, LinkCodec(255, 190, stream=True), 1)
                assert {m.get_srcSystem() for m in got} == {2}
            finally:
                os.close(fd)
        finally:
            server.close()

    asyncio.run(go())


@pytest.mark.parametrize("argv", [["--tcp-base-port", "5760", "--serial", "pty"]])
def test_tcp_and_serial_are_one_or_the_other(argv: list[str],
                                             capsys: pytest.CaptureFixture[str]) -> None:
    import vehicle_sim.cli  # noqa: PLC0415

    with pytest.raises(SystemExit) as stop:
        vehicle_sim.cli.main(["fleet", "--count", "1", *argv])
    err = capsys.readouterr().err
    assert stop.value.code == 2 and len(err.splitlines()) == 1 and "not allowed with" in err
