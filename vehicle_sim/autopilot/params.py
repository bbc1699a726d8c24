"""Parameters of a simulated autopilot: the PARAM_* protocol's data.

Each personality has its own table (`param_specs` in px4.py, ardupilot.py) with PX4's or
ArduCopter's names, types, defaults and ranges for the parameters this simulation uses (each
one changes behaviour when set). The vehicle model's parameters (Table 1 of the paper and the
project's altitude hold) appear under LNK_* in every table (`model_specs`); they belong to the
world's one vehicle model, so a set on any vehicle applies to every vehicle of that fleet
process (read-only ones refuse a set).

Wire encoding, the personality's too: PX4 sends integer parameters bytewise in the float field
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), ArduPilot casts them
(MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.codec import OutMsg

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
INT16 = mavlink.MAV_PARAM_TYPE_INT16
INT8 = mavlink.MAV_PARAM_TYPE_INT8
_INT_TYPES = frozenset({INT32, INT16, INT8, mavlink.MAV_PARAM_TYPE_UINT8,
                        mavlink.MAV_PARAM_TYPE_UINT16, mavlink.MAV_PARAM_TYPE_UINT32})
_F32 = struct.Struct("<f")
_I32 = struct.Struct("<i")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name (at most 16 characters), MAV_PARAM_TYPE, default and range."""

    name: str
    param_type: int
    default: float
    minimum: float
    maximum: float
    description: str
    model_field: str | None = None  # a VehicleParams field of the world's vehicle model
    read_only: bool = False

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"parameter name {self.name!r} must have 1-16 characters")

    @property
    def is_int(self) -> bool:
        return self.param_type in _INT_TYPES


def model_specs() -> list[ParamSpec]:
    """The vehicle model's parameters (LNK_*), the same in every personality's table."""
    m = [
        ("LNK_KV", "kv_1_s", 0.0, 100.0, "Velocity loop gain Kv, eq. 16 (1/s)", False),
        ("LNK_U_MAX", "u_max_m_s2", 0.0, 20.0, "Velocity loop saturation u_max (m/s^2)", False),
        ("LNK_KP_ALT", "kp_alt_1_s", 0.0, 20.0, "Altitude hold P gain (1/s)", False),
        ("LNK_KV_ALT", "kv_alt_1_s", 0.0, 50.0, "Climb-rate loop gain (1/s)", False),
        ("LNK_CLIMB_MAX", "max_climb_rate_m_s", 0.0, 20.0, "Climb-rate limit (m/s)", False),
        ("LNK_VACC_MAX", "max_vertical_accel_m_s2", 0.0, 9.0, "Vertical accel limit", False),
        ("LNK_MASS", "mass_kg", 0.01, 100.0, "Vehicle mass (kg), Table 1", False),
        ("LNK_KP_ROLL", "kp_roll", 0.0, 10.0, "Roll P gain, eq. 19, Table 1", True),
        ("LNK_KD_ROLL", "kd_roll", 0.0, 10.0, "Roll D gain, eq. 19, Table 1", True),
        ("LNK_KP_PITCH", "kp_pitch", 0.0, 10.0, "Pitch P gain, eq. 20, Table 1", True),
        ("LNK_KD_PITCH", "kd_pitch", 0.0, 10.0, "Pitch D gain, eq. 20, Table 1", True),
        ("LNK_IXX", "ixx_kg_m2", 0.0, 1.0, "Inertia Ix (kg m^2), Table 1", True),
        ("LNK_IYY", "iyy_kg_m2", 0.0, 1.0, "Inertia Iy (kg m^2), Table 1", True),
        ("LNK_IZZ", "izz_kg_m2", 0.0, 1.0, "Inertia Iz (kg m^2), Table 1", True),
        ("LNK_PHYS_HZ", "physics_rate_hz", 1.0, 10000.0, "Physics rate (Hz)", True),
    ]
    return [
        ParamSpec(name, REAL32, math.nan, lo, hi, desc, model_field=fld, read_only=ro)
        for name, fld, lo, hi, desc, ro in m
    ]


class ParamStore:
    """A vehicle's parameter values, in table order, with the wire encodings."""

    def __init__(
        self,
        specs: list[ParamSpec],
        model_get: Callable[[str], float],
        model_set: Callable[[str, float], None],
        *,
        bytewise: bool,
    ) -> None:
        self.specs = specs
        self.bytewise = bytewise  # integers bytewise in the float field (PX4), else cast
        self._index = {s.name: i for i, s in enumerate(specs)}
        self._values: dict[str, float] = {s.name: float(s.default) for s in specs}
        self._model_get = model_get
        self._model_set = model_set
        self.rejected_sets = 0
        self.generation = 0  # counts accepted sets (what was derived from the values is stale)

    def __len__(self) -> int:
        return len(self.specs)

    def spec(self, name: str) -> ParamSpec | None:
        i = self._index.get(name)
        return None if i is None else self.specs[i]

    def index(self, name: str) -> int:
        return self._index[name]

    def get(self, name: str) -> float:
        spec = self.specs[self._index[name]]
        if spec.model_field is not None:
            return float(self._model_get(spec.model_field))
        return self._values[name]

    def set(self, name: str, value: float) -> str | None:
        """Set a parameter; None on success, else why it was refused."""
        spec = self.spec(name)
        if spec is None:
            return f"unknown parameter {name}"
        if not math.isfinite(value):
            self.rejected_sets += 1
            return f"{name}: value must be finite"
        if spec.read_only:
            self.rejected_sets += 1
            return f"{name} is read-only"
        if spec.is_int:
            value = float(round(value))
        if not spec.minimum <= value <= spec.maximum:
            self.rejected_sets += 1
            return f"{name}: {value:g} out of range [{spec.minimum:g}, {spec.maximum:g}]"
        if spec.model_field is not None:
            try:
                self._model_set(spec.model_field, value)
            except ValueError as exc:
                self.rejected_sets += 1
                return f"{name}: {exc}"
        else:
            self._values[name] = value
        self.generation += 1
        return None

    # --- wire encoding -------------------------------------------------------------------------
    def encode_value(self, spec: ParamSpec, value: float) -> float:
        """The float sent in PARAM_VALUE.param_value."""
        if spec.is_int and self.bytewise:
            return float(_F32.unpack(_I32.pack(int(value)))[0])
        return float(value)

    def decode_value(self, spec: ParamSpec, wire_value: float, wire_type: int) -> float:
        """The value a PARAM_SET carries, decoded the way this autopilot encodes."""
        if spec.is_int and self.bytewise and wire_type in _INT_TYPES:
            try:
                return float(_I32.unpack(_F32.pack(wire_value))[0])
            except (OverflowError, struct.error):
                return math.nan
        return float(wire_value)

    def value_message(self, index: int) -> OutMsg:
        """PARAM_VALUE of the parameter at `index`."""
        spec = self.specs[index]
        value = self.encode_value(spec, self.get(spec.name))
        return OutMsg(mavlink.MAVLink_param_value_message, spec.name.encode("ascii"), value,
                      spec.param_type, len(self.specs), index)
