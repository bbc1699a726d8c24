"""The vehicle model: eq. 2-9, 16, 19-20 and Table 1, plus the project's altitude hold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from vehicle_sim.dynamics import (
    FleetCommand,
    QuadrotorFleet,
    VehicleParams,
    attitude_thrust_command,
    kernel,
    rotation_body_to_ned,
)

P = VehicleParams()


def hovering_fleet(n: int, params: VehicleParams = P, alt_m: float = 10.0) -> QuadrotorFleet:
    pos = np.column_stack([np.arange(n) * 10.0, np.zeros(n), np.full(n, -alt_m)])
    return QuadrotorFleet(params, pos)


def run(fleet: QuadrotorFleet, cmd: FleetCommand, seconds: float) -> list[np.ndarray]:
    steps = round(seconds * fleet.params.physics_rate_hz)
    history = []
    for _ in range(steps):
        fleet.step(cmd)
        history.append(fleet.vel_ned_m_s.copy())
    return history


def test_table1_defaults() -> None:
    assert (P.mass_kg, P.gravity_m_s2, P.kv_1_s, P.u_max_m_s2) == (1.3, 9.81, 10.0, 1.7)
    assert (P.ixx_kg_m2, P.iyy_kg_m2, P.izz_kg_m2) == (8.1e-3, 8.1e-3, 14.2e-3)
    assert (P.kp_roll, P.ki_roll, P.kd_roll) == (0.1, 0.0, 0.1)
    assert (P.kp_pitch, P.ki_pitch, P.kd_pitch) == (0.1, 0.0, 0.1)


def test_hover_needs_thrust_m_g_and_holds_altitude() -> None:
    fleet = hovering_fleet(3)
    cmd = FleetCommand.hold(3, fleet.pos_ned_m[:, 2])
    run(fleet, cmd, 5.0)
    assert fleet.thrust_n == pytest.approx(np.full(3, P.mass_kg * P.gravity_m_s2), rel=1e-6)
    assert fleet.pos_ned_m[:, 2] == pytest.approx(np.full(3, -10.0), abs=1e-6)
    assert np.abs(fleet.att_rad[:, :2]).max() < 1e-9


def test_unsaturated_velocity_step_tracks_with_the_loop_time_constant() -> None:
    """Eq. 18 predicts a first-order response with tau = 1/Kv = 0.1 s. Through the paper's
    attitude PID the measured 63 % time is 0.14 s (docs/vehicle-model.md); we hold it to
    within +-0.06 s of tau and the final value to 1 %."""
    fleet = hovering_fleet(1)
    cmd = FleetCommand.hold(1, fleet.pos_ned_m[:, 2])
    run(fleet, cmd, 1.0)
    step_m_s = 0.1  # Kv * 0.1 = 1 m/s^2 < u_max: unsaturated
    cmd.vel_ne_cmd_m_s[0] = [step_m_s, 0.0]
    v = np.array([h[0, 0] for h in run(fleet, cmd, 3.0)])
    t = np.arange(1, v.size + 1) / P.physics_rate_hz
    t63 = t[np.argmax(v >= (1 - math.exp(-1)) * step_m_s)]
    assert abs(t63 - 1.0 / P.kv_1_s) <= 0.06
    assert v[-1] == pytest.approx(step_m_s, rel=0.01)
    assert np.all(np.abs(fleet.accel_cmd_ne_m_s2) <= P.u_max_m_s2 + 1e-12)


def test_acceleration_command_never_exceeds_u_max() -> None:
    rng = np.random.default_rng(5)
    n = 8
    fleet = hovering_fleet(n)
    cmd = FleetCommand.hold(n, fleet.pos_ned_m[:, 2])
    for _ in range(60):
        cmd.vel_ne_cmd_m_s = rng.normal(0, 8.0, (n, 2))
        for _ in range(10):
            fleet.step(cmd)
            norms = np.hypot(*fleet.accel_cmd_ne_m_s2.T)
            assert norms.max() <= P.u_max_m_s2 * (1 + 1e-12)
    assert norms.max() == pytest.approx(P.u_max_m_s2)  # it does saturate under big commands


def test_saturated_step_accelerates_at_u_max() -> None:
    """A 5 m/s step saturates eq. 16: the acceleration asked is u_max, and the vehicle gains it
    as its roll follows the roll it is asked. The roll loop, I phi'' = Kp e + Kd e', is
    phi/phi_cmd = (Kd s + Kp)/(I s^2 + Kd s + Kp) (docs/vehicle-model.md): its slow pole p1
    (-1.10 rad/s) sits by its zero (-Kp/Kd = -1), so the step in phi_cmd is followed with a
    slowly decaying overshoot A e^(p1 t), A = (Kd p1 + Kp) / (I p1 (p1 - p2)) = 0.108 (the fast
    pole's term is gone within 0.4 s). The acceleration g tan(phi) is then u_max (1 + A
    e^(p1 t)): the mean over [t0, t1] is predicted to 0.05 % (what is left is the tan's
    curvature at u_max/g, second order), and we hold it to 0.5 %."""
    fleet = hovering_fleet(1)
    cmd = FleetCommand.hold(1, fleet.pos_ned_m[:, 2])
    cmd.vel_ne_cmd_m_s[0] = [0.0, 5.0]
    v_east = np.array([h[0, 1] for h in run(fleet, cmd, 2.5)])
    assert fleet.accel_cmd_ne_m_s2[0] == pytest.approx([0.0, P.u_max_m_s2])  # saturated
    inertia, kp, kd = P.ixx_kg_m2, P.kp_roll, P.kd_roll
    p1, p2 = sorted(np.roots([inertia, kd, kp]).real, reverse=True)
    overshoot = (kd * p1 + kp) / (inertia * p1 * (p1 - p2))
    assert overshoot == pytest.approx(0.108, abs=0.001)
    t0, t1 = 1.0, 2.5

    def v_at(t_s: float) -> float:  # run() records the velocity after each physics step
        return float(v_east[round(t_s * P.physics_rate_hz) - 1])

    mean_accel = (v_at(t1) - v_at(t0)) / (t1 - t0)
    predicted = P.u_max_m_s2 * (
        1 + overshoot / p1 * (math.exp(p1 * t1) - math.exp(p1 * t0)) / (t1 - t0))
    assert mean_accel == pytest.approx(predicted, rel=0.005)
    assert mean_accel == pytest.approx(P.u_max_m_s2, rel=0.03)  # u_max, once the roll settles


@pytest.mark.parametrize("yaw_deg", [0.0, 30.0, 89.9, 90.0, 135.0, -90.0, 180.0])
def test_attitude_and_thrust_command_reproduce_the_acceleration(yaw_deg: float) -> None:
    rng = np.random.default_rng(int(yaw_deg * 10) % 1000)
    n = 50
    accel = np.column_stack([rng.uniform(-3, 3, (n, 2)), rng.uniform(-3, 3, n)])
    force = P.mass_kg * (accel - np.array([0.0, 0.0, P.gravity_m_s2]))
    yaw = np.full(n, math.radians(yaw_deg))
    phi, theta, thrust = attitude_thrust_command(force, yaw)
    r = rotation_body_to_ned(np.column_stack([phi, theta, yaw]))
    produced = r @ np.array([0.0, 0.0, 1.0]) * thrust[:, None] / P.mass_kg
    produced[:, 2] += P.gravity_m_s2
    np.testing.assert_allclose(produced, accel, atol=1e-9)
    assert np.all(thrust < 0)  # thrust points up, along -z body


def test_theta_command_equals_eq8_where_eq8_is_defined() -> None:
    rng = np.random.default_rng(8)
    force = np.column_stack([rng.uniform(-3, 3, (40, 2)), rng.uniform(-15, -10, 40)])
    yaw = rng.uniform(-1.4, 1.4, 40)  # cos(yaw) well away from 0
    phi, theta, thrust = attitude_thrust_command(force, yaw)
    fx_t, fy_t = force[:, 0] / thrust, force[:, 1] / thrust
    s_phi = fx_t * np.sin(yaw) - fy_t * np.cos(yaw)  # eq. 7
    eq8 = np.arcsin((fx_t - s_phi * np.sin(yaw)) / (np.cos(np.arcsin(s_phi)) * np.cos(yaw)))
    np.testing.assert_allclose(phi, np.arcsin(s_phi), atol=1e-12)
    np.testing.assert_allclose(theta, eq8, atol=1e-9)


def test_rotation_matrix_is_orthonormal() -> None:
    rng = np.random.default_rng(9)
    r = rotation_body_to_ned(rng.uniform(-1, 1, (20, 3)))
    np.testing.assert_allclose(r @ r.transpose(0, 2, 1), np.broadcast_to(np.eye(3), r.shape),
                               atol=1e-12)


def test_yaw_hold_flies_velocity_in_the_world_frame_at_any_heading() -> None:
    fleet = hovering_fleet(2)
    fleet.att_rad[1, 2] = math.radians(120.0)
    cmd = FleetCommand.hold(2, fleet.pos_ned_m[:, 2], yaw_rad=fleet.att_rad[:, 2])
    cmd.vel_ne_cmd_m_s[:] = [0.5, -0.5]
    run(fleet, cmd, 6.0)
    np.testing.assert_allclose(fleet.vel_ned_m_s[:, :2], [[0.5, -0.5], [0.5, -0.5]], atol=5e-3)
    assert fleet.att_rad[1, 2] == pytest.approx(math.radians(120.0), abs=1e-3)


def test_integrator_at_the_default_rate_matches_a_ten_times_finer_step() -> None:
    coarse = hovering_fleet(1)
    fine = hovering_fleet(1, VehicleParams(physics_rate_hz=2000.0))
    for fleet in (coarse, fine):
        cmd = FleetCommand.hold(1, fleet.pos_ned_m[:, 2])
        cmd.vel_ne_cmd_m_s[0] = [2.0, 1.0]
        run(fleet, cmd, 4.0)
        cmd.vel_ne_cmd_m_s[0] = [0.0, 0.0]
        run(fleet, cmd, 4.0)
    # 8 s of manoeuvre, about 9 m flown: the 200 Hz run stays within 2 cm and 1 cm/s.
    np.testing.assert_allclose(coarse.pos_ned_m, fine.pos_ned_m, atol=0.02)
    np.testing.assert_allclose(coarse.vel_ned_m_s, fine.vel_ned_m_s, atol=0.01)


def test_altitude_hold_climbs_to_a_new_altitude_at_the_climb_limit() -> None:
    fleet = hovering_fleet(1)
    cmd = FleetCommand.hold(1, np.array([-20.0]))
    hist = run(fleet, cmd, 12.0)
    climb = -np.array([h[0, 2] for h in hist])
    assert climb.max() <= P.max_climb_rate_m_s + 0.05
    assert fleet.pos_ned_m[0, 2] == pytest.approx(-20.0, abs=0.05)


def test_motors_off_falls_and_rests_on_the_ground() -> None:
    fleet = hovering_fleet(1, alt_m=2.0)
    cmd = FleetCommand.hold(1, fleet.pos_ned_m[:, 2])
    cmd.motors_on[:] = False
    run(fleet, cmd, 2.0)
    assert fleet.on_ground.all()
    assert fleet.pos_ned_m[0, 2] == 0.0 and np.all(fleet.vel_ned_m_s == 0.0)
    assert fleet.thrust_n[0] == 0.0


def test_latched_vehicles_move_as_one_rigid_body() -> None:
    fleet = hovering_fleet(3)
    fleet.pos_ned_m[1, :2] = [0.04, 0.0]  # vehicle 1 right next to vehicle 0
    cmd = FleetCommand.hold(3, fleet.pos_ned_m[:, 2])
    fleet.latch(0, 1)
    offset = fleet.pos_ned_m[1] - fleet.pos_ned_m[0]
    # The two fly opposite commands: the body follows their mean (zero) and stays rigid.
    cmd.vel_ne_cmd_m_s[0] = [1.0, 0.0]
    cmd.vel_ne_cmd_m_s[1] = [-1.0, 0.0]
    cmd.vel_ne_cmd_m_s[2] = [1.0, 0.0]
    run(fleet, cmd, 3.0)
    np.testing.assert_allclose(fleet.pos_ned_m[1] - fleet.pos_ned_m[0], offset, atol=1e-12)
    assert abs(fleet.vel_ned_m_s[0, 0]) < 0.05  # opposed thrusts cancel
    assert fleet.vel_ned_m_s[2, 0] > 0.9  # the free vehicle is unaffected
    # Both fly the same command: the body moves at it.
    cmd.vel_ne_cmd_m_s[:2] = [0.0, 0.8]
    run(fleet, cmd, 5.0)
    np.testing.assert_allclose(fleet.vel_ned_m_s[:2, 1], [0.8, 0.8], atol=0.01)
    np.testing.assert_allclose(fleet.pos_ned_m[1] - fleet.pos_ned_m[0], offset, atol=1e-12)
    fleet.release(1)
    cmd.vel_ne_cmd_m_s[1] = [0.0, -0.8]
    run(fleet, cmd, 3.0)
    assert fleet.pos_ned_m[1, 1] < fleet.pos_ned_m[0, 1]  # free again: they separate


@pytest.mark.parametrize(
    ("field", "value"), [("mass_kg", 0.0), ("kv_1_s", -1.0), ("u_max_m_s2", float("nan")),
                         ("max_thrust_to_weight", 1.0)]
)
def test_vehicle_params_validate_themselves(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        VehicleParams(**{field: value})


def test_compiled_kernel_equals_the_numpy_model() -> None:
    """The numba kernel (step/advance) and step_numpy are the same arithmetic."""
    if not kernel.AVAILABLE:
        pytest.skip("numba is not installed: the fleet runs the numpy step")
    rng = np.random.default_rng(21)
    n = 7
    start = np.column_stack([rng.uniform(0, 30, (n, 2)), rng.uniform(-12, -0.5, n)])
    start[6, 2] = 0.0  # one vehicle starts on the ground
    a, b = QuadrotorFleet(P, start.copy()), QuadrotorFleet(P, start.copy())
    for fleet in (a, b):
        fleet.att_rad[:, 2] = np.linspace(-3, 3, n)
    cmd = FleetCommand.hold(n, start[:, 2] - 2.0, yaw_rad=rng.uniform(-3, 3, n))
    for k in range(40):
        cmd.vel_ne_cmd_m_s = rng.normal(0, 3, (n, 2))
        cmd.down_cmd_m = np.where(rng.random(n) < 0.2, np.nan, rng.uniform(-15, 0, n))
        cmd.vel_d_cmd_m_s = rng.normal(0, 0.5, n)
        cmd.motors_on = rng.random(n) > 0.1
        if k == 10:
            for fleet in (a, b):
                fleet.latch(0, 1)
                fleet.latch(2, 1)
        if k == 30:
            for fleet in (a, b):
                fleet.release(2)
        a.advance(cmd, 25)
        for _ in range(25):
            b.step_numpy(cmd)
    for name in ("pos_ned_m", "vel_ned_m_s", "att_rad", "rates_body_rad_s", "thrust_n"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-9,
                                   err_msg=name)
    assert a.time_s == pytest.approx(b.time_s)


def test_an_attitude_reference_is_flown_past_the_velocity_loops_tilt() -> None:
    """SET_ATTITUDE_TARGET's path: a 30 degree roll reference (thrust from the altitude loop)
    is flown at 30 degrees, beyond the ~10 degrees the velocity loop's u_max allows; a NaN
    roll leaves a vehicle on the velocity loop; numba and numpy agree on it."""
    n = 2
    fleets = [hovering_fleet(n), hovering_fleet(n)]
    cmd = FleetCommand.hold(n, np.full(n, -10.0))
    cmd.att_ref = np.array([[math.radians(30.0), 0.0, math.nan],
                            [math.nan, math.nan, math.nan]])
    fleets[0].advance(cmd, 600)
    for _ in range(600):
        fleets[1].step_numpy(cmd)
    for fleet in fleets:
        assert math.degrees(fleet.att_rad[0, 0]) == pytest.approx(30.0, abs=1.5)
        assert abs(math.degrees(fleet.att_rad[1, 0])) < 0.5  # no reference: level hover
        assert abs(fleet.pos_ned_m[0, 2] + 10.0) < 0.5  # the altitude loop holds 10 m
    np.testing.assert_allclose(fleets[0].att_rad, fleets[1].att_rad, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("way", ["compiled", "numpy"])
@pytest.mark.parametrize("wind_m_s", [1.5, 5.0])
def test_a_hovering_vehicle_in_wind_drifts_as_the_p_loop_and_u_max_allow(
        way: str, wind_m_s: float) -> None:
    """Linear drag D against the air. Held (D w within u_max): Kv (0 - v) + D (w - v) = 0, so
    a vehicle told to hover drifts downwind at D w / (Kv + D) (the paper's P velocity loop;
    PX4's integrator would hold it). Beyond u_max (Table 1's 1.7 m/s2: above ~2.2 m/s of
    wind) its tilt cannot hold: u_max = D (w - v), it drifts at w - u_max / D. Its calm
    neighbour does not move."""
    if way == "compiled" and not kernel.AVAILABLE:
        pytest.skip("numba is not installed")
    fleet = hovering_fleet(2)
    drag = 1.0 / P.mass_kg
    fleet.set_wind(0, (0.0, wind_m_s), drag)  # blowing towards the east
    fleet.set_wind(1, (0.0, 0.0), drag)  # calm: no drag at all
    cmd = FleetCommand.hold(2, fleet.pos_ned_m[:, 2])
    for _ in range(round(15.0 * P.physics_rate_hz)):
        if way == "compiled":
            fleet.advance(cmd, 1)
        else:
            fleet.step_numpy(cmd)
    held = drag * wind_m_s / (P.kv_1_s + drag)
    steady = held if P.kv_1_s * held <= P.u_max_m_s2 else wind_m_s - P.u_max_m_s2 / drag
    assert (wind_m_s > 2.2) == (steady != held)
    assert fleet.vel_ned_m_s[0, 1] == pytest.approx(steady, rel=0.03)
    assert abs(fleet.vel_ned_m_s[0, 0]) < 1e-3
    assert np.all(fleet.vel_ned_m_s[1] == 0.0) and fleet.drag_1_s[1] == 0.0


def test_without_wind_the_model_is_the_papers_bit_for_bit() -> None:
    a, b = hovering_fleet(3), hovering_fleet(3)
    b.set_wind(1, (0.0, 0.0), 0.77)  # calm: a no-op
    cmd = FleetCommand.hold(3, a.pos_ned_m[:, 2])
    cmd.vel_ne_cmd_m_s = np.array([[1.0, 0.0], [0.0, -2.0], [0.5, 0.5]])
    for fleet in (a, b):
        fleet.advance(cmd, 200)
    assert np.array_equal(a.pos_ned_m, b.pos_ned_m) and np.array_equal(a.vel_ned_m_s,
                                                                       b.vel_ned_m_s)
