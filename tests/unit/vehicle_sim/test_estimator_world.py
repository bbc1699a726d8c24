"""The world with estimator noise (sans I/O, through the loopback ground station): off by
default and then exactly the truth; on, the autopilots fly on the estimate while the physics,
collisions and latches use the truth; the same seed flies the same."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import MAV_CMD_LATCH
from vehicle_sim.autopilot import telemetry
from vehicle_sim.estimator import PRESETS, PX4_SIH, EstimatorNoise
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
VEL_YAW = 2503
OFFBOARD = 6
#: A model whose errors stay where a test puts them (no noise, an EKF that never moves).
FROZEN = EstimatorNoise(gnss_drift_m=1e-12, gnss_drift_tau_s=3600.0, ekf_tau_s=1e9)


def make(start: list[list[float]], noise: EstimatorNoise | None = PX4_SIH,
         **cfg: object) -> LoopbackGcs:
    world = World(np.array(start, dtype=float),
                  WorldConfig(channel_count=1, estimator=noise, **cfg),  # type: ignore[arg-type]
                  log=lambda _text: None)
    return LoopbackGcs(world)


def take_off(g: LoopbackGcs, sysids: list[int]) -> None:
    for sysid in sysids:
        assert g.command(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        assert g.command(sysid, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == ACCEPTED
    g.run(6.0)


def offboard_hold(g: LoopbackGcs, sysids: list[int]) -> None:
    for sysid in sysids:
        g.setpoint(sysid, VEL_YAW, vel=(0.0, 0.0, 0.0))
        assert g.set_mode_px4(sysid, OFFBOARD) == ACCEPTED


def stream_zero(g: LoopbackGcs, sysids: list[int]) -> None:
    for sysid in sysids:
        g.setpoint(sysid, VEL_YAW, vel=(0.0, 0.0, 0.0))


def local_ne(g: LoopbackGcs, sysid: int) -> np.ndarray:
    m = g.latest[(sysid, "LOCAL_POSITION_NED")]
    return np.array([m.x, m.y])


# --- off ------------------------------------------------------------------------------------
def test_off_by_default_the_autopilots_see_the_truth() -> None:
    assert WorldConfig().estimator is None
    for noise in (None, EstimatorNoise(gnss_drift_tau_s=3.0)):  # no noise = off
        g = make([[0, 0], [0, 4]], noise)
        assert g.world.estimator is None
        take_off(g, [1, 2])
        world = g.world
        assert world.estimated_pos_ned_m() is world.fleet.pos_ned_m
        g.run(0.2)
        lat0, lon0, alt0 = world.cfg.home
        for k in range(2):
            m = g.latest[(k + 1, "GLOBAL_POSITION_INT")]
            truth = pymap3d.ned2geodetic(*world.fleet.pos_ned_m[k], lat0, lon0, alt0)
            assert m.lat == pytest.approx(truth[0] * 1e7, abs=1.0)
            assert m.lon == pytest.approx(truth[1] * 1e7, abs=1.0)
            assert world.gnss_fix(k) == world.geodetic(k)


def test_off_the_state_handed_over_is_the_truth_at_every_tick() -> None:
    g = make([[0, 0]], None)
    take_off(g, [1])
    world, ap = g.world, g.world.autopilots[0]
    for _ in range(20):
        before = world.fleet.pos_ned_m[0].tolist(), world.fleet.vel_ned_m_s[0].tolist()
        world.tick()
        assert (ap.state.pos_ned_m, ap.state.vel_ned_m_s) == before


# --- on: estimate = truth + error, flown on -------------------------------------------------
def test_the_estimate_is_the_truth_plus_the_error_in_every_position_message() -> None:
    g = make([[0, 0], [0, 4]])
    take_off(g, [1, 2])
    world = g.world
    est = world.estimator
    assert est is not None
    g.run(3.0)
    before = world.fleet.pos_ned_m.copy()
    world.tick()  # the autopilots were handed the state of the tick's start
    lat0, lon0, alt0 = world.cfg.home
    for k in range(2):
        ap = world.autopilots[k]
        handed = before[k, :2] + est.pos_error_m[k]
        np.testing.assert_allclose(ap.state.pos_ned_m[:2], handed, atol=1e-12)
        # LOCAL_POSITION_NED is the estimate, about the EKF origin (the estimate at boot) ...
        local = telemetry.build(ap, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED).to_message()
        np.testing.assert_allclose([local.x + ap.boot[0], local.y + ap.boot[1]], handed,
                                   atol=1e-5)
        # ... and so are GLOBAL_POSITION_INT and the world's geodetic position (now).
        truth = world.fleet.pos_ned_m[k]
        estimate = truth[:2] + est.pos_error_m[k]
        lat, lon, _ = pymap3d.ned2geodetic(estimate[0], estimate[1], truth[2], lat0, lon0, alt0)
        assert world.geodetic(k)[:2] == pytest.approx((lat, lon), abs=1e-9)
        glob = telemetry.build(ap, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT).to_message()
        assert (glob.lat, glob.lon) == (round(lat * 1e7), round(lon * 1e7))
        # The fix (for GPS_RAW_INT) is the truth plus the fix's error, not the estimate.
        fix = truth[:2] + est.fix_error_m[k]
        lat, lon, _ = pymap3d.ned2geodetic(fix[0], fix[1], truth[2], lat0, lon0, alt0)
        assert world.gnss_fix(k)[:2] == pytest.approx((lat, lon), abs=1e-9)
    assert float(np.abs(est.pos_error_m).max()) > 0.01  # there is an error to see


def test_in_hold_the_vehicle_holds_its_estimate_and_the_truth_wanders() -> None:
    g = make([[0, 0]], seed_noise := PX4_SIH.with_seed(5))
    assert seed_noise.seed == 5
    take_off(g, [1])  # PX4 is in Hold after the takeoff
    world, ap = g.world, g.world.autopilots[0]
    hold = np.array(ap.controller.hold_ne_m)
    est_dev, true_dev = [], []
    for _ in range(120):
        g.run(0.5)
        assert ap.controller.hold_ne_m == tuple(hold)
        est_dev.append(np.linalg.norm(np.array(ap.state.pos_ned_m[:2]) - hold))
        true_dev.append(np.linalg.norm(world.fleet.pos_ned_m[0, :2] - hold))
    # The position loop holds the estimate (lagging the error's changes: MPC_XY_P is about
    # 1/s); the truth moves with the estimator's error.
    rms_est, rms_true = (float(np.sqrt(np.mean(np.square(x)))) for x in (est_dev, true_dev))
    assert rms_true > 0.3
    assert rms_est < 0.5 * rms_true


def test_in_offboard_velocity_the_vehicle_flies_its_velocity_estimate() -> None:
    g = make([[0, 0]])
    take_off(g, [1])
    offboard_hold(g, [1])
    world = g.world
    est = world.estimator
    assert est is not None
    for _ in range(10):
        g.run(2.0, lambda: stream_zero(g, [1]))
        # The estimated velocity follows the command (0); the true one is minus the error.
        truth = world.fleet.vel_ned_m_s[0, :2]
        np.testing.assert_allclose(truth + est.vel_error_m_s[0], 0.0, atol=0.006)
    m = g.latest[(1, "LOCAL_POSITION_NED")]
    assert math.hypot(m.vx, m.vy) < 0.01


# --- on: the truth decides the physics -------------------------------------------------------
def test_collisions_are_between_true_positions() -> None:
    # Truly 1 m apart, estimated at the same point: no collision.
    g = make([[0, 0], [0, 1]], FROZEN)
    assert g.world.estimator is not None
    g.world.estimator.pos_error_m[:] = [[0.0, 0.5], [0.0, -0.5]]
    g.run(1.0)
    assert g.world.collisions == 0
    # Truly 0.2 m apart, estimated 2 m apart: a collision.
    g = make([[0, 0], [0, 0.2]], FROZEN)
    assert g.world.estimator is not None
    g.world.estimator.pos_error_m[:] = [[0.0, -1.0], [0.0, 1.0]]
    g.run(0.1)
    assert g.world.collisions == 1


def test_latches_engage_on_true_positions() -> None:
    # Truly 5 cm apart (within the capture distance), estimated 1 m apart: it engages.
    g = make([[0, 0], [0, 0.05]], FROZEN, collision_radius_m=0.0)
    assert g.world.estimator is not None
    g.world.estimator.pos_error_m[:] = [[0.0, -0.5], [0.0, 0.5]]
    assert g.command(1, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    assert g.world.fleet.group[0] == g.world.fleet.group[1]
    # Estimated at the same point, truly 1 m apart: it does not.
    g = make([[0, 0], [0, 1]], FROZEN)
    assert g.world.estimator is not None
    g.world.estimator.pos_error_m[:] = [[0.0, 0.5], [0.0, -0.5]]
    assert g.command(1, MAV_CMD_LATCH, 2, 1) == ACCEPTED
    g.run(1.0)
    assert g.world.fleet.group[0] != g.world.fleet.group[1]


def test_the_same_seed_flies_the_same() -> None:
    def flight(seed: int) -> np.ndarray:
        g = make([[0, 0], [3, 0]], PX4_SIH.with_seed(seed))
        take_off(g, [1, 2])
        g.run(10.0)
        return np.concatenate([g.world.fleet.pos_ned_m.ravel(),
                               [v for k in (1, 2) for v in local_ne(g, k)]])

    np.testing.assert_array_equal(flight(11), flight(11))
    assert not np.allclose(flight(11), flight(12))


# --- on: the statistics through the world ----------------------------------------------------
def test_the_error_handed_to_the_autopilots_has_the_models_statistics() -> None:
    """200 s of simulated time, 4 vehicles on the ground (the GNSS noise does not rest)."""
    world = World(np.array([[0.0, 0.0], [0.0, 3.0], [3.0, 0.0], [3.0, 3.0]]),
                  WorldConfig(channel_count=1, estimator=PX4_SIH.with_seed(2)),
                  log=lambda _text: None)
    errors = []
    for _ in range(10_000):
        world.tick()
        for ap in world.autopilots:
            ap.outbox.clear()
        errors.append([np.subtract(ap.state.pos_ned_m[:2], world.fleet.pos_ned_m[k, :2])
                       for k, ap in enumerate(world.autopilots)])
    e = np.array(errors)[::5]  # one sample per 0.1 s
    assert float(e.std()) == pytest.approx(PX4_SIH.predicted_position_std_m(), rel=0.2)
    assert np.all(world.fleet.pos_ned_m[:, :2] == [[0, 0], [0, 3], [3, 0], [3, 3]])


def test_gps_raw_int_reports_the_receivers_fix_and_global_position_the_estimate() -> None:
    """A real EKF filters the receiver's fixes: GPS_RAW_INT is the fix, GLOBAL_POSITION_INT
    the estimate. Here the receiver is 5 m east of the truth and the EKF never follows it."""
    noise = EstimatorNoise(gnss_noise_m=0.0, gnss_vel_noise_m_s=0.0, gnss_drift_m=1e-12,
                           gnss_drift_tau_s=3600.0, ekf_tau_s=1e9)
    g = make([[0.0, 0.0], [30.0, 0.0]], noise)
    assert g.world.estimator is not None
    g.world.estimator.drift_m[:] = [[0.0, 5.0], [0.0, 0.0]]
    g.run(3.0)
    lat0, lon0, alt0 = g.world.cfg.home

    def east_of_truth(msg: object, k: int) -> float:
        lat, lon = msg.lat / 1e7, msg.lon / 1e7  # type: ignore[attr-defined]
        _north, e, _ = pymap3d.geodetic2ned(lat, lon, alt0, lat0, lon0, alt0)
        return float(e - g.world.fleet.pos_ned_m[k, 1])

    assert east_of_truth(g.latest[(1, "GPS_RAW_INT")], 0) == pytest.approx(5.0, abs=0.05)
    assert east_of_truth(g.latest[(1, "GLOBAL_POSITION_INT")], 0) == pytest.approx(0.0, abs=0.05)
    assert east_of_truth(g.latest[(2, "GPS_RAW_INT")], 1) == pytest.approx(0.0, abs=0.05)


@pytest.mark.parametrize(("noise", "fix_type", "h_acc_mm"), [
    (None, mavlink.GPS_FIX_TYPE_3D_FIX, 0),
    (PX4_SIH, mavlink.GPS_FIX_TYPE_3D_FIX, PX4_SIH.reported_h_acc_mm()),
    (PRESETS["rtk"], mavlink.GPS_FIX_TYPE_RTK_FIXED, 20),
])
def test_gps_raw_int_reports_the_noise_models_accuracy(
        noise: EstimatorNoise | None, fix_type: int, h_acc_mm: int) -> None:
    """h_acc (mm) is the model's error per axis (0 without noise: the estimate is the truth),
    beside PX4-like HDOP/VDOP and the other accuracies; the RTK preset reports RTK fixed."""
    g = make([[0.0, 0.0]], noise)
    g.run(3.0)
    gps = g.latest[(1, "GPS_RAW_INT")]
    assert (gps.fix_type, gps.h_acc) == (fix_type, h_acc_mm)
    assert (gps.eph, gps.epv, gps.v_acc, gps.vel_acc) == (70, 100, 500, 50)
