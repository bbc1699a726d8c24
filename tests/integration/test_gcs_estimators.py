"""Linking on estimated positions over real UDP (docs/estimators.md): `link-gcs run
--link-on latch` against a `link-sim fleet --estimator-noise px4-sih` at --speed 10. Every
link is declared on the latch's capture (link-sim's world reports the true distance), none on
an estimated distance, and the summary records the options."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import Station, fleet, read_events, read_summary

pytestmark = pytest.mark.integration

CAPTURE_M = 0.5  # link-sim's latch funnel, wider than its 0.10 m default: a short test


def test_with_the_noise_a_pair_links_on_its_latch_capture_not_on_an_estimate(
        tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(2, out, "--link-on", "latch", "--delta-from-noise", "0.59", "--sweep-m-s",
                 "1", "--phase-timeout-s", "200") as gcs, \
            fleet(gcs, 2, "--estimator-noise", "px4-sih", "--capture-distance", f"{CAPTURE_M}",
                  tmp=tmp_path, positions=[[0.0, 0.0], [6.0, 0.0]]) as sim:
        assert gcs.finish(120) == 0, gcs.transcript()
    # read once the fleet has stopped and all of its output is in; the world names the pair
    # in the order its latches met ("vehicles 2 and 1" in a run under two busy loops)
    captures = [float(m.group(1)) for line in sim.stderr_lines
                if (m := re.search(r"latch: vehicles (?:1 and 2|2 and 1) at ([\d.]+) m", line))]
    summary = read_summary(out)
    assert summary["linked"] is True
    assert summary["latches"]["physical"] == 1 and summary["latches"]["unengaged"] == 0
    assert summary["guidance"]["link_on"] == "latch"
    assert summary["guidance"]["position_sigma_m"] == 0.59
    assert summary["guidance"]["sweep_m_s"] == 1.0
    # One capture, made on the true distance within the capture distance ...
    assert len(captures) == 1 and captures[0] <= CAPTURE_M + 1e-3, sim.stderr_lines
    # ... and the one link declared on it: after the latch's report, by the latch.
    events = read_events(out)
    kinds = [e["event"] for e in events]
    linked = [e for e in events if e["event"] == "pair_linked"]
    assert [e["by"] for e in linked] == ["latch"]
    assert kinds.index("latch_engaged") < kinds.index("pair_linked")
