"""What makes an autopilot PX4 or ArduCopter: the personality.

The autopilot (core.py) keeps the vehicle's state and runs the protocol; everything in which
two firmwares differ is asked of its `Personality`, one stateless object per firmware (px4.py,
ardupilot.py), shared by every vehicle of a fleet:
- identity: HEARTBEAT autopilot, firmware version, parameter table and encoding, stream
  defaults;
- modes: the boot mode, what each mode flies (`navs`), how DO_SET_MODE and SET_MODE name a
  mode, which modes it refuses and why, which it arms in, what NAV_TAKEOFF, NAV_LAND and
  NAV_RETURN_TO_LAUNCH do, where a takeoff ends (`transitions`);
- setpoints: how SET_POSITION_TARGET_LOCAL_NED's type_mask and frame and SET_ATTITUDE_TARGET
  are read, in which modes;
- failsafes and auto-disarm (offboard loss, GUID_TIMEOUT, disarm after landing);
- the mission protocol's rules (which items, how many, ArduPilot's home at seq 0);
- speed limits and gains, from its own parameter names (`limits`);
- STATUSTEXT wording, and the MAV_RESULT of a refusal.

A new personality (another firmware, or another version of one with different rules) is one
subclass in its own file; `registry.py` names the ones link-sim offers.

Its methods, and every part of the autopilot (messages, commands, telemetry, missions,
failsafes...), get the vehicle as a `Vehicle`: the protocol here of what they read and call,
which core.py's `Autopilot` implements. They depend on this interface, not on core.py, so the
imports go one way: core.py above the parts, the parts above this module, this module above the
plain records (state.py, command_types.py, navigation.py, setpoint.py...).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.controller import FlightLimits
from vehicle_sim.autopilot.mission import MissionRules
from vehicle_sim.autopilot.mission_items import Item, MissionType
from vehicle_sim.autopilot.navigation import Nav, NavEvent, NavState
from vehicle_sim.autopilot.params import ParamSpec, ParamStore
from vehicle_sim.autopilot.setpoint import RawSetpoint, Setpoint
from vehicle_sim.autopilot.streams import DATA_STREAM_GROUPS, DEFAULT_INTERVALS_S

if TYPE_CHECKING:
    from vehicle_sim.autopilot.controller import PositionController
    from vehicle_sim.autopilot.geofence import Fence
    from vehicle_sim.autopilot.mission import MissionProtocol
    from vehicle_sim.autopilot.state import Failures, Readiness, VehicleState, WorldAccess
    from vehicle_sim.autopilot.streams import ChannelStreams
    from vehicle_sim.codec import OutMsg

#: A flight mode of either firmware (the wire contract's enums, linkwire/modes.py, and the
#: simulator's own PX4 Orbit, modes.py).
Mode = PX4Mode | CopterMode


class BootClock(Protocol):
    """The times of the autopilot's configuration its telemetry reads."""

    boot_at_s: float  # the world's time at which it booted
    unix_epoch_at_start_s: float  # the Unix time of the world's time 0


class Vehicle(Protocol):
    """The autopilot as its personality and its parts (messages, commands, telemetry,
    missions, failsafes...) see it: its state and the methods that change it. core.py's
    `Autopilot` is the one implementation; the parts depend on this interface, not on it."""

    # --- identity, configuration, world
    sysid: int
    row: int
    personality: Personality
    world: WorldAccess
    params: ParamStore
    streams: list[ChannelStreams]

    @property
    def cfg(self) -> BootClock: ...

    # --- time and the vehicle's state (world NED)
    t_s: float  # since boot
    state: VehicleState
    boot: tuple[float, float, float]  # the EKF origin (boot position)
    home_ned_m: tuple[float, float, float]
    home_geodetic: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL

    # --- flight state
    mode: Mode
    nav_state: NavState
    armed: bool
    landed: bool
    took_off_since_arming: bool
    terminated: bool
    setpoint: Setpoint | None
    setpoint_rejects: int
    last_setpoint_s: float
    battery_pct: float
    latch_leader: int
    comm_errors: int
    failures: Failures
    readiness: Readiness
    controller: PositionController
    mission: MissionProtocol
    fence: Fence
    fence_breached: bool
    requested: list[tuple[int, OutMsg]]  # sent after the COMMAND_ACK

    @property
    def nav(self) -> Nav: ...

    @property
    def limits(self) -> FlightLimits: ...

    # --- what changes it
    def arm(self, force: bool) -> Result: ...

    def disarm(self, force: bool, reason: str | None = None) -> Result: ...

    def terminate(self, reason: str) -> None: ...

    def cut_motors(self, reason: str) -> None: ...

    def prearm_failure(self) -> str | None: ...

    def request_mode(self, mode: Mode) -> Result: ...

    def set_mode(self, mode: Mode) -> None: ...

    def enter(self, state: NavState) -> None: ...

    def enter_phase(self, state: NavState) -> None: ...

    def run_command(self, cmd: Command) -> None: ...

    # --- what it sends
    def send(self, channel: int, msg: OutMsg) -> None: ...

    def statustext(self, severity: int, text: str) -> None: ...

    def channels_that_heard(self, sysid: int, compid: int, channel: int) -> list[int]: ...

    def channel_streams(self, channel: int) -> ChannelStreams: ...


class Personality(ABC):
    """The rules of one autopilot firmware. Methods get the vehicle's autopilot (`ap`) and may
    change its state through its public methods (set_mode, enter, disarm, statustext...)."""

    #: HEARTBEAT.autopilot, and the contract's name of the firmware.
    kind: ClassVar[AutopilotKind]
    #: The `--autopilot` name and the label in link-sim's ready line.
    name: ClassVar[str]
    label: ClassVar[str]
    #: AUTOPILOT_VERSION.flight_sw_version.
    firmware_version: ClassVar[int]
    #: Integer parameters bytewise in PARAM_VALUE's float (PX4) rather than cast (ArduPilot).
    param_bytewise: ClassVar[bool]
    #: Default stream intervals (s) of each channel, per message id.
    stream_intervals_s: ClassVar[Mapping[int, float]] = DEFAULT_INTERVALS_S
    #: The mode at boot, and the modes NAV_LAND and NAV_RETURN_TO_LAUNCH select.
    boot_mode: ClassVar[Mode]
    land_mode: ClassVar[Mode]
    rtl_mode: ClassVar[Mode]
    #: What each of its modes flies.
    navs: ClassVar[Mapping[Mode, Nav]]
    #: The navigator's transition table (navigation.TRANSITIONS plus its own rows).
    transitions: ClassVar[Mapping[tuple[NavState, NavEvent], NavState]]
    #: The mode a transition switches to when the current mode does not fly the new
    #: behaviour (PX4: Hold when a takeoff is done); none: the mode stays.
    modes_after: ClassVar[Mapping[Nav, Mode]] = {}
    #: HEARTBEAT base_mode flags of a mode that flies by itself (Hold, Return, offboard...).
    guided_mode_flags: ClassVar[int] = mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
    #: The MAV_RESULT of a command it understood and refuses (arming now, an unknown mode).
    refused: ClassVar[Result] = Result.DENIED
    #: The boot (readiness.py): its STATUSTEXTs (simulated s after boot, text), when the GPS
    #: has its fix and the estimator a position; GPS_RAW_INT's fix type and satellites.
    boot_texts: ClassVar[tuple[tuple[float, str], ...]] = ()
    gps_fix_s: ClassVar[float] = 0.0
    position_ready_s: ClassVar[float] = 0.0
    gps_fix_type: ClassVar[int] = mavlink.GPS_FIX_TYPE_3D_FIX
    gps_satellites: ClassVar[int] = 12
    #: STATUSTEXT wording.
    text_armed: ClassVar[str]
    text_disarmed: ClassVar[str]
    text_disarm_refused: ClassVar[str] = "Disarming denied: not landed"
    text_terminated: ClassVar[str] = "Arming denied: flight termination active"
    text_touchdown: ClassVar[str] = "Landing detected"

    # --- identity --------------------------------------------------------------------------
    @abstractmethod
    def param_specs(self, sysid: int) -> list[ParamSpec]:
        """Its parameter table (params.model_specs() included), in PARAM_VALUE order."""

    @property
    def param_capability(self) -> int:
        """The AUTOPILOT_VERSION capability bit of its parameter encoding."""
        if self.param_bytewise:
            return int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        return int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

    @abstractmethod
    def limits(self, params: ParamStore) -> FlightLimits:
        """Speed limits and gains from its parameters."""

    # --- modes -----------------------------------------------------------------------------
    def nav_of(self, mode: Mode) -> Nav:
        return self.navs[mode]

    def custom_mode(self, mode: Mode) -> int:
        """HEARTBEAT custom_mode of a mode."""
        return int(mode) if isinstance(mode, CopterMode) else mode.custom_mode

    @abstractmethod
    def mode_from_command(self, main: int, sub: int) -> Mode | None:
        """The mode MAV_CMD_DO_SET_MODE's param2 and param3 name, or None."""

    @abstractmethod
    def mode_from_custom(self, custom_mode: int) -> Mode | None:
        """The mode a SET_MODE message's custom_mode names, or None."""

    def request_mode(self, ap: Vehicle, mode: Mode) -> Result:
        """A mode change a ground station asks for: checks, then the switch."""
        if mode == ap.mode:
            return Result.ACCEPTED
        ap.set_mode(mode)
        return Result.ACCEPTED

    @abstractmethod
    def arm_refusal(self, ap: Vehicle) -> str | None:
        """Why it refuses to arm now (the STATUSTEXT), or None; a flight termination is
        checked before."""

    @abstractmethod
    def takeoff(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_NAV_TAKEOFF."""

    # --- setpoints -------------------------------------------------------------------------
    def accepts_setpoints(self, ap: Vehicle) -> bool:
        """Whether SET_POSITION_TARGET_LOCAL_NED is read now (else ignored)."""
        return True

    @abstractmethod
    def parse_setpoint(self, raw: RawSetpoint, *, t_s: float, yaw_now_rad: float,
                       pos_now_local_m: tuple[float, float, float]) -> Setpoint:
        """Decode a setpoint by its type_mask and frame; SetpointError when refused."""

    @abstractmethod
    def parse_attitude(self, ap: Vehicle, msg: Any) -> Setpoint:
        """Decode a SET_ATTITUDE_TARGET (attitude.py); SetpointError when refused."""

    def setpoint_refused(self, ap: Vehicle) -> None:
        """What a refused setpoint does to the vehicle (by default nothing)."""
        return

    # --- failsafes -------------------------------------------------------------------------
    def failsafes(self, ap: Vehicle, t_s: float) -> None:
        """Checked every step before the controller runs (by default none)."""
        return

    @abstractmethod
    def auto_disarm(self, ap: Vehicle, on_ground_s: float) -> str | None:
        """Why an armed vehicle landed `on_ground_s` ago disarms now (the STATUSTEXT), or
        None to stay armed."""

    # --- missions --------------------------------------------------------------------------
    @abstractmethod
    def mission_rules(self) -> MissionRules:
        """What its mission protocol takes: counts, item checks, a bad upload sequence."""

    def mission_download(self, ap: Vehicle, kind: MissionType, items: list[Item]) -> list[Item]:
        """The items a download returns (by default those stored)."""
        return items

    def mission_acceptance(self, ap: Vehicle) -> tuple[float, float]:
        """The default horizontal acceptance radius and the altitude acceptance (m)."""
        return 2.0, 0.8

    def mission_climb_down(self, ap: Vehicle, item_down_m: float) -> float:
        """The altitude (world down, m) a vehicle on the ground climbs to before an item
        whose altitude is `item_down_m`."""
        return item_down_m

    def mission_return(self, ap: Vehicle) -> None:
        """A NAV_RETURN_TO_LAUNCH item: by default the return mode."""
        ap.set_mode(self.rtl_mode)

    def mission_reached_text(self, seq: int) -> str | None:
        """A STATUSTEXT when an item is reached (by default none)."""
        return None

    def mission_finished_text(self, ap: Vehicle) -> str | None:
        """A STATUSTEXT after the last item (by default none)."""
        return None

    @abstractmethod
    def mission_start(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_MISSION_START."""

    def fence_check(self, ap: Vehicle) -> None:
        """Checked every step while armed: a geofence breach and its action (default none)."""
        return

    def guided_item(self, ap: Vehicle, msg: Any, channel: int) -> bool:
        """A MISSION_ITEM_INT with current = 2 (ArduPilot's "fly here" outside any transfer):
        True if handled; by default it is an ordinary (unexpected) item."""
        return False

    # --- flying to a place ---------------------------------------------------------------------
    @abstractmethod
    def reposition(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_DO_REPOSITION (reposition.py)."""

    def orbit(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_DO_ORBIT (orbit.py); by default not supported (ArduCopter has none)."""
        return Result.UNSUPPORTED

    # --- streams and parameters ------------------------------------------------------------
    def request_data_stream(self, ap: Vehicle, channel: int, stream_id: int, rate_hz: float,
                            start: bool) -> None:
        """The legacy REQUEST_DATA_STREAM: by default its groups (streams.py) on that channel
        at that rate (0 or stop: off)."""
        groups = (list(DATA_STREAM_GROUPS) if stream_id == mavlink.MAV_DATA_STREAM_ALL
                  else [stream_id])
        streams = ap.channel_streams(channel)
        for g in groups:
            for mid in DATA_STREAM_GROUPS.get(g, ()):
                if not start or rate_hz <= 0:
                    streams.set_interval(mid, -1.0 if not start else None, ap.t_s)
                else:
                    streams.set_interval(mid, 1.0 / rate_hz, ap.t_s)

    def param_changed(self, ap: Vehicle, name: str) -> None:
        """After an accepted PARAM_SET (by default nothing more)."""
        return

    # --- failures --------------------------------------------------------------------------
    def inject_failure(self, ap: Vehicle, cmd: Command) -> Result:
        """MAV_CMD_INJECT_FAILURE (failures.py); by default not supported (ArduCopter's
        faults are SIM_* parameters)."""
        return Result.UNSUPPORTED
