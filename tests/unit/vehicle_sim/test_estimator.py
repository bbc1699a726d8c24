"""The estimator-noise model (vehicle_sim/estimator.py) on its own: its statistics match its
parameters over a long seeded run, the same seed gives the same noise, every vehicle has its
own stream. Simulated time only; the world's use of it is in test_estimator_world.py."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.estimator import PRESETS, PX4_SIH, Estimator, EstimatorNoise

NOISE = EstimatorNoise(gnss_noise_m=0.2, gnss_drift_m=0.5, gnss_drift_tau_s=5.0,
                       gnss_vel_noise_m_s=0.07, fix_rate_hz=8.0, ekf_tau_s=2.0, seed=7)


def run(noise: EstimatorNoise, instances: list[int], fixes: int) -> dict[str, np.ndarray]:
    """Every fix's drift, fix error, estimate errors: arrays (fixes, vehicles, 2)."""
    est = Estimator(noise, instances)
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("drift", "fix", "pos", "vel")}
    dt = noise.fix_interval_s
    for k in range(1, fixes + 1):
        assert est.advance(k * dt) == 1
        out["drift"].append(est.drift_m)
        out["fix"].append(est.fix_error_m)
        out["pos"].append(est.pos_error_m)
        out["vel"].append(est.vel_error_m_s)
    return {k: np.array(v) for k, v in out.items()}


def autocorrelation(x: np.ndarray, lag: int) -> float:
    """Pooled autocorrelation of (time, ...) series at a lag (in samples)."""
    x = x - x.mean(axis=0)
    return float(np.mean(x[:-lag] * x[lag:]) / np.mean(x * x))


@pytest.fixture(scope="module")
def long_run() -> dict[str, np.ndarray]:
    return run(NOISE, list(range(16)), 16_000)  # 2000 s of simulated fixes, 16 vehicles


def test_the_statistics_match_the_parameters(long_run: dict[str, np.ndarray]) -> None:
    drift, fix, pos, vel = (long_run[k] for k in ("drift", "fix", "pos", "vel"))
    assert float(drift.std()) == pytest.approx(NOISE.gnss_drift_m, rel=0.08)
    assert float((fix - drift).std()) == pytest.approx(NOISE.gnss_noise_m, rel=0.03)
    assert float(pos.std()) == pytest.approx(NOISE.predicted_position_std_m(), rel=0.08)
    assert float(vel.std()) == pytest.approx(NOISE.predicted_velocity_std_m_s(), rel=0.05)
    # Zero mean, per axis.
    assert np.all(np.abs(pos.mean(axis=(0, 1))) < 0.05)
    # The drift's correlation time: e^-1 after tau.
    lag = round(NOISE.gnss_drift_tau_s / NOISE.fix_interval_s)
    assert autocorrelation(drift, lag) == pytest.approx(math.exp(-1.0), abs=0.06)
    # The white part is white: uncorrelated from one fix to the next.
    assert abs(autocorrelation(fix - drift, 1)) < 0.02


def test_the_estimate_lags_the_fixes_by_the_ekf_time_constant() -> None:
    noise = EstimatorNoise(gnss_noise_m=0.0, gnss_drift_m=0.0, gnss_drift_tau_s=3600.0,
                           ekf_tau_s=2.0, seed=3)
    est = Estimator(noise, [0])
    est.drift_m = np.array([[1.0, -2.0]])  # a step: the fixes jump there, the estimate is at 0
    est.advance(2.0)  # one time constant
    np.testing.assert_allclose(est.pos_error_m / est.drift_m, 1.0 - math.exp(-1.0), atol=0.002)


def test_vehicles_are_independent(long_run: dict[str, np.ndarray]) -> None:
    # The white draws of different vehicles (16 000 per vehicle) are uncorrelated ...
    white = (long_run["fix"] - long_run["drift"])[:, :, 0]
    corr = np.corrcoef(white.T)
    off = corr[~np.eye(corr.shape[0], dtype=bool)]
    assert float(np.abs(off).max()) < 0.04
    # ... and so are their estimates (about 200 correlation times each: a looser bound).
    pos = long_run["pos"]
    corr = np.corrcoef(pos[:, :, 0].T)
    off = corr[~np.eye(corr.shape[0], dtype=bool)]
    assert float(np.sqrt(np.mean(off**2))) < 0.12
    assert abs(float(off.mean())) < 0.03
    # North and east of one vehicle too.
    assert abs(float(np.corrcoef(pos[:, 0, 0], pos[:, 0, 1])[0, 1])) < 0.2


def test_the_same_seed_gives_the_same_noise_and_another_seed_other_noise() -> None:
    a = run(NOISE, [0, 1, 2], 200)
    b = run(NOISE, [0, 1, 2], 200)
    c = run(NOISE.with_seed(8), [0, 1, 2], 200)
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.allclose(a["pos"], c["pos"])


def test_a_vehicle_has_the_same_noise_in_a_fleet_and_alone() -> None:
    """The stream is the instance's: `link-sim vehicle --instance 5` = instance 5 of a fleet."""
    fleet = run(NOISE, [3, 4, 5], 300)
    alone = run(NOISE, [5], 300)
    np.testing.assert_array_equal(fleet["pos"][:, 2], alone["pos"][:, 0])


def test_one_parameter_does_not_reshuffle_the_others_draws() -> None:
    a = run(NOISE, [0], 300)
    b = run(dataclasses.replace(NOISE, gnss_noise_m=0.0, gnss_vel_noise_m_s=0.0), [0], 300)
    np.testing.assert_array_equal(a["drift"], b["drift"])


def test_fixes_come_at_the_fix_rate_in_simulated_time() -> None:
    est = Estimator(NOISE, [0])
    assert est.advance(0.1) == 0
    assert est.advance(0.125) == 1
    assert est.advance(0.14) == 0
    assert est.advance(1.0) == 7
    assert est.fixes == 8


def test_a_model_without_noise_is_inactive_and_bad_values_are_refused() -> None:
    assert not EstimatorNoise().active
    assert PRESETS["off"] is None and PRESETS["px4-sih"] is PX4_SIH
    assert PX4_SIH.active
    for bad in ({"gnss_noise_m": -1.0}, {"gnss_drift_m": math.nan},
                {"gnss_drift_tau_s": 0.0}, {"fix_rate_hz": -8.0}, {"ekf_tau_s": math.inf}):
        with pytest.raises(ValueError, match="estimator noise"):
            EstimatorNoise(**bad)  # type: ignore[arg-type]


def test_the_px4_sih_preset_predicts_the_documented_wander() -> None:
    """docs/vehicle-sim.md: SIH's white GNSS noise alone gives an estimate wander of ~3.5 cm
    per axis through the EKF's lag; with the drift, ~0.59 m."""
    white = dataclasses.replace(PX4_SIH, gnss_drift_m=0.0)
    assert white.predicted_position_std_m() == pytest.approx(0.035, abs=0.002)
    assert PX4_SIH.predicted_position_std_m() == pytest.approx(0.59, abs=0.01)
    assert PX4_SIH.predicted_velocity_std_m_s() == pytest.approx(0.0124, abs=0.001)


def test_the_reported_accuracy_is_the_predicted_error_and_none_without_noise() -> None:
    """GPS_RAW_INT's h_acc (mm) is the model's predicted error per axis; 0 without noise."""
    assert PX4_SIH.reported_h_acc_mm() == round(PX4_SIH.predicted_position_std_m() * 1000)
    assert 580 <= PX4_SIH.reported_h_acc_mm() <= 600
    assert EstimatorNoise().reported_h_acc_mm() == 0
    assert PX4_SIH.fix_type is None  # the personality's own fix type


def test_the_rtk_preset_is_a_centimetre_fix_of_type_rtk_fixed() -> None:
    rtk = PRESETS["rtk"]
    assert rtk is not None
    assert rtk.fix_type == mavlink.GPS_FIX_TYPE_RTK_FIXED == 6
    assert rtk.predicted_position_std_m() == pytest.approx(0.02, abs=0.002)
    assert 18 <= rtk.reported_h_acc_mm() <= 22
    assert rtk.gnss_drift_tau_s > PX4_SIH.gnss_drift_tau_s  # a slow drift
