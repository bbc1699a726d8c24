"""The simulated world of one fleet process: simulated time, the vehicle model, the autopilots,
latches and collisions.

The world owns the clock: `tick()` steps every autopilot once (50 Hz by default), then the
vectorised vehicle model (`QuadrotorFleet`) at its fixed physics rate until the next tick.
Time is steps x dt; nothing here reads the wall clock.

World frame: NED about the fleet's home (latitude, longitude, altitude; PX4 SITL's by
default). GLOBAL_POSITION_INT comes from it through pymap3d's conversion (geodesy.py),
computed for all vehicles at once and at most once per tick. Vehicle row k is instance
first_instance + k, sysid instance + 1.

Latches (MAV_CMD_USER_1, see docs/mavlink.md): a vehicle arms its latch towards a mate; the
latch engages as soon as the two come within the capture distance (checked as the closest
approach over each tick, so a fast pass is not missed), and the two rigid groups merge in the
vehicle model; an "approach" latch only announces the mate (no engagement yet). Collisions: two
vehicles of different rigid groups closer than the collision radius, unless a latch is armed,
or an approach announced, between their groups.

Estimator noise (estimator.py, `WorldConfig.estimator`, off by default): each autopilot is
handed its *estimated* state (truth plus the estimator's horizontal errors) and flies on it; its
telemetry and `geodetic(row)` are the estimate, and the velocity it commands is flown on its
velocity estimate. The physics, latches and collisions use the truth (`fleet.pos_ned_m`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
import pymap3d
from numpy.typing import NDArray

from linkwire.latch import LatchAction
from linkwire.modes import AutopilotKind
from vehicle_sim.autopilot.core import Autopilot, AutopilotConfig, VehicleState
from vehicle_sim.autopilot.personality import Personality
from vehicle_sim.autopilot.registry import personality_of
from vehicle_sim.dynamics import FleetCommand, QuadrotorFleet, VehicleParams, kernel
from vehicle_sim.estimator import Estimator, EstimatorNoise, plus_horizontal
from vehicle_sim.geodesy import NedToGeodetic

FloatArray = NDArray[np.float64]

#: PX4 SITL's default home (Zurich): latitude, longitude (deg), altitude AMSL (m).
PX4_SITL_HOME = (47.397742, 8.545594, 488.0)
#: MAVLink system ids run 1-254 on one network.
MAX_SYSID = 254
#: FleetCommand.att_ref of a vehicle without an attitude reference.
_NO_REF = (math.nan, math.nan, math.nan)
#: A contact ends when the pair is this factor beyond the collision radius (hysteresis).
CONTACT_RELEASE_FACTOR = 1.2
#: The compiled collision search's candidates reach this factor beyond the distance asked
#: for: its sums may round otherwise than numpy's, whose distances decide.
CANDIDATE_MARGIN = 1.0 + 1e-9


class CollisionAction(Enum):
    LOG = "log"  # STATUSTEXT, counter, log line; the vehicles fly on
    STOP = "stop"  # as LOG, and both vehicles' motors are cut (flight termination)


#: Linear drag in wind, N per m/s of air speed: PX4 SIH's SIH_KDV default
#: (src/modules/simulation/simulator_sih/sih_params.c).
WIND_DRAG_N_PER_M_S = 1.0


@dataclass(frozen=True)
class WorldConfig:
    """Everything that defines a world except the start positions."""

    personality: AutopilotKind | Personality = AutopilotKind.PX4  # a kind: its default
    first_instance: int = 0
    home: tuple[float, float, float] = PX4_SITL_HOME
    capture_distance_m: float = 0.10
    latches: bool = True  # False: vehicles without the latch (`--no-latch`)
    collision_radius_m: float = 0.3
    on_collision: CollisionAction = CollisionAction.LOG
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    control_rate_hz: float = 50.0
    unix_epoch_at_start_s: float = 1.7e9
    channel_count: int = 2
    #: GNSS/EKF estimation errors; None (or a model without noise): the autopilots see the
    #: truth, as in the paper's simulation.
    estimator: EstimatorNoise | None = None

    def __post_init__(self) -> None:
        if self.first_instance < 0:
            raise ValueError("--first-instance must not be negative")
        lat, lon, alt = self.home
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)):
            raise ValueError(f"home {self.home} is not a latitude, longitude and altitude")
        if not self.capture_distance_m > 0:
            raise ValueError("the capture distance must be positive")
        if not self.collision_radius_m >= 0:
            raise ValueError("the collision radius must not be negative")
        ratio = self.vehicle.physics_rate_hz / self.control_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError("the control rate must divide the physics rate")


@dataclass
class WorldEvent:
    """A latch or collision event, for the log and for tests."""

    t_s: float
    kind: str  # "latch", "release", "collision"
    sysids: tuple[int, int]
    distance_m: float
    text: str


class World:
    """N vehicles, their autopilots and the clock."""

    def __init__(
        self,
        start_ne_m: FloatArray,
        config: WorldConfig | None = None,
        log: Callable[[str], None] | None = None,
    ) -> None:
        self.cfg = cfg = config or WorldConfig()
        start = np.asarray(start_ne_m, dtype=np.float64).reshape(-1, 2)
        n = start.shape[0]
        if n < 1:
            raise ValueError("a world needs at least one vehicle")
        if cfg.first_instance + n > MAX_SYSID:
            raise ValueError(
                f"instances {cfg.first_instance}..{cfg.first_instance + n - 1} need sysids up to "
                f"{cfg.first_instance + n}; MAVLink sysids stop at {MAX_SYSID} on one network "
                "(run several fleets on separate GCS ports)"
            )
        self.count = n
        self.log = log or _stderr_log
        pos0 = np.column_stack([start, np.zeros(n)])
        self.fleet = QuadrotorFleet(cfg.vehicle, pos0)
        self.steps_per_tick = round(cfg.vehicle.physics_rate_hz / cfg.control_rate_hz)
        self.tick_dt_s = self.steps_per_tick * cfg.vehicle.dt_s
        self._cmd = FleetCommand(
            vel_ne_cmd_m_s=np.zeros((n, 2)),
            down_cmd_m=np.full(n, np.nan),
            vel_d_cmd_m_s=np.zeros(n),
            yaw_cmd_rad=np.zeros(n),
            motors_on=np.zeros(n, dtype=bool),
        )
        self._geo: list[list[float]] | None = None  # geodetic(row) of every row, this tick
        self._to_geodetic = NedToGeodetic(*cfg.home)  # pymap3d's ned2geodetic, origin kept
        self.latch_armed: dict[int, int] = {}  # row -> mate row
        self.latch_approach: dict[int, int] = {}  # row -> mate row (exempt, not engaging)
        self._contacts: set[tuple[int, int]] = set()
        self._cross_group_key = b""  # the groups _cross_group was made for
        self._cross_group: NDArray[np.bool_] = np.zeros((n, n), dtype=bool)
        pairs = n * (n - 1) // 2  # kernel.close_pairs' output: rows and columns
        self._close: tuple[NDArray[np.int64], NDArray[np.int64]] = (
            np.empty(pairs, dtype=np.int64), np.empty(pairs, dtype=np.int64))
        self.collisions = 0
        self.events: list[WorldEvent] = []
        self.ticks = 0
        est = cfg.estimator
        #: The estimation errors (None: the autopilots see the truth).
        self.estimator: Estimator | None = (
            Estimator(est, [cfg.first_instance + k for k in range(n)])
            if est is not None and est.active else None)
        # The EKF's origin is where the estimate is at boot (as PX4's, at the first fix).
        boot = (pos0 if self.estimator is None
                else plus_horizontal(pos0, self.estimator.pos_error_m))
        geo0 = self._geodetic_all(boot)
        self.autopilots = [
            Autopilot(
                AutopilotConfig(
                    sysid=self.sysid(k),
                    row=k,
                    personality=personality_of(cfg.personality),
                    boot_pos_ned_m=(float(boot[k, 0]), float(boot[k, 1]), 0.0),
                    home_geodetic=(float(geo0[k, 0]), float(geo0[k, 1]), float(geo0[k, 2])),
                    unix_epoch_at_start_s=cfg.unix_epoch_at_start_s,
                    channel_count=cfg.channel_count,
                    control_rate_hz=cfg.control_rate_hz,
                    latch=cfg.latches,
                ),
                self,
            )
            for k in range(n)
        ]

    # --- identities ----------------------------------------------------------------------------
    def sysid(self, row: int) -> int:
        return self.cfg.first_instance + row + 1

    def row_of(self, sysid: int) -> int | None:
        row = sysid - 1 - self.cfg.first_instance
        return row if 0 <= row < self.count else None

    @property
    def time_s(self) -> float:
        return self.fleet.time_s

    # --- the tick ------------------------------------------------------------------------------
    def tick(self) -> None:
        """Step every autopilot once, then the vehicle model up to the next tick."""
        fleet = self.fleet
        t = fleet.time_s
        est = self.estimator
        if est is None:
            pos = fleet.pos_ned_m.tolist()
            vel = fleet.vel_ned_m_s.tolist()
        else:
            if est.advance(t):
                self._geo = None  # the estimate moved since it was last converted
            pos = plus_horizontal(fleet.pos_ned_m, est.pos_error_m).tolist()
            vel = plus_horizontal(fleet.vel_ned_m_s, est.vel_error_m_s).tolist()
        att = fleet.att_rad.tolist()
        rates = fleet.rates_body_rad_s.tolist()
        ground = fleet.on_ground.tolist()
        cmd = self._cmd
        vel_cmd: list[list[float]] = []
        down: list[float] = []
        vel_d: list[float] = []
        yaw: list[float] = []
        motors: list[bool] = []
        att_ref: list[tuple[float, float, float]] = []
        for ap, p, v, a, w, g in zip(self.autopilots, pos, vel, att, rates, ground, strict=True):
            ap.step(t, VehicleState(p, v, a, w, g))
            c = ap.controller.control  # ap.control, read right after its step
            vel_cmd.append(c.vel_ne_m_s)
            down.append(c.down_m)
            vel_d.append(c.vel_d_m_s)
            yaw.append(c.yaw_rad)
            motors.append(c.motors_on)
            ref = c.att_ref_rad
            att_ref.append(_NO_REF if ref is None else (ref[0], ref[1], c.thrust_ref_n))
        cmd.vel_ne_cmd_m_s = np.array(vel_cmd, dtype=np.float64)
        if est is not None:
            # The model's velocity loop tracks the true velocity; a vehicle tracks its estimate.
            cmd.vel_ne_cmd_m_s -= est.vel_error_m_s
        cmd.down_cmd_m = np.array(down, dtype=np.float64)
        cmd.vel_d_cmd_m_s = np.array(vel_d, dtype=np.float64)
        cmd.yaw_cmd_rad = np.array(yaw, dtype=np.float64)
        cmd.motors_on = np.array(motors, dtype=bool)
        cmd.att_ref = np.array(att_ref, dtype=np.float64)
        prev = fleet.pos_ned_m.copy() if self.latch_armed else None
        fleet.advance(cmd, self.steps_per_tick)  # the physics steps of the tick in one call
        self._geo = None
        self.ticks += 1
        if prev is not None:
            self._check_latches(prev)
        if self.count > 1:
            self._check_collisions()

    def set_wind(self, row: int, wind_ne_m_s: tuple[float, float]) -> None:
        """The wind a vehicle flies in from now (north, east, m/s; (0, 0): calm): linear drag
        against the air's velocity, PX4 SIH's first-order drag SIH_KDV (1 N per m/s) over
        this airframe's mass (WIND_DRAG_N_PER_M_S). The paper's model has no air: without a
        wind nothing changes."""
        drag = WIND_DRAG_N_PER_M_S / self.cfg.vehicle.mass_kg
        self.fleet.set_wind(row, (float(wind_ne_m_s[0]), float(wind_ne_m_s[1])), drag)

    def reboot(self, row: int) -> Autopilot:
        """Boot a new autopilot for this vehicle now (a reboot's end): its clock from zero,
        disarmed, its EKF origin and home where the airframe is. Returns it (the caller
        hands it to the vehicle's channels)."""
        old = self.autopilots[row]
        est = self.estimated_pos_ned_m()[row]
        lat, lon, alt = self.geodetic(row)
        cfg = dataclasses.replace(
            old.cfg, boot_at_s=self.time_s,
            boot_pos_ned_m=(float(est[0]), float(est[1]), float(est[2])),
            home_geodetic=(lat, lon, alt))
        new = Autopilot(cfg, self)
        self.autopilots[row] = new
        self.latch_armed.pop(row, None)  # the new autopilot never armed it (a rigid group
        self.latch_approach.pop(row, None)  # stays one: the latch is hardware)
        return new

    # --- geodesy -------------------------------------------------------------------------------
    def _geodetic_all(self, pos: FloatArray) -> FloatArray:
        """(n, 3) latitude, longitude (deg), altitude (m AMSL) of (n, 3) world NED positions."""
        return self._to_geodetic(pos)

    def geodetic(self, row: int) -> tuple[float, float, float]:
        """(latitude deg, longitude deg, altitude m AMSL) of a vehicle now, as its autopilot
        estimates it (the truth when the estimator noise is off)."""
        geo = self._geo
        if geo is None:
            geo = self._geo = self._geodetic_all(self.estimated_pos_ned_m()).tolist()
        lat, lon, alt = geo[row]
        return lat, lon, alt

    def estimated_pos_ned_m(self) -> FloatArray:
        """Every vehicle's estimated world-NED position now ((n, 3); the truth, the model's
        own array, when the estimator noise is off)."""
        est = self.estimator
        if est is None:
            return self.fleet.pos_ned_m
        return plus_horizontal(self.fleet.pos_ned_m, est.pos_error_m)

    def gnss_fix(self, row: int) -> tuple[float, float, float]:
        """The vehicle's last GNSS fix (latitude, longitude, altitude AMSL): the truth plus the
        fix's error (drift and white noise), for GPS_RAW_INT; the estimate when off."""
        est = self.estimator
        if est is None:
            return self.geodetic(row)
        pos = self.fleet.pos_ned_m[row:row + 1]
        g = self._geodetic_all(plus_horizontal(pos, est.fix_error_m[row:row + 1]))[0]
        return float(g[0]), float(g[1]), float(g[2])

    def gnss_accuracy(self) -> tuple[int | None, int]:
        """What GPS_RAW_INT reports of the fixes' quality: the estimator noise model's fix type
        (None: the personality's own) and h_acc (mm; 0 with the noise off)."""
        noise = self.cfg.estimator
        if noise is None:
            return None, 0
        return noise.fix_type, noise.reported_h_acc_mm()

    def ned_of(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """The world NED position (m) of a latitude, longitude and altitude AMSL."""
        lat0, lon0, alt0 = self.cfg.home
        n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_m, lat0, lon0, alt0)
        return float(n), float(e), float(d)

    # --- the vehicle model's parameters --------------------------------------------------------
    def model_param(self, field_name: str) -> float:
        return float(getattr(self.fleet.params, field_name))

    def set_model_param(self, field_name: str, value: float) -> None:
        """Replace one VehicleParams field of the world's vehicle model (validated)."""
        self.fleet.params = dataclasses.replace(self.fleet.params, **{field_name: value})

    # --- latches -------------------------------------------------------------------------------
    def group_rows(self, row: int) -> list[int]:
        g = self.fleet.group
        return [int(k) for k in np.flatnonzero(g == g[row])]

    def latch_leader_sysid(self, row: int) -> int:
        return self.sysid(min(self.group_rows(row)))

    def has_vehicle(self, sysid: int) -> bool:
        """Whether a vehicle of this sysid flies in this world (this link-sim process)."""
        return self.row_of(sysid) is not None

    def latch_command(self, row: int, mate_sysid: int,
                      action: LatchAction) -> tuple[bool, str]:
        """Arm, approach or release the latch of vehicle `row` towards a mate;
        (accepted, text)."""
        mate = self.row_of(mate_sysid)
        if mate is None or mate == row:
            return False, f"Latch: no mate vehicle {mate_sysid} in this world"
        if action is LatchAction.RELEASE:
            return self._release(row, mate)
        if self.fleet.group[row] == self.fleet.group[mate]:
            return True, f"Latch: already latched to {mate_sysid}"
        if action is LatchAction.APPROACH:
            self.latch_approach[row] = mate
            return True, f"Latch: {mate_sysid} approaching"
        self.latch_armed[row] = mate
        d = float(np.linalg.norm(self.fleet.pos_ned_m[row] - self.fleet.pos_ned_m[mate]))
        if d <= self.cfg.capture_distance_m:
            self._engage(row, mate, d)
            return True, ""
        return True, f"Latch armed towards {mate_sysid}"

    def _release(self, row: int, mate: int) -> tuple[bool, str]:
        self.latch_armed.pop(row, None)
        self.latch_approach.pop(row, None)
        if len(self.group_rows(row)) > 1:
            old = self.group_rows(row)
            self.fleet.release(row)
            # A released vehicle starts beside its former mates: that is no collision
            # until they have separated (and meet again).
            for k in old:
                if k != row:
                    self._contacts.add((min(row, k), max(row, k)))
            self._record("release", row, mate, 0.0, "released")
            for k in old:
                leader = self.latch_leader_sysid(k)
                text = "Latch released" if k == row else ""
                self.autopilots[k].on_latch_change(leader, text)
            return True, ""
        return True, "Latch disarmed"

    def _check_latches(self, prev: FloatArray) -> None:
        cur = self.fleet.pos_ned_m
        cap = self.cfg.capture_distance_m
        for a, b in list(self.latch_armed.items()):
            if self.latch_armed.get(a) != b:
                continue
            r0 = prev[a] - prev[b]
            r1 = cur[a] - cur[b]
            d = r1 - r0
            dd = float(d @ d)
            s = 0.0 if dd < 1e-18 else min(max(-float(r0 @ d) / dd, 0.0), 1.0)
            closest = float(np.linalg.norm(r0 + s * d))
            if closest <= cap:
                self._engage(a, b, float(np.linalg.norm(r1)))

    def _engage(self, a: int, b: int, distance_m: float) -> None:
        self.fleet.latch(a, b)
        group = self.group_rows(a)
        for table in (self.latch_armed, self.latch_approach):
            for k in [k for k, m in table.items() if k in group and m in group]:
                del table[k]
        leader = self.sysid(min(group))
        sa, sb = self.sysid(a), self.sysid(b)
        self._record("latch", a, b, distance_m, f"group of {len(group)}, leader {leader}")
        for k in group:
            if k == a:
                text = f"Latch engaged with {sb}: group of {len(group)}"
            elif k == b:
                text = f"Latch engaged with {sa}: group of {len(group)}"
            else:
                text = ""
            self.autopilots[k].on_latch_change(leader, text)

    # --- collisions ----------------------------------------------------------------------------
    def _exempt_groups(self) -> set[tuple[int, int]]:
        g = self.fleet.group
        pairs: set[tuple[int, int]] = set()
        for a, b in [*self.latch_armed.items(), *self.latch_approach.items()]:
            ga, gb = int(g[a]), int(g[b])
            pairs.add((ga, gb))
            pairs.add((gb, ga))
        return pairs

    def _check_collisions(self) -> None:
        r = self.cfg.collision_radius_m
        if r <= 0:
            return
        close = self._close_pairs(r * CONTACT_RELEASE_FACTOR)
        if not close and not self._contacts:
            return
        group = self.fleet.group.tolist()
        exempt: set[tuple[int, int]] | None = None  # worked out for the first close pair
        still: set[tuple[int, int]] = set()
        for i, j, d in close:
            pair = (i, j)
            if pair in self._contacts:
                still.add(pair)
                continue
            if not d < r:
                continue
            if exempt is None:
                exempt = (self._exempt_groups() if self.latch_armed or self.latch_approach
                          else set())
            if (group[i], group[j]) not in exempt:
                still.add(pair)
                self._collide(i, j, d)
        self._contacts = still

    def _close_pairs(self, within_m: float) -> list[tuple[int, int, float]]:
        """The pairs i < j of vehicles of different rigid groups closer than within_m (true
        positions), row-major, with their distance (m), as numpy's all-pairs distance matrix
        gives it. With numba, a compiled loop (kernel.py) finds the candidates, a hair wider
        (CANDIDATE_MARGIN) so that no rounding of theirs drops one, and numpy works out only
        their distances; else the whole matrix, after a cheap prefilter."""
        pos = self.fleet.pos_ned_m
        if kernel.AVAILABLE:
            rows, cols = self._close
            k = kernel.close_pairs(pos, self.fleet.group, within_m * CANDIDATE_MARGIN,
                                   rows, cols)
            if k == 0:
                return []
            rows, cols = rows[:k], cols[:k]
            diff = pos[rows] - pos[cols]
            dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))  # the matrix's own sums
        else:
            # Cheap prefilter on the north axis, then exact distances for the candidates.
            north = np.sort(pos[:, 0])
            if north.size < 2 or float((north[1:] - north[:-1]).min()) > within_m:
                return []
            diff_all = pos[:, None, :] - pos[None, :, :]
            matrix = np.sqrt(np.einsum("ijk,ijk->ij", diff_all, diff_all))
            rows, cols = np.nonzero((matrix < within_m) & self._cross_group_pairs())
            dist = matrix[rows, cols]
        return [(i, j, d) for i, j, d in zip(rows.tolist(), cols.tolist(), dist.tolist(),
                                             strict=True) if d < within_m]

    def _cross_group_pairs(self) -> NDArray[np.bool_]:
        """(n, n) mask of the pairs i < j whose vehicles are in different rigid groups (kept
        until a latch or release changes the groups)."""
        group = self.fleet.group
        key = group.tobytes()
        if key != self._cross_group_key:
            self._cross_group_key = key
            self._cross_group = np.triu(group[:, None] != group[None, :], k=1)
        return self._cross_group

    def _collide(self, i: int, j: int, d: float) -> None:
        self.collisions += 1
        si, sj = self.sysid(i), self.sysid(j)
        stop = self.cfg.on_collision is CollisionAction.STOP
        self._record("collision", i, j, d, "motors stopped" if stop else "")
        self.autopilots[i].on_collision(sj, d, stop)
        self.autopilots[j].on_collision(si, d, stop)

    def _record(self, kind: str, a: int, b: int, d: float, detail: str) -> None:
        sa, sb = self.sysid(a), self.sysid(b)
        text = f"{kind}: vehicles {sa} and {sb} at {d:.3f} m, t={self.time_s:.2f} s"
        if detail:
            text += f" ({detail})"
        self.events.append(WorldEvent(self.time_s, kind, (sa, sb), d, text))
        if len(self.events) > 10_000:
            del self.events[:5_000]
        self.log(text)


def _stderr_log(text: str) -> None:
    print(f"link-sim: {text}", file=sys.stderr, flush=True)
