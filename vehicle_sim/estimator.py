"""Estimator noise: where each vehicle's autopilot *thinks* it is, apart from where it is.

A real autopilot flies on its EKF's estimate, and the estimate moves with the GNSS errors. With
the model on, the world (world.py) hands every autopilot the estimated state: the truth plus
this module's errors. The autopilot's controller, its telemetry (LOCAL_POSITION_NED,
GLOBAL_POSITION_INT, GPS_RAW_INT) and its home are then in the estimate, while the physics,
the collisions and the latches stay in the truth. Off by default (`EstimatorNoise()` has no
noise, and the world then takes none of these paths).

The model, per vehicle and per horizontal axis (north, east), at each GNSS fix (every
1 / fix_rate_hz s of simulated time):

    drift      b_k = phi b_(k-1) + gnss_drift_m sqrt(1 - phi^2) n_k
    fix error  f_k = b_k + gnss_noise_m w_k                  (white, per fix)
    estimate   e_k = e_(k-1) + alpha (f_k - e_(k-1))
    velocity   u_k = u_(k-1) + alpha (gnss_vel_noise_m_s v_k - u_(k-1))

phi = exp(-dt / gnss_drift_tau_s), alpha = 1 - exp(-dt / ekf_tau_s), dt = 1 / fix_rate_hz,
n, w, v independent standard normals. The drift is a first-order Gauss-Markov process
(stationary standard deviation gnss_drift_m, correlation time gnss_drift_tau_s), started in
its stationary distribution; the estimate follows the fixes with the EKF's lag (a first-order
filter, ekf_tau_s), as EKF2 follows GNSS position. The velocity estimate is the truth plus the
filtered GNSS velocity noise, **not** the derivative of the position error: GNSS velocity
(Doppler) is far more precise than GNSS position, and EKF2 fuses it as such, so a real
vehicle's velocity estimate stays close to the truth while its position estimate wanders. The
consequence matters for a ground station flying velocity setpoints: the vehicle does not move
with its position error, so the error shows, whole, in the positions it reports.

Height is not modelled (PX4 fuses the barometer for height by default, EKF2_HGT_REF): the
errors are horizontal. Each vehicle has its own random stream, from (seed, instance), so a
vehicle's noise is the same in a fleet process and alone (`link-sim vehicle --instance I`),
and independent of every other vehicle's.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

FloatArray = NDArray[np.float64]

#: Mixed into every vehicle's seed, so these streams share nothing with the other uses of
#: `--seed` (the start layout, the link faults).
STREAM_TAG = 0x45535449  # "ESTI"
#: Standard normals drawn per vehicle and fix: drift (2), position noise (2), velocity noise
#: (2), always all six, so that one parameter's value never reshuffles the others' draws.
DRAWS_PER_FIX = 6


@dataclass(frozen=True)
class EstimatorNoise:
    """The parameters of the estimator-noise model (1-sigma, per horizontal axis)."""

    gnss_noise_m: float = 0.0  # white position noise of each fix
    gnss_drift_m: float = 0.0  # stationary std of the slow drift (Gauss-Markov)
    gnss_drift_tau_s: float = 10.0  # its correlation time
    gnss_vel_noise_m_s: float = 0.0  # white velocity noise of each fix
    fix_rate_hz: float = 8.0  # GNSS fixes per second
    ekf_tau_s: float = 2.0  # the estimate's lag behind the fixes
    seed: int = 1
    #: The GPS_FIX_TYPE GPS_RAW_INT reports (None: the personality's own, 3D or RTK fixed).
    fix_type: int | None = None

    def __post_init__(self) -> None:
        for name in ("gnss_noise_m", "gnss_drift_m", "gnss_vel_noise_m_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"estimator noise: {name} must be a finite number >= 0, "
                                 f"got {value}")
        for name in ("gnss_drift_tau_s", "fix_rate_hz", "ekf_tau_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"estimator noise: {name} must be positive, got {value}")

    @property
    def active(self) -> bool:
        """Whether there is any noise at all (an inactive model is the same as none)."""
        return self.gnss_noise_m > 0 or self.gnss_drift_m > 0 or self.gnss_vel_noise_m_s > 0

    def with_seed(self, seed: int) -> EstimatorNoise:
        return dataclasses.replace(self, seed=seed)

    # --- what the parameters predict (for tests, benchmarks and the docs) --------------------
    @property
    def fix_interval_s(self) -> float:
        return 1.0 / self.fix_rate_hz

    def predicted_position_std_m(self) -> float:
        """Stationary std (per axis) of the estimate's position error: the drift and the white
        noise, each through the EKF's first-order lag, at the fix interval."""
        dt = self.fix_interval_s
        alpha = 1.0 - math.exp(-dt / self.ekf_tau_s)
        beta = 1.0 - alpha
        phi = math.exp(-dt / self.gnss_drift_tau_s)
        white = self.gnss_noise_m**2 * alpha / (2.0 - alpha)
        drift = (self.gnss_drift_m**2 * alpha * alpha / (1.0 - beta * beta)
                 * (1.0 + beta * phi) / (1.0 - beta * phi))
        return math.sqrt(white + drift)

    def reported_h_acc_mm(self) -> int:
        """GPS_RAW_INT's h_acc (mm): the predicted position error per axis (what the station
        reads as sigma), 0 without noise (the estimate is then the truth)."""
        return round(self.predicted_position_std_m() * 1000.0) if self.active else 0

    def predicted_velocity_std_m_s(self) -> float:
        """Stationary std (per axis) of the velocity estimate's error."""
        alpha = 1.0 - math.exp(-self.fix_interval_s / self.ekf_tau_s)
        return self.gnss_vel_noise_m_s * math.sqrt(alpha / (2.0 - alpha))


#: PX4 SITL with SIH as the linking mission sees it (docs/vehicle-sim.md, "Estimator noise",
#: says where each number comes from): SIH's GNSS white noise (0.2 m, 0.06-0.077 m/s per fix,
#: 8 Hz, PX4's sensor_gps_sim), EKF2's lag behind GNSS (2 s, a Kalman filter with EKF2's
#: default noise settings), and a drift sized to what the mission shows over PX4 SITL (mate
#: distances wandering 0.3-2 m, 4 vehicles linking in 122-197 s; the white noise alone gives
#: only ~4 cm): 0.7 m, 5 s, an estimate error of ~0.6 m per axis, the 0.9 m eph SIH claims.
PX4_SIH = EstimatorNoise(
    gnss_noise_m=0.2,
    gnss_drift_m=0.7,
    gnss_drift_tau_s=5.0,
    gnss_vel_noise_m_s=0.07,
    fix_rate_hz=8.0,
    ekf_tau_s=2.0,
)
#: An RTK fixed receiver (GPS_FIX_TYPE_RTK_FIXED, as a u-blox F9P with a base reports it):
#: centimetre-level fixes, 1 cm white noise and a slow 2 cm drift (60 s), through PX4 SIH's
#: fix rate and EKF lag: an estimate error of ~0.02 m per axis, h_acc ~20 mm.
RTK = dataclasses.replace(
    PX4_SIH,
    gnss_noise_m=0.01,
    gnss_drift_m=0.02,
    gnss_drift_tau_s=60.0,
    fix_type=mavlink.GPS_FIX_TYPE_RTK_FIXED,
)
#: `custom`: PX4 SIH's fix rate, EKF lag and velocity noise, and only the position noise and
#: drift given on the command line.
CUSTOM_BASE = dataclasses.replace(PX4_SIH, gnss_noise_m=0.0, gnss_drift_m=0.0)
#: `link-sim --estimator-noise NAME`.
PRESETS: dict[str, EstimatorNoise | None] = {
    "off": None,
    "px4-sih": PX4_SIH,
    "rtk": RTK,
    "custom": CUSTOM_BASE,
}


class Estimator:
    """The estimation errors of a fleet's vehicles (row k = the k-th instance given), as (n, 2)
    arrays in the north-east plane, advanced fix by fix in simulated time."""

    def __init__(self, noise: EstimatorNoise, instances: Sequence[int]) -> None:
        self.noise = noise
        n = len(instances)
        self._rngs = [
            np.random.Generator(np.random.PCG64(np.random.SeedSequence(
                [noise.seed, STREAM_TAG, int(instance)])))
            for instance in instances
        ]
        start = self._draw()
        #: The drift b, started in its stationary distribution.
        self.drift_m: FloatArray = noise.gnss_drift_m * start[:, 0:2]
        #: The last fix's position error (drift + white noise) and velocity error.
        self.fix_error_m: FloatArray = self.drift_m.copy()
        self.fix_vel_error_m_s: FloatArray = np.zeros((n, 2))
        #: The estimate's errors: estimate = truth + error.
        self.pos_error_m: FloatArray = self.drift_m.copy()
        self.vel_error_m_s: FloatArray = np.zeros((n, 2))
        self.fixes = 0
        dt = noise.fix_interval_s
        self._phi = math.exp(-dt / noise.gnss_drift_tau_s)
        self._drift_step = noise.gnss_drift_m * math.sqrt(1.0 - self._phi**2)
        self._alpha = 1.0 - math.exp(-dt / noise.ekf_tau_s)

    def _draw(self) -> FloatArray:
        return np.stack([rng.standard_normal(DRAWS_PER_FIX) for rng in self._rngs])

    @property
    def next_fix_s(self) -> float:
        return (self.fixes + 1) * self.noise.fix_interval_s

    def advance(self, t_s: float) -> int:
        """Take every fix due by simulated time t_s (fix k is at k / fix_rate_hz); returns how
        many were taken."""
        taken = 0
        while self.next_fix_s <= t_s + 1e-9:
            self._fix()
            taken += 1
        return taken

    def _fix(self) -> None:
        nz = self.noise
        z = self._draw()
        self.drift_m = self._phi * self.drift_m + self._drift_step * z[:, 0:2]
        self.fix_error_m = self.drift_m + nz.gnss_noise_m * z[:, 2:4]
        self.fix_vel_error_m_s = nz.gnss_vel_noise_m_s * z[:, 4:6]
        a = self._alpha
        self.pos_error_m = self.pos_error_m + a * (self.fix_error_m - self.pos_error_m)
        self.vel_error_m_s = self.vel_error_m_s + a * (self.fix_vel_error_m_s
                                                       - self.vel_error_m_s)
        self.fixes += 1


def plus_horizontal(ned: FloatArray, error_ne: FloatArray) -> FloatArray:
    """An (n, 3) world-NED array plus an (n, 2) horizontal error (a new array)."""
    out = np.array(ned, dtype=np.float64)
    out[:, :2] += error_ne
    return out
