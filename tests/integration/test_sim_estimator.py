"""`link-sim --estimator-noise` over real UDP: the reported positions of parked vehicles wander
(and only with the option), the frame a ground station builds from them (GLOBAL_POSITION_INT
minus LOCAL_POSITION_NED) stays put, and a vehicle draws the same noise in a fleet and alone."""

from __future__ import annotations

import time

import numpy as np
import pymap3d
import pytest

from tests.integration.sim_fixtures import Gcs, SimProcess, sim_and_gcs

pytestmark = pytest.mark.integration
HOME = (47.397742, 8.545594, 488.0)


def record(gcs: Gcs, sysid: int, sim_seconds: float, wall_timeout: float = 15.0) -> dict[
        int, tuple[float, float, float, float]]:
    """time_boot_ms -> (local x, local y, global north, global east) of one vehicle."""
    out: dict[int, tuple[float, float, float, float]] = {}
    deadline = time.monotonic() + wall_timeout
    while time.monotonic() < deadline:
        gcs.pump()
        local = gcs.latest.get((sysid, "LOCAL_POSITION_NED"))
        glob = gcs.latest.get((sysid, "GLOBAL_POSITION_INT"))
        if local is None or glob is None or local.time_boot_ms != glob.time_boot_ms:
            continue
        n, e, _ = pymap3d.geodetic2ned(glob.lat / 1e7, glob.lon / 1e7, glob.alt / 1e3, *HOME)
        out[local.time_boot_ms] = (local.x, local.y, float(n), float(e))
        if max(out) - min(out) >= sim_seconds * 1000:
            return out
    raise AssertionError(f"only {len(out)} positions from {sysid} in {wall_timeout} s")


def test_parked_vehicles_wander_only_with_the_noise() -> None:
    with sim_and_gcs("--speed", "10", "--estimator-noise", "px4-sih", count=2) as (sim, gcs):
        assert sim.ready_line.endswith(", speed 10x, estimator noise px4-sih")
        track = np.array(list(record(gcs, 2, 12.0).values()))
    local, glob = track[:, :2], track[:, 2:]
    assert float(np.ptp(local, axis=0).max()) > 0.1  # on the ground, the estimate moves
    # GLOBAL - LOCAL is the vehicle's origin: fixed, as the station's common frame needs.
    assert float(np.ptp(glob - local, axis=0).max()) < 0.05
    with sim_and_gcs("--speed", "10", count=2) as (sim, gcs):
        assert "estimator" not in sim.ready_line
        track = np.array(list(record(gcs, 2, 5.0).values()))
    assert float(np.ptp(track[:, :2], axis=0).max()) == 0.0


def test_a_vehicle_draws_the_same_noise_in_a_fleet_and_alone() -> None:
    noise = ("--speed", "10", "--estimator-noise", "px4-sih", "--seed", "4")
    with sim_and_gcs(*noise, count=3) as (_sim, gcs):
        fleet = record(gcs, 2, 8.0)
    with Gcs() as gcs, SimProcess(*noise, "--instance", "1", command="vehicle",
                                  gcs_port=gcs.port):
        alone = record(gcs, 2, 8.0)
    common = sorted(set(fleet) & set(alone))
    assert len(common) > 20
    np.testing.assert_allclose([fleet[t][:2] for t in common], [alone[t][:2] for t in common],
                               atol=1e-6)
