"""The link-sim command line: ready line, clean stop on SIGINT/SIGTERM, one-line errors."""

from __future__ import annotations

import re
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from tests.integration.sim_fixtures import LINK_SIM, SimProcess, free_udp_port

pytestmark = pytest.mark.integration


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LINK_SIM, *args], capture_output=True, text=True, timeout=30,
                          check=False)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["fleet", "--count", "255"], "254"),
        (["fleet", "--count", "10", "--first-instance", "250"], "254"),
        (["fleet", "--count", "0"], "at least 1"),
        (["fleet", "--count", "2", "--speed", "fast"], "--speed"),
        (["fleet", "--count", "2", "--home", "95,0,0"], "--home"),
        (["fleet", "--count", "2", "--loss", "150"], "--loss"),
        (["fleet", "--count", "2", "--positions", "/nonexistent.json"],
         "positions file /nonexistent.json not found"),
        (["fleet", "--count", "2", "--signing-key", "/nonexistent.key"], "signing key"),
        (["fleet", "--count", "60"], "local port"),
        (["fleet"], "--count"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(args: list[str], needle: str) -> None:
    r = run_cli(*args)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in r.stderr


def test_bad_positions_file_contents(tmp_path: Path) -> None:
    for text, needle in [("{", "is not valid JSON (line 1, column 2"), ("[[1, 2], [3]]", "entry 1"),
                         ("[[1, 2]]", "has 1 entries")]:
        path = tmp_path / "p.json"
        path.write_text(text)
        r = run_cli("fleet", "--count", "2", "--positions", str(path), "--no-api-links")
        assert r.returncode == 2 and needle in r.stderr and len(r.stderr.splitlines()) == 1


def test_port_in_use_is_a_one_line_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = run_cli("fleet", "--count", "1", "--no-api-links", "--gcs-local-base-port",
                    str(port), "--gcs-port", str(free_udp_port()))
    assert r.returncode == 2 and "cannot bind" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_ready_line_and_clean_stop(sig: int) -> None:
    with SimProcess("--speed", "5", count=3, api=True) as sim:
        ready = sim.ready_line
        assert ready.startswith("link-sim: 3 PX4 vehicles ready, sysids 1-3, GCS link -> "
                                f"127.0.0.1:{sim.gcs_port}, API links -> {sim.api_base}..")
        line = sim.stop(sig)
        assert sim.proc.returncode == 0
        assert f"stopped by {signal.Signals(sig).name}" in line
        assert re.search(r"x[\d.]+ real time", line)
        sent = re.search(r"tx (\d+) messages in (\d+) datagrams, \d+ send errors; "
                         r"0 collisions; \d+ stalls$", line)
        assert sent is not None and int(sent[2]) <= int(sent[1])
        assert not any("Traceback" in e for e in sim.stderr_lines)


def test_single_vehicle_command_numbers_the_sysid() -> None:
    with SimProcess("--instance", "4", command="vehicle", count=1) as sim:
        assert "1 PX4 vehicle ready, sysid 5" in sim.ready_line
        sim.stop()
