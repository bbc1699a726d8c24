"""A fleet split over two `link-sim` processes (`--first-instance`): each process is a world of
its own, so a latch towards a vehicle of the other answers UNSUPPORTED and the station flies
that pair as a virtual link; the mission links."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import Station, read_events, read_summary
from tests.integration.sim_fixtures import SimProcess

pytestmark = pytest.mark.integration

SPLIT_SPEED = 4.0  # two fleets and a station on 2 cores: 10x overloads them


def test_a_fleet_split_over_two_processes_links_by_a_virtual_link(tmp_path: Path) -> None:
    out = tmp_path / "run"
    speed = ("--speed", f"{SPLIT_SPEED:g}")
    with Station(2, out, speed=SPLIT_SPEED) as gcs, \
            SimProcess(*speed, count=1, gcs_port=gcs.port), \
            SimProcess(*speed, "--first-instance", "1", count=1, gcs_port=gcs.port):
        assert gcs.finish(240) == 0, gcs.transcript()
    summary = read_summary(out)
    assert summary["linked"] is True and summary["collisions"] == 0
    virtual = [e for e in read_events(out) if e["event"] == "virtual_link"]
    assert [e["pair"] for e in virtual] == [[[1], [2]]]
    assert "UNSUPPORTED" in virtual[0]["reason"]
