"""The multirotor model of the paper, vectorised over N vehicles and stepped with a fixed dt.

Frames: the world frame is NED (x north, y east, z down, metres); body axes are x forward,
y right, z down, and thrust acts along -z body. Attitude is ZYX Euler (roll phi, pitch theta,
yaw psi), rates are body rates (p, q, r).

`step_numpy` states the model as numpy column operations; `step` and `advance` run the same
arithmetic compiled by numba (vehicle_sim/dynamics/kernel.py) when it is installed.

Each step holds the controls constant over dt (zero-order hold, as a flight controller does):
1. velocity loop, eq. 16: u = Kv (v_cmd - v), saturated at u_max (horizontal);
2. altitude hold (project design): climb rate from the altitude error, vertical acceleration
   from the climb-rate error, both limited;
3. attitude and thrust command, eq. 2-8, for the vehicle's current yaw (any yaw);
4. attitude PID, eq. 19-20 (derivative on the error, as written), plus a yaw PD;
5. rigid-body rotation, eq. 9, and ZYX Euler kinematics;
6. translation: gravity plus the tilted thrust vector.
The integrator is semi-implicit (symplectic) Euler: rates, then angles from the new rates,
then velocity from the new attitude, then position from the new velocity. Its accuracy at the
default 200 Hz is checked against a 10x finer step in the tests.

Latched vehicles (`latch`) form a rigid group: they share one translational velocity, driven
by the mean of their members' accelerations (combined thrust over combined mass of equal
vehicles), so their relative positions stay frozen. Each member keeps its own attitude.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from vehicle_sim.dynamics import kernel
from vehicle_sim.dynamics.params import VehicleParams

FloatArray = NDArray[np.float64]
GRAVITY_M_S2 = 9.81
_NEXT = np.array([1, 2, 0])  # (q, r, p): with _NEXT2, the index pairs of w x Iw for diagonal I
_NEXT2 = np.array([2, 0, 1])


def rotation_body_to_ned(att_rad: FloatArray) -> FloatArray:
    """R_B^I of eq. 3 for (N, 3) Euler angles: an (N, 3, 3) array."""
    phi, theta, psi = att_rad[:, 0], att_rad[:, 1], att_rad[:, 2]
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    sp, cp = np.sin(psi), np.cos(psi)
    r = np.empty((att_rad.shape[0], 3, 3))
    r[:, 0, 0] = ct * cp
    r[:, 0, 1] = sf * st * cp - cf * sp
    r[:, 0, 2] = cf * st * cp + sf * sp
    r[:, 1, 0] = ct * sp
    r[:, 1, 1] = sf * st * sp + cf * cp
    r[:, 1, 2] = cf * st * sp - sf * cp
    r[:, 2, 0] = -st
    r[:, 2, 1] = sf * ct
    r[:, 2, 2] = cf * ct
    return r


def euler_rates(att_rad: FloatArray, rates_body_rad_s: FloatArray) -> FloatArray:
    """ZYX Euler kinematics: (phi_dot, theta_dot, psi_dot) from body rates (p, q, r)."""
    phi, theta = att_rad[:, 0], att_rad[:, 1]
    p, q, r = rates_body_rad_s[:, 0], rates_body_rad_s[:, 1], rates_body_rad_s[:, 2]
    sf, cf = np.sin(phi), np.cos(phi)
    qs_rc = q * sf + r * cf
    out = np.empty_like(att_rad)
    out[:, 0] = p + qs_rc * np.tan(theta)
    out[:, 1] = q * cf - r * sf
    out[:, 2] = qs_rc / np.cos(theta)
    return out


def attitude_thrust_command(
    force_ned_n: FloatArray, yaw_rad: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Solve eq. 2-3 for (phi_cmd, theta_cmd, T) that produce the wanted force, at any yaw.

    T = -||F|| (eq. 2's thrust is along -z body). phi_cmd is eq. 7. For theta_cmd, eq. 8
    divides by cos(psi) and is singular at psi = +-90 deg; the same solution, written as
    theta = atan2(-(Fx cos psi + Fy sin psi), -Fz), holds at every yaw (the tests check it
    equals eq. 8 where eq. 8 is defined).
    """
    fx, fy, fz = force_ned_n[:, 0], force_ned_n[:, 1], force_ned_n[:, 2]
    thrust = -np.sqrt(fx * fx + fy * fy + fz * fz)
    sp, cp = np.sin(yaw_rad), np.cos(yaw_rad)
    safe_t = np.minimum(thrust, -1e-12)  # a zero force has no direction: level attitude
    phi = np.arcsin(np.minimum(np.maximum((fx * sp - fy * cp) / safe_t, -1.0), 1.0))
    theta = np.arctan2(-(fx * cp + fy * sp), -fz)
    return phi, theta, thrust


@dataclass
class FleetCommand:
    """What each vehicle's outer loops are asked to do, held over a step. Shapes (N, ...).

    vel_ne_cmd_m_s: horizontal velocity command (north, east), m/s (eq. 16's v_cmd).
    down_cmd_m: altitude hold target as NED down (z = -altitude); NaN = no position hold.
    vel_d_cmd_m_s: climb-rate feed-forward, NED down positive, m/s.
    yaw_cmd_rad: yaw to hold.
    motors_on: armed and spinning; a vehicle with motors off produces no thrust or torque.
    """

    vel_ne_cmd_m_s: FloatArray
    down_cmd_m: FloatArray
    vel_d_cmd_m_s: FloatArray
    yaw_cmd_rad: FloatArray
    motors_on: NDArray[np.bool_]
    #: (N, 3) attitude references for the attitude loop (eq. 19-20): roll, pitch (rad) and
    #: thrust (N; NaN: the altitude loop's vertical force over cos(roll) cos(pitch)); a NaN
    #: roll: none, the velocity loop's (eq. 2-8). None: none for any vehicle.
    att_ref: FloatArray | None = None

    @classmethod
    def hold(cls, n: int, down_m: FloatArray, yaw_rad: FloatArray | None = None) -> FleetCommand:
        """Zero horizontal velocity at the given NED down positions, motors on."""
        return cls(
            vel_ne_cmd_m_s=np.zeros((n, 2)),
            down_cmd_m=np.asarray(down_m, dtype=np.float64).copy(),
            vel_d_cmd_m_s=np.zeros(n),
            yaw_cmd_rad=np.zeros(n) if yaw_rad is None else np.asarray(yaw_rad, float).copy(),
            motors_on=np.ones(n, dtype=bool),
        )


@dataclass
class QuadrotorFleet:
    """State of N vehicles in one world, and the step that advances them by dt."""

    params: VehicleParams
    pos_ned_m: FloatArray
    vel_ned_m_s: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    att_rad: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    rates_body_rad_s: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    ground_down_m: float = 0.0

    def __post_init__(self) -> None:
        self.pos_ned_m = np.array(self.pos_ned_m, dtype=np.float64).reshape(-1, 3)
        n = self.pos_ned_m.shape[0]
        for name in ("vel_ned_m_s", "att_rad", "rates_body_rad_s"):
            arr = np.asarray(getattr(self, name), dtype=np.float64)
            setattr(self, name, np.zeros((n, 3)) if arr.size == 0 else arr.reshape(n, 3).copy())
        p = self.params
        self.inertia = np.array([p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2])
        ix, iy, iz = self.inertia
        self._gyro_coeff = np.array([iz - iy, ix - iz, iy - ix])  # (w x Iw) = coeff * w1 * w2
        self.kp_att = np.array([p.kp_roll, p.kp_pitch, p.kp_yaw])
        self.ki_att = np.array([p.ki_roll, p.ki_pitch, 0.0])
        self.kd_att = np.array([p.kd_roll, p.kd_pitch, p.kd_yaw])
        self.att_err_int = np.zeros((n, 3))
        self.att_err_prev = np.zeros((n, 3))  # the controller starts from a zero error
        self.thrust_n = np.zeros(n)  # last step's thrust magnitude, N (>= 0)
        self.accel_cmd_ne_m_s2 = np.zeros((n, 2))  # last step's eq. 16 output u
        #: Wind (north, east, m/s) and each vehicle's linear drag (1/s) in it: 0 (the paper's
        #: model, no air) unless a wind is set (`set_wind`).
        self.wind_ne_m_s = np.zeros((n, 2))
        self.drag_1_s = np.zeros(n)
        self.group = np.arange(n)  # rigid group (latch) of each vehicle
        self._latched = False
        self._group_average: FloatArray | None = None  # (N, N) averaging matrix, cached
        self.time_s = 0.0
        self.steps = 0
        self._kernel_gains = np.array([
            p.mass_kg, p.gravity_m_s2, p.kv_1_s, p.u_max_m_s2, p.kp_alt_1_s, p.kv_alt_1_s,
            p.max_climb_rate_m_s, p.max_vertical_accel_m_s2,
            p.max_thrust_to_weight * p.mass_kg * p.gravity_m_s2, self.ground_down_m,
            p.kp_roll, p.kp_pitch, p.kp_yaw, p.ki_roll, p.ki_pitch, p.kd_roll, p.kd_pitch,
            p.kd_yaw, p.ixx_kg_m2, p.iyy_kg_m2, p.izz_kg_m2,
        ])

    def set_wind(self, row: int, wind_ne_m_s: tuple[float, float], drag_1_s: float) -> None:
        """The wind one vehicle flies in (north, east, m/s; (0, 0): calm, no drag)."""
        calm = wind_ne_m_s[0] == 0.0 and wind_ne_m_s[1] == 0.0
        self.wind_ne_m_s[row] = wind_ne_m_s
        self.drag_1_s[row] = 0.0 if calm else drag_1_s

    @property
    def count(self) -> int:
        return int(self.pos_ned_m.shape[0])

    @property
    def on_ground(self) -> NDArray[np.bool_]:
        result: NDArray[np.bool_] = self.pos_ned_m[:, 2] >= self.ground_down_m - 1e-6
        return result

    # --- latches ------------------------------------------------------------------------------
    def latch(self, a: int, b: int) -> None:
        """Join the rigid groups of vehicles a and b; the joined group keeps its momentum."""
        ga, gb = self.group[a], self.group[b]
        if ga == gb:
            return
        self.group[self.group == gb] = ga
        self._latched = True
        self._group_average = None
        members = self.group == ga
        self.vel_ned_m_s[members] = self.vel_ned_m_s[members].mean(axis=0)

    def release(self, a: int) -> None:
        """Detach vehicle a from its rigid group (it keeps its current velocity)."""
        if np.count_nonzero(self.group == self.group[a]) > 1:
            free = sorted(set(range(self.count)) - {int(x) for x in self.group})
            self.group[a] = free[0]
            self._latched = bool(np.unique(self.group).size < self.count)
            self._group_average = None

    def _group_mean(self, values: FloatArray) -> FloatArray:
        """Mean of (N, 3) values over each vehicle's rigid group, broadcast back to (N, 3)."""
        if self._group_average is None:
            same = self.group[:, None] == self.group[None, :]
            self._group_average = same / same.sum(axis=1, keepdims=True)
        result: FloatArray = self._group_average @ values
        return result

    # --- the step ----------------------------------------------------------------------------
    def step(self, cmd: FleetCommand, dt_s: float | None = None) -> None:
        """Advance every vehicle by one step of dt (default: the parameters' physics step)."""
        self.advance(cmd, 1, dt_s)

    def advance(self, cmd: FleetCommand, n_steps: int, dt_s: float | None = None) -> None:
        """Advance every vehicle n_steps times with the command held, the compiled kernel's
        way when numba is there (one call for all the steps), else step_numpy's."""
        dt = self.params.dt_s if dt_s is None else float(dt_s)
        if not kernel.AVAILABLE:
            for _ in range(n_steps):
                self.step_numpy(cmd, dt)
            return
        as_f64 = np.ascontiguousarray
        kernel.step_fleet(
            self.pos_ned_m, self.vel_ned_m_s, self.att_rad, self.rates_body_rad_s,
            self.att_err_int, self.att_err_prev, self.group, self._latched,
            as_f64(cmd.vel_ne_cmd_m_s, dtype=np.float64), as_f64(cmd.down_cmd_m, np.float64),
            as_f64(cmd.vel_d_cmd_m_s, np.float64), as_f64(cmd.yaw_cmd_rad, np.float64),
            as_f64(cmd.motors_on, np.bool_), self._att_ref(cmd), self._kernel_gains, dt,
            int(n_steps),
            self.thrust_n, self.accel_cmd_ne_m_s2, self.wind_ne_m_s, self.drag_1_s,
        )
        self.steps += int(n_steps)
        self.time_s = self.steps * dt

    def _att_ref(self, cmd: FleetCommand) -> FloatArray:
        if cmd.att_ref is None:
            return np.full((self.count, 3), np.nan)
        return np.ascontiguousarray(cmd.att_ref, dtype=np.float64)

    def step_numpy(self, cmd: FleetCommand, dt_s: float | None = None) -> None:
        """One step as whole-column numpy operations: the readable statement of the model.

        About 150 numpy calls whatever N is, so a small fleet pays numpy's per-call overhead
        (~150 us a step for 16 vehicles); `advance` runs the same arithmetic compiled.
        """
        p = self.params
        dt = p.dt_s if dt_s is None else float(dt_s)
        m, g = p.mass_kg, p.gravity_m_s2
        vel, pos, att, rates = self.vel_ned_m_s, self.pos_ned_m, self.att_rad, self.rates_body_rad_s
        on = np.asarray(cmd.motors_on, dtype=np.float64)
        on_col = on[:, None]

        # 1. Velocity loop, eq. 16: u = Kv (v_cmd - v), saturated at u_max.
        u = cmd.vel_ne_cmd_m_s - vel[:, :2]
        u *= p.kv_1_s
        u *= (p.u_max_m_s2 / np.maximum(np.hypot(u[:, 0], u[:, 1]), p.u_max_m_s2))[:, None]
        self.accel_cmd_ne_m_s2[:] = u

        # 2. Altitude hold: climb rate from the altitude error, then vertical acceleration.
        alt_err = cmd.down_cmd_m - pos[:, 2]
        alt_err[np.isnan(alt_err)] = 0.0
        vmax, amax = p.max_climb_rate_m_s, p.max_vertical_accel_m_s2
        vd_target = np.minimum(np.maximum(p.kp_alt_1_s * alt_err, -vmax), vmax)
        vd_target += cmd.vel_d_cmd_m_s
        a_d = np.minimum(np.maximum(p.kv_alt_1_s * (vd_target - vel[:, 2]), -amax), amax)

        # 3. Attitude and thrust command, eq. 2-8, with F = m (a - g) in NED, at the current
        #    yaw: the algebra of attitude_thrust_command, inlined because this is the hot loop.
        #    F_z < 0 always (the vertical acceleration limit is below g), so T < 0.
        fx, fy = m * u[:, 0], m * u[:, 1]
        fz = m * (a_d - g)
        thrust = -np.sqrt(fx * fx + fy * fy + fz * fz)
        sp, cp = np.sin(att[:, 2]), np.cos(att[:, 2])
        err = np.empty_like(att)
        err[:, 0] = np.arcsin((fx * sp - fy * cp) / thrust)
        err[:, 1] = np.arctan2(-(fx * cp + fy * sp), -fz)
        if cmd.att_ref is not None:
            ref = np.isfinite(cmd.att_ref[:, 0])
            if ref.any():
                r = cmd.att_ref[ref]
                err[ref, 0], err[ref, 1] = r[:, 0], r[:, 1]
                hold = -fz[ref] / np.maximum(np.cos(r[:, 0]) * np.cos(r[:, 1]), 0.2)
                thrust[ref] = -np.where(np.isnan(r[:, 2]), hold, r[:, 2])
        thrust = np.maximum(thrust, -p.max_thrust_to_weight * m * g) * on

        # 4. Attitude PID (eq. 19-20, derivative on the error as written) and yaw PD.
        err[:, 2] = cmd.yaw_cmd_rad
        err -= att
        err[:, 2] = (err[:, 2] + np.pi) % (2.0 * np.pi) - np.pi
        err_int = self.att_err_int
        err_int += err * dt
        err_int *= on_col
        torque = self.kp_att * err
        torque += self.ki_att * err_int
        torque += (self.kd_att / dt) * (err - self.att_err_prev)
        torque *= on_col
        self.att_err_prev = err * on_col

        # 5. Rotation, eq. 9 (I diagonal, so w x Iw written out), then ZYX Euler kinematics
        #    from the new rates.
        torque -= self._gyro_coeff * rates[:, _NEXT] * rates[:, _NEXT2]
        rates += torque * (dt / self.inertia)
        pr, qr, rr = rates[:, 0], rates[:, 1], rates[:, 2]
        s_att, c_att = np.sin(att), np.cos(att)
        sf, cf, ct = s_att[:, 0], c_att[:, 0], c_att[:, 1]
        qs_rc = qr * sf + rr * cf
        att[:, 0] += (pr + qs_rc * (s_att[:, 1] / ct)) * dt
        att[:, 1] += (qr * cf - rr * sf) * dt
        att[:, 2] += (qs_rc / ct) * dt

        # 6. Translation: gravity plus thrust along -z body (third column of eq. 3's R_B^I).
        s_att, c_att = np.sin(att), np.cos(att)
        sf, cf = s_att[:, 0], c_att[:, 0]
        st, ct = s_att[:, 1], c_att[:, 1]
        sp, cp = s_att[:, 2], c_att[:, 2]
        t_over_m = thrust / m
        cf_st = cf * st
        acc = np.empty_like(vel)
        acc[:, 0] = cf_st * cp + sf * sp
        acc[:, 1] = cf_st * sp - sf * cp
        acc[:, 2] = cf * ct
        acc *= t_over_m[:, None]
        acc[:, 2] += g
        windy = self.drag_1_s > 0.0
        if windy.any():  # wind: linear drag against the air's velocity
            acc[windy, :2] += self.drag_1_s[windy, None] * (
                self.wind_ne_m_s[windy] - vel[windy, :2])
        if self._latched:
            acc = self._group_mean(acc)
        acc *= dt
        vel += acc
        pos += vel * dt

        # Ground contact: a vehicle at or below the ground rests on it (no bounce, no slide).
        grounded = pos[:, 2] >= self.ground_down_m
        if grounded.any():
            pos[grounded, 2] = self.ground_down_m
            vel[grounded] = 0.0
            resting = grounded & (on == 0.0)
            att[resting, :2] = 0.0
            rates[resting] = 0.0

        self.thrust_n[:] = -thrust
        self.steps += 1
        self.time_s = self.steps * dt
