"""Vehicle parameters: Table 1 of the paper, plus the altitude hold and limits the paper assumes.

Every field has the paper's value where the paper gives one. The vertical loop, the yaw hold,
the thrust limit and the physics rate are this project's (docs/vehicle-model.md).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class VehicleParams:
    """Physical constants and controller gains of one simulated multirotor."""

    mass_kg: float = 1.3
    gravity_m_s2: float = 9.81
    ixx_kg_m2: float = 8.1e-3
    iyy_kg_m2: float = 8.1e-3
    izz_kg_m2: float = 14.2e-3
    # Velocity loop, eq. 16.
    kv_1_s: float = 10.0
    u_max_m_s2: float = 1.7
    # Attitude PID, eq. 19-20 (roll and pitch), Table 1.
    kp_roll: float = 0.1
    ki_roll: float = 0.0
    kd_roll: float = 0.1
    kp_pitch: float = 0.1
    ki_pitch: float = 0.0
    kd_pitch: float = 0.1
    # Yaw hold (the paper sets tau_3 = 0; a PD on the yaw error is this project's choice).
    kp_yaw: float = 0.05
    kd_yaw: float = 0.05
    # Altitude hold (the paper assumes one; this cascade P-P is the project's design).
    kp_alt_1_s: float = 1.5
    kv_alt_1_s: float = 5.0
    max_climb_rate_m_s: float = 3.0
    max_vertical_accel_m_s2: float = 4.0
    max_thrust_to_weight: float = 2.0
    # Physics step.
    physics_rate_hz: float = 200.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"vehicle parameter {f.name} must be finite: {value!r}")
            if value < 0:
                raise ValueError(f"vehicle parameter {f.name} must not be negative, got {value}")
        for name in ("mass_kg", "ixx_kg_m2", "iyy_kg_m2", "izz_kg_m2", "physics_rate_hz"):
            if getattr(self, name) == 0:
                raise ValueError(f"vehicle parameter {name} must be positive")
        if self.max_thrust_to_weight <= 1.0:
            raise ValueError("max_thrust_to_weight must exceed 1 or the vehicle cannot hover")

    @property
    def dt_s(self) -> float:
        """The fixed physics step."""
        return 1.0 / self.physics_rate_hz

    def as_dict(self) -> dict[str, float]:
        return asdict(self)
