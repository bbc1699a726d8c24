"""The records an autopilot and its parts share, below them all in the layering.

The vehicle model's state as the world hands it to the autopilot (`VehicleState`), what the
autopilot asks of the model (`Control`), its injected failures and the failsafe memory they
drive (`Failures`: failures.py injects them, px4_failsafe.py acts on them), its boot's
progress (`Readiness`, readiness.py), and what it asks of the world that simulates it
(`WorldAccess`). Plain data and one protocol: nothing here imports another part of the
autopilot, so every part (and `personality.Vehicle`) can name them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from linkwire.latch import LatchAction


@dataclass
class VehicleState:
    """The vehicle model's state of one vehicle, as Python floats (world NED frame)."""

    pos_ned_m: list[float]
    vel_ned_m_s: list[float]
    att_rad: list[float]
    rates_body_rad_s: list[float]
    on_ground: bool


@dataclass
class Control:
    """What the autopilot asks the vehicle model to do until the next step."""

    vel_ne_m_s: list[float] = field(default_factory=lambda: [0.0, 0.0])
    down_m: float = math.nan
    vel_d_m_s: float = 0.0
    yaw_rad: float = 0.0
    motors_on: bool = False
    #: An attitude reference (roll, pitch; rad) for the model's attitude loop (eq. 19-20),
    #: with its thrust (N; NaN: the altitude loop's, over the tilt); None: from the velocity
    #: loop. A SET_ATTITUDE_TARGET sets it (attitude.py); a vehicle model that takes
    #: attitude references flies it beyond the velocity loop's tilt limit.
    att_ref_rad: tuple[float, float] | None = None
    thrust_ref_n: float = math.nan


@dataclass
class Failures:
    """A vehicle's injected failures, and the failsafe state they drive (px4_failsafe.py)."""

    gps_off_since_s: float | None = None
    motor_stop_mask: int = 0  # bit i: motor i + 1 stopped (applied with CA_FAILURE_MODE)
    battery_empty: bool = False
    link_off: bool = False
    latch_refused: bool = False  # MAV_CMD_LATCH answered DENIED (a scripted test's fault)
    link_cut_pending: bool = False  # silenced from the next step (after the COMMAND_ACK)
    link_dropped: int = 0  # messages not sent or not read while silenced
    # PX4's failsafe memory
    battery_warning: int = 0  # battery_status_s::WARNING_*: 0 none, 1 low, 2 critical, 3 emergency
    battery_warning_at_arming: int = 0
    armed_seen: bool = False  # armed at the last check (to see the moment of arming)
    position_failsafe: bool = False
    gcs_heartbeat_s: float | None = None  # the last HEARTBEAT of a ground station
    gcs_lost: bool = False

    @property
    def gps_off(self) -> bool:
        return self.gps_off_since_s is not None

    def reported_pct(self, battery_pct: float) -> float:
        """The state of charge the vehicle reports (an injected empty battery reads 0 %)."""
        return 0.0 if self.battery_empty else battery_pct

    def position_lost(self, t_s: float, noaid_s: float) -> bool:
        """Whether the position estimate is invalid: dead reckoning since the GPS stopped has
        outlasted EKF2_NOAID_TOUT."""
        return self.gps_off_since_s is not None and t_s - self.gps_off_since_s >= noaid_s


@dataclass
class Readiness:
    """A vehicle's progress through its personality's boot texts."""

    texts_sent: int = 0


class WorldAccess(Protocol):
    """What an autopilot asks of the world that simulates it."""

    def has_vehicle(self, sysid: int) -> bool: ...

    def latch_command(self, row: int, mate_sysid: int,
                      action: LatchAction) -> tuple[bool, str]: ...

    def geodetic(self, row: int) -> tuple[float, float, float]: ...

    def gnss_fix(self, row: int) -> tuple[float, float, float]: ...

    def gnss_accuracy(self) -> tuple[int | None, int]: ...

    def ned_of(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        ...

    def model_param(self, field_name: str) -> float: ...

    def set_model_param(self, field_name: str, value: float) -> None: ...
