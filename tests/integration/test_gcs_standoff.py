"""The standoff link over real UDP (docs/estimators.md, "The link rule"): `link-gcs run`
against `link-sim fleet --no-latch` with ~0.5 m estimator noise at --speed 10. The vehicles
report their accuracy (GPS_RAW_INT h_acc ~507 mm); no distance can confirm 5 cm and no latch
answers, so every pair links by standoff at max(delta, 2 sqrt(2) sigma) ~ 1.43 m, without a
collision, and summary.json names the separations."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from tests.integration.gcs_fixtures import Station, fleet, read_events, read_summary

pytestmark = pytest.mark.integration

DRIFT_M = "0.6"  # link-sim custom noise: ~0.51 m per axis (h_acc 507 mm)


def test_without_a_latch_noisy_pairs_link_by_standoff_without_collision(tmp_path: Path) -> None:
    out = tmp_path / "run"
    with Station(4, out, "--phase-timeout-s", "200") as gcs, \
            fleet(gcs, 4, "--no-latch", "--estimator-noise", "custom", "--gnss-drift-m",
                  DRIFT_M, tmp=tmp_path,
                  positions=[[0.0, 0.0], [6.0, 0.0], [0.0, 14.0], [6.0, 14.0]]) as sim:
        assert gcs.finish(150) == 0, gcs.transcript()
    summary = read_summary(out)
    assert summary["linked"] is True, summary["reasons"]
    assert summary["collisions"] == 0
    assert summary["latches"]["physical"] == 0 and summary["latches"]["virtual"] >= 1
    sigmas = {vid: acc["sigma_m"] for vid, acc in summary["position_accuracy"].items()}
    assert len(sigmas) == 4 and all(0.45 <= s <= 0.55 for s in sigmas.values()), sigmas
    assert {acc["source"] for acc in summary["position_accuracy"].values()} == {
        "GPS_RAW_INT h_acc"}
    standoff_m = 2.0 * math.sqrt(2.0) * max(sigmas.values())
    links = summary["links"]
    assert len(links) == 3 and {link["by"] for link in links} == {"standoff"}, links
    for link in links:
        assert link["separation_m"] == pytest.approx(standoff_m, abs=0.01)
        assert link["distance_m"] <= link["separation_m"] + 1e-9  # never before it
    linked = [e for e in read_events(out) if e["event"] == "pair_linked"]
    assert [e["separation_m"] for e in linked] == pytest.approx(
        [link["separation_m"] for link in links], abs=1e-4)
    assert any("pairs without a latch link at a" in line for line in gcs.out + gcs.err), \
        gcs.transcript()
    assert not any("collision:" in line for line in sim.stderr_lines)
