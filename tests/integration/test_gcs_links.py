"""The station flies a 2-vehicle mission over the links real vehicles use, against `link-sim`
subprocesses: TCP (the station a client of ArduPilot-SITL-style TCP servers, one `link-sim
vehicle` process per instance as `sim_vehicle.py -I N` runs them), serial (link-sim's ptys),
and a TCP link that drops mid-mission and comes back (the station reconnects; the mission
links).

Every port is the OS's choice (`--tcp-base-port 0`: link-sim prints each vehicle's); waits are
on the programs' output with wall-clock deadlines, never sleeps for physics.
"""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import LINK_GCS, SPEED, Program, read_events, read_summary
from tests.integration.sim_fixtures import LINK_SIM

pytestmark = pytest.mark.integration


def sim_vehicle(instance: int, *link: str) -> Program:
    """`link-sim vehicle --instance I` at SPEED with its GCS link given by `link`."""
    return Program([*LINK_SIM, "vehicle", "--instance", str(instance), "--speed", f"{SPEED:g}",
                    "--no-api-links", "--gcs-local-base-port", "0", *link,
                    "--stop-with-parent"])


def connect_url(sim: Program) -> str:
    """The URL link-sim printed for its vehicle's GCS link ('... (connect URL)')."""
    line = sim.wait_line("GCS link: ", 60.0)
    return line.rsplit("(connect ", 1)[1].rstrip(")")


def station(out: Path, *urls: str) -> Program:
    connects = [arg for url in urls for arg in ("--connect", url)]
    return Program([*LINK_GCS, "run", "--count", "2", *connects, "--speed", f"{SPEED:g}",
                    "--out", str(out), "--no-figures"])


def assert_two_networks_linked(out: Path) -> None:
    summary = read_summary(out)
    assert summary["linked"] is True, summary.get("abort_reason")
    assert summary["vehicles"] == [1, 1002]  # one network per URL: sysid 2 on network 1
    assert summary["collisions"] == 0
    # a pair across networks flies as a virtual link (no latch command crosses networks)
    assert summary["latches"]["virtual"] == 1, summary["latches"]


def test_two_vehicles_link_over_tcp_as_ardupilot_sitl_s(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with sim_vehicle(0, "--tcp-base-port", "0") as one, \
            sim_vehicle(1, "--tcp-base-port", "0") as two:
        urls = [connect_url(one), connect_url(two)]
        assert all(url.startswith("tcp://127.0.0.1:") for url in urls), urls
        with station(out, *urls) as gcs:
            assert gcs.finish(180) == 0, gcs.transcript()
    assert_two_networks_linked(out)
    identities = read_summary(out)["vehicle_identities"]
    assert identities["1002"]["connection"] == urls[1]


def test_two_vehicles_link_over_serial_ptys(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with sim_vehicle(0, "--serial", "pty") as one, sim_vehicle(1, "--serial", "pty") as two:
        urls = [connect_url(one), connect_url(two)]
        assert all(url.startswith("serial:/dev/") for url in urls), urls
        # pymavlink's DEVICE,BAUD form for one of them, MAVSDK's for the other
        pymavlink_form = urls[1].removeprefix("serial:").rsplit(":", 1)[0] + ",57600"
        with station(out, urls[0], pymavlink_form) as gcs:
            assert gcs.finish(180) == 0, gcs.transcript()
    assert_two_networks_linked(out)


class DroppingProxy:
    """A TCP relay between the station and a vehicle's TCP server (a radio link): `drop()`
    closes both sides at once, as a link that fails does; the next connection the station
    makes is relayed again."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = int(self.listener.getsockname()[1])
        self.lock = threading.Lock()
        self.pairs: list[tuple[socket.socket, socket.socket]] = []
        self.accepted = 0
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self.listener.accept()
            except OSError:
                return
            vehicle = socket.create_connection(self.upstream)
            with self.lock:
                self.pairs.append((client, vehicle))
                self.accepted += 1
            for a, b in ((client, vehicle), (vehicle, client)):
                threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        with contextlib.suppress(OSError):
            while data := src.recv(65536):
                dst.sendall(data)
        for s in (src, dst):
            with contextlib.suppress(OSError):
                s.shutdown(socket.SHUT_RDWR)

    def drop(self) -> None:
        with self.lock:
            pairs, self.pairs = self.pairs, []
        for pair in pairs:
            for s in pair:
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)
                s.close()

    def close(self) -> None:
        self.listener.close()
        self.drop()


@contextlib.contextmanager
def dropping_proxy(url: str) -> Iterator[DroppingProxy]:
    host, port = url.removeprefix("tcp://").rsplit(":", 1)
    proxy = DroppingProxy((host, int(port)))
    try:
        yield proxy
    finally:
        proxy.close()


def test_a_tcp_link_that_drops_mid_mission_is_reconnected_and_the_mission_links(
        tmp_path: Path) -> None:
    out = tmp_path / "run"
    with sim_vehicle(0, "--tcp-base-port", "0") as one, \
            sim_vehicle(1, "--tcp-base-port", "0") as two:
        direct = connect_url(one)
        with dropping_proxy(connect_url(two)) as proxy:
            relayed = f"tcp://127.0.0.1:{proxy.port}"
            with station(out, direct, relayed) as gcs:
                gcs.wait_line("phase 1/1 | pair distances", 120.0)
                proxy.drop()
                down = gcs.wait_line(f"link {relayed} is down", 60.0)
                gcs.wait_line(f"link {relayed} is up again", 60.0)
                assert gcs.finish(180) == 0, gcs.transcript()
            assert proxy.accepted == 2
    assert_two_networks_linked(out)
    # said once per outage, in one line naming the link
    lines = gcs.out + gcs.err
    assert sum(f"link {relayed} is down" in line for line in lines) == 1, lines
    assert "reconnecting" in down
    assert not [line for line in lines if direct in line and "down" in line]
    links = read_summary(out)["mavlink"]["stream_links"]
    assert [(link["url"], link["opened"], link["lost"]) for link in links] == [
        (direct, 1, 0), (relayed, 2, 1)], links
    # the reconnect took milliseconds: no vehicle was lost, no failsafe was flown
    assert not [e for e in read_events(out) if e["event"] in ("failsafe", "vehicle_lost")]
