"""The position and velocity controller: what the vehicle model is asked to do each tick.

It flies the navigator's state (navigation.py) with the personality's limits: a horizontal
position P loop with a square-root braking curve (braking at BRAKE_FRACTION of the velocity
loop's u_max) and speed limits, feeding the paper's velocity loop (eq. 16); altitude targets
ramped at the climb/descent limits, fed to the model's altitude hold. Velocity setpoints go
straight to eq. 16; acceleration setpoints become velocity commands v + a / Kv; attitude
targets (SET_ATTITUDE_TARGET) become the acceleration they mean (attitude.py). When a phase is
done (takeoff or return altitude reached, over home) `fly` returns the NavEvent; what follows is
the transition table's business.

Frames: world NED (about the fleet's home) throughout; setpoints are in the vehicle's local
frame (relative to its boot position) and are shifted by `boot` here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from vehicle_sim.autopilot.attitude import AttitudeFlight
from vehicle_sim.autopilot.navigation import Nav, NavEvent, NavState
from vehicle_sim.autopilot.orbit_flight import Orbit, orbit_step
from vehicle_sim.autopilot.setpoint import Setpoint
from vehicle_sim.autopilot.state import Control, VehicleState

#: Fraction of the velocity loop's saturation used to brake onto a position target.
BRAKE_FRACTION = 0.6
#: Vertical tolerance (m) of "takeoff altitude reached".
TAKEOFF_TOLERANCE_M = 0.1
#: Vertical tolerance (m) of "return altitude reached", horizontal one of "over home".
RTL_TOLERANCE_M = 0.5

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class FlightLimits:
    """A personality's speed limits and gains, read from its parameters (SI units)."""

    xy_m_s: float  # horizontal speed limit
    cruise_m_s: float  # horizontal speed flying home
    up_m_s: float  # climb speed limit
    down_m_s: float  # descent speed limit
    xy_gain: float  # horizontal position P gain (1/s)
    takeoff_up_m_s: float  # climb speed of a takeoff
    land_m_s: float  # descent speed of a landing ...
    land_high_m_s: float  # ... and above land_high_alt_m
    land_high_alt_m: float
    rtl_alt_m: float  # return altitude above home


class PositionController:
    """The outer loops of one vehicle, and the targets they hold."""

    def __init__(self, model_param: Callable[[str], float]) -> None:
        self.control = Control()
        self.hold_ne_m: tuple[float, float] | None = None
        self.hold_down_m: float | None = None
        self.down_sp_m: float | None = None  # the smoothed altitude target
        self.yaw_sp_rad = 0.0
        self.takeoff_down_m = 0.0
        #: The horizontal speed (m/s) of a hold target flown to (a mission item, a
        #: reposition); None: the speed limit.
        self.hold_speed_m_s: float | None = None
        self.orbit: Orbit | None = None  # the circle of PX4's Orbit (orbit.py)
        self.attitude = AttitudeFlight(model_param)  # SET_ATTITUDE_TARGET (attitude.py)
        self._model_param = model_param

    # --- targets ---------------------------------------------------------------------------
    def capture(self, s: VehicleState) -> None:
        """Hold here from now on: where the vehicle can stop, at its altitude and heading."""
        self.hold_ne_m = self.stopping_point(s)
        self.hold_down_m = s.pos_ned_m[2]
        self.down_sp_m = s.pos_ned_m[2]
        self.yaw_sp_rad = s.att_rad[2]
        self.hold_speed_m_s = None
        self.attitude.reset()

    def fly_to(self, ne_m: tuple[float, float], down_m: float, speed_m_s: float) -> None:
        """Hold a target elsewhere: fly there at that horizontal speed (at most the limit)."""
        self.hold_ne_m = ne_m
        self.hold_down_m = down_m
        self.hold_speed_m_s = speed_m_s

    def stopping_point(self, s: VehicleState) -> tuple[float, float]:
        """Where the vehicle can stop, braking at BRAKE_FRACTION of the velocity loop limit."""
        vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
        speed = math.hypot(vn, ve)
        if speed < 1e-3:
            return s.pos_ned_m[0], s.pos_ned_m[1]
        brake = BRAKE_FRACTION * self._model_param("u_max_m_s2")
        d = speed * speed / (2.0 * max(brake, 1e-3))
        return s.pos_ned_m[0] + vn / speed * d, s.pos_ned_m[1] + ve / speed * d

    def climb_asked(self, s: VehicleState) -> bool:
        """Whether the last command asks to go up (so a vehicle on the ground is no landing)."""
        c = self.control
        return c.vel_d_m_s < -0.05 or (
            not math.isnan(c.down_m) and c.down_m < s.pos_ned_m[2] - 0.05
        )

    # --- the step --------------------------------------------------------------------------
    def motors_off(self, s: VehicleState) -> None:
        c = self.control
        c.motors_on = False
        c.att_ref_rad = None
        c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
        c.down_m = math.nan
        c.vel_d_m_s = 0.0
        c.yaw_rad = s.att_rad[2]

    def fly(  # noqa: PLR0917 - the step's inputs
        self,
        state: NavState,
        dt: float,
        s: VehicleState,
        limits: FlightLimits,
        landed: bool,
        setpoint: Setpoint | None,
        boot: Vec3,
        home: Vec3,
    ) -> NavEvent | None:
        """One step of an armed vehicle in `state`; the event that ends its phase, if any."""
        self.control.motors_on = True
        self.control.att_ref_rad = None
        event: NavEvent | None = None
        if state in (NavState.TAKEOFF, NavState.MISSION_TAKEOFF):
            event = self._takeoff(dt, s, limits)
        elif state in (NavState.LAND, NavState.MISSION_LAND):
            self._land(s, limits, landed)
        elif state.nav is Nav.RTL:
            event = self._rtl(state, dt, s, limits, landed, home)
        elif state is NavState.OFFBOARD or (state is NavState.GUIDED and setpoint is not None):
            if setpoint is not None and setpoint.attitude is not None:
                self._attitude_target(dt, s, setpoint, landed)
            else:
                self.attitude.reset()
                self._setpoint(dt, s, limits, setpoint, boot, landed)
        elif state is NavState.ORBIT and self.orbit is not None and not landed:
            self._orbit(dt, s, limits, self.orbit)
        elif landed and not self._target_above(s):
            self._ground_idle(s)
        else:
            self._hold(dt, s, limits)
        self.control.yaw_rad = self.yaw_sp_rad
        return event

    # --- the loops -------------------------------------------------------------------------
    def _toward(self, s: VehicleState, target: tuple[float, float], vmax: float, gain: float,
                ff: tuple[float, float] = (0.0, 0.0)) -> None:
        """Horizontal position P loop with a square-root braking curve and a speed limit."""
        en, ee = target[0] - s.pos_ned_m[0], target[1] - s.pos_ned_m[1]
        d = math.hypot(en, ee)
        vn, ve = ff
        if d > 1e-6:
            brake = BRAKE_FRACTION * self._model_param("u_max_m_s2")
            v = min(gain * d, math.sqrt(2.0 * brake * d))
            vn += v * en / d
            ve += v * ee / d
        sp = math.hypot(vn, ve)
        if sp > vmax > 0:
            vn, ve = vn * vmax / sp, ve * vmax / sp
        c = self.control
        c.vel_ne_m_s[0], c.vel_ne_m_s[1] = vn, ve

    def _altitude_toward(self, s: VehicleState, goal_down_m: float, up_m_s: float,
                         down_m_s: float, dt: float) -> None:
        """Move the smoothed altitude target towards the goal at the climb/descent limits."""
        cur = self.down_sp_m if self.down_sp_m is not None else s.pos_ned_m[2]
        err = goal_down_m - cur
        step_up, step_dn = up_m_s * dt, down_m_s * dt
        rate = 0.0
        if err < -step_up:
            cur -= step_up
            rate = -up_m_s
        elif err > step_dn:
            cur += step_dn
            rate = down_m_s
        else:
            cur = goal_down_m
        self.down_sp_m = cur
        c = self.control
        c.down_m = cur
        c.vel_d_m_s = rate

    def _ground_idle(self, s: VehicleState) -> None:
        c = self.control
        c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
        c.down_m = math.nan
        c.vel_d_m_s = 0.5  # idle thrust: pressed onto the ground
        self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self.hold_down_m = s.pos_ned_m[2]
        self.down_sp_m = s.pos_ned_m[2]

    def _target_above(self, s: VehicleState) -> bool:
        """Whether the hold target is in the air above (a vehicle on the ground takes off)."""
        return self.hold_down_m is not None and self.hold_down_m < s.pos_ned_m[2] - 0.05

    def _hold(self, dt: float, s: VehicleState, lim: FlightLimits) -> None:
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        if self.hold_down_m is None:
            self.hold_down_m = s.pos_ned_m[2]
        vmax = lim.xy_m_s
        if self.hold_speed_m_s is not None:
            vmax = min(self.hold_speed_m_s, vmax)
        self._toward(s, self.hold_ne_m, vmax, lim.xy_gain)
        self._altitude_toward(s, self.hold_down_m, lim.up_m_s, lim.down_m_s, dt)

    def _orbit(self, dt: float, s: VehicleState, lim: FlightLimits, o: Orbit) -> None:
        target, vel, yaw = orbit_step(o, s.pos_ned_m, lim.cruise_m_s, lim.xy_gain,
                                      self.yaw_sp_rad)
        if target is not None:
            self._toward(s, target, lim.cruise_m_s, lim.xy_gain)
        else:
            vn, ve = vel
            speed = math.hypot(vn, ve)
            if speed > lim.xy_m_s > 0:
                vn, ve = vn * lim.xy_m_s / speed, ve * lim.xy_m_s / speed
            self.control.vel_ne_m_s[0], self.control.vel_ne_m_s[1] = vn, ve
        self.yaw_sp_rad = yaw
        self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self.hold_down_m = o.down_m
        self._altitude_toward(s, o.down_m, lim.up_m_s, lim.down_m_s, dt)

    def _takeoff(self, dt: float, s: VehicleState, lim: FlightLimits) -> NavEvent | None:
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self._toward(s, self.hold_ne_m, lim.xy_m_s, lim.xy_gain)
        self._altitude_toward(s, self.takeoff_down_m, lim.takeoff_up_m_s, lim.down_m_s, dt)
        if abs(s.pos_ned_m[2] - self.takeoff_down_m) < TAKEOFF_TOLERANCE_M:
            self.hold_down_m = self.takeoff_down_m
            return NavEvent.ALTITUDE_REACHED
        return None

    def _land(self, s: VehicleState, lim: FlightLimits, landed: bool) -> None:
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self._toward(s, self.hold_ne_m, lim.xy_m_s, lim.xy_gain)
        c = self.control
        c.down_m = math.nan
        c.vel_d_m_s = lim.land_high_m_s if -s.pos_ned_m[2] > lim.land_high_alt_m else lim.land_m_s
        if landed:
            self._ground_idle(s)

    def _rtl(self, state: NavState, dt: float, s: VehicleState, lim: FlightLimits,  # noqa: PLR0917
             landed: bool, home: Vec3) -> NavEvent | None:
        if state is NavState.RTL_CLIMB:
            if landed:
                self._ground_idle(s)
                return None
            rtl_down = min(home[2] - lim.rtl_alt_m, s.pos_ned_m[2])
            self.hold_down_m = rtl_down
            hold = self.hold_ne_m if self.hold_ne_m is not None else (s.pos_ned_m[0],
                                                                      s.pos_ned_m[1])
            self._toward(s, hold, lim.xy_m_s, lim.xy_gain)
            self._altitude_toward(s, rtl_down, lim.up_m_s, lim.down_m_s, dt)
            if abs(s.pos_ned_m[2] - rtl_down) < RTL_TOLERANCE_M:
                return NavEvent.ALTITUDE_REACHED
            return None
        if state is NavState.RTL_RETURN:
            self._toward(s, (home[0], home[1]), lim.cruise_m_s, lim.xy_gain)
            # (a hold altitude of exactly 0.0 counts as none, as it always has)
            self._altitude_toward(s, self.hold_down_m or s.pos_ned_m[2], lim.up_m_s,
                                  lim.down_m_s, dt)
            if math.hypot(home[0] - s.pos_ned_m[0], home[1] - s.pos_ned_m[1]) < RTL_TOLERANCE_M:
                self.hold_ne_m = (home[0], home[1])
                return NavEvent.HOME_REACHED
            return None
        self._land(s, lim, landed)
        return None

    def _attitude_target(self, dt: float, s: VehicleState, sp: Setpoint, landed: bool) -> None:
        """An attitude and a thrust (or climb rate), flown as attitude.py explains; the hold
        targets follow the vehicle, so that whatever comes next starts from here."""
        assert sp.attitude is not None
        self.yaw_sp_rad = self.attitude.fly(self.control, sp.attitude, s, dt, landed)
        self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self.hold_down_m = s.pos_ned_m[2]
        self.down_sp_m = s.pos_ned_m[2]

    def _setpoint(self, dt: float, s: VehicleState, lim: FlightLimits,  # noqa: PLR0917
                  sp: Setpoint | None, b: Vec3, landed: bool) -> None:
        up, dn = lim.up_m_s, lim.down_m_s
        c = self.control
        if sp is None:  # OFFBOARD entered without one cannot happen; be safe
            self._hold(dt, s, lim)
            return
        if sp.pos_ne_m is not None:
            target = (sp.pos_ne_m[0] + b[0], sp.pos_ne_m[1] + b[1])
            self._toward(s, target, lim.xy_m_s, lim.xy_gain, sp.vel_ne_m_s or (0.0, 0.0))
        elif sp.vel_ne_m_s is not None:
            vn, ve = sp.vel_ne_m_s
            speed = math.hypot(vn, ve)
            vmax = lim.xy_m_s
            if speed > vmax > 0:
                vn, ve = vn * vmax / speed, ve * vmax / speed
            c.vel_ne_m_s[0], c.vel_ne_m_s[1] = vn, ve
        elif sp.acc_ne_m_s2 is not None:
            kv = max(self._model_param("kv_1_s"), 1e-6)
            c.vel_ne_m_s[0] = s.vel_ned_m_s[0] + sp.acc_ne_m_s2[0] / kv
            c.vel_ne_m_s[1] = s.vel_ned_m_s[1] + sp.acc_ne_m_s2[1] / kv
        else:
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
        if sp.pos_d_m is not None:
            self._altitude_toward(s, sp.pos_d_m + b[2], up, dn, dt)
            if sp.vel_d_m_s is not None:
                c.vel_d_m_s += min(max(sp.vel_d_m_s, -up), dn)
            self.hold_down_m = sp.pos_d_m + b[2]
        elif sp.vel_d_m_s is not None:
            c.down_m = math.nan
            c.vel_d_m_s = min(max(sp.vel_d_m_s, -up), dn)
            self.down_sp_m = s.pos_ned_m[2]
        elif sp.acc_d_m_s2 is not None:
            kv = max(self._model_param("kv_alt_1_s"), 1e-6)
            c.down_m = math.nan
            c.vel_d_m_s = min(max(s.vel_ned_m_s[2] + sp.acc_d_m_s2 / kv, -up), dn)
            self.down_sp_m = s.pos_ned_m[2]
        else:
            if self.hold_down_m is None:
                self.hold_down_m = s.pos_ned_m[2]
            self._altitude_toward(s, self.hold_down_m, up, dn, dt)
        if landed and c.vel_d_m_s >= 0 and (
            math.isnan(c.down_m) or c.down_m >= s.pos_ned_m[2] - 0.05
        ):
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0  # on the ground: no sliding
        if sp.yaw_rad is not None:
            self.yaw_sp_rad = sp.yaw_rad
        elif sp.yaw_rate_rad_s is not None:
            self.yaw_sp_rad = math.remainder(self.yaw_sp_rad + sp.yaw_rate_rad_s * dt,
                                             2.0 * math.pi)
