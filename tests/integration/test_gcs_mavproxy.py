"""MAVProxy (its PyPI package, run as users run it) as the router between a 4-vehicle link-sim
fleet and the station: one `--master udpin:` that every vehicle sends to and one `--out
udpout:` to the station. pymavlink's udpin sends what it forwards to every address it heard
from, so each vehicle gets the station's commands (each acts on its own sysid). The router's
forwarding latency is what limits the speed-up (docs/ground-station.md, "Through a router"):
this flies at --speed 2."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import Program, Station, read_summary
from tests.integration.sim_fixtures import SimProcess, free_udp_port

pytestmark = pytest.mark.integration

MAVPROXY = shutil.which("mavproxy.py", path=str(Path(sys.executable).parent))
ROUTER_SPEED = 2.0


@pytest.mark.skipif(MAVPROXY is None, reason="mavproxy.py is not installed (make installs it)")
def test_four_vehicles_link_through_mavproxy(tmp_path: Path) -> None:
    assert MAVPROXY is not None
    out = tmp_path / "run"
    with Station(4, out, speed=ROUTER_SPEED) as gcs:
        master_port = free_udp_port()
        router = Program([sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{master_port}",
                          f"--out=udpout:127.0.0.1:{gcs.port}", "--daemon",
                          "--non-interactive", f"--state-basedir={tmp_path}"])
        with router, SimProcess("--speed", f"{ROUTER_SPEED:g}", count=4,
                                gcs_port=master_port):
            assert gcs.finish(240) == 0, gcs.transcript() + router.transcript()
    summary = read_summary(out)
    assert summary["linked"] is True and summary["outcome"] == "linked"
    assert summary["collisions"] == 0
    assert sorted(summary["vehicle_identities"]) == ["1", "2", "3", "4"]
    # The HOLD at the end, through the router, was confirmed by every vehicle.
    assert summary["end_unconfirmed"] == []
