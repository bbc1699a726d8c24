"""`link-gcs test --connect URL`: a scenario file flown against vehicles the station did not
start (here a `link-sim fleet` process, as real PX4 or ArduPilot SITL would be), in real time.

The station binds port 0 and says which (`listening on udp 127.0.0.1:PORT`, as `link-gcs run`
does); the fleet is started after, sending there. A scenario with faults is skipped (only
link-sim in process can inject them). Two vehicles 1.5 m apart: about 22 s of real time.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import LINK_GCS, Program
from tests.integration.sim_fixtures import SimProcess

pytestmark = pytest.mark.integration


def test_a_scenario_flies_the_vehicles_at_the_url_and_a_faulty_one_is_skipped(
        tmp_path: Path) -> None:
    (tmp_path / "pair.scenario.toml").write_text(
        "[fleet]\ncount = 2\n[expect]\nlinked = true\nmax_collisions = 0\nphases = 1\n")
    (tmp_path / "faulty.scenario.toml").write_text(
        "[fleet]\ncount = 2\n[[fault]]\nat_s = 5\nvehicle = 1\nkind = \"link_down\"\n"
        "[expect]\nlinked = true\n")
    out = tmp_path / "out"
    with Program([*LINK_GCS, "test", str(tmp_path), "--connect", "udpin://127.0.0.1:0",
                  "--out", str(out)]) as station:
        port = int(station.wait_line("listening on udp 127.0.0.1:").rsplit(":", 1)[1])
        with SimProcess(count=2, positions=[[0.0, 0.0], [0.0, 1.5]], tmp=tmp_path,
                        gcs_port=port):
            status = station.finish(timeout_s=180.0)
    said = station.transcript()
    assert status == 0, said
    assert f"SKIP {tmp_path / 'faulty.scenario.toml'}: faults need link-sim" in said
    assert f"PASS {tmp_path / 'pair.scenario.toml'}: linked, 1 phase in " in said
    # the station's own progress lines, as link-gcs run's (a start at once: no waiting line)
    assert "connected: 2 vehicles" in said and "waiting for a start" not in said, said
    assert "2 scenarios: 1 passed, 0 failed, 1 skipped" in said
    assert (out / "pair" / "summary.json").is_file()
