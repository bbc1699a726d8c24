"""One simulated autopilot: a sans-I/O state machine (MAVLink messages in, messages out).

`handle(msg, channel, t_s)` takes one decoded pymavlink message that arrived on a channel
(`Channel.GCS` or `Channel.API`); `step(t_s, state)` runs the flight logic and the telemetry
streams at the world's simulated time. Outgoing messages are queued in `outbox` as
(channel, OutMsg) pairs, channel ALL_CHANNELS for every channel; the I/O adapter drains it. What the
vehicle asks its motors and loops to do is left in `control`, which the world feeds to the
vehicle model. Nothing here touches a socket or a clock.

Frames: the world is NED about the fleet's home; `state.pos_ned_m` is in that world frame.
LOCAL_POSITION_NED and local setpoints are relative to this vehicle's boot position (its own
EKF origin, as on a real PX4).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.latch import LATCH_REPORT_NAME, MAV_CMD_LATCH, LatchAction
from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from vehicle_sim.autopilot.modes import COPTER_ARMABLE, COPTER_NAV, PX4_MANUAL_MODES, PX4_NAV, Nav
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.autopilot.setpoint import Setpoint, SetpointError, parse_local_ned
from vehicle_sim.autopilot.streams import DATA_STREAM_GROUPS, STREAMABLE, ChannelStreams
from vehicle_sim.channels import ALL_CHANNELS
from vehicle_sim.codec import OutMsg

#: Control rate of the autopilot's outer loops (and the finest telemetry interval).
CONTROL_RATE_HZ = 50.0
#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming (MAVLink convention).
FORCE_ARM_MAGIC = 21196
#: PX4 streams setpoints must beat (s): a gap longer than this breaks the >2 Hz stream.
OFFBOARD_MIN_RATE_GAP_S = 0.5
#: Altitude above the ground (m) at which a vehicle counts as airborne.
AIRBORNE_ALT_M = 0.3
#: How long (s) on the ground, armed and not climbing, before a touchdown is detected.
LAND_DETECT_S = 0.5
#: Fraction of the velocity loop's saturation used to brake onto a position target.
BRAKE_FRACTION = 0.6
PX4_FLIGHT_SW_VERSION = (1 << 24) | (15 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
COPTER_FLIGHT_SW_VERSION = (4 << 24) | (5 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_OFFICIAL
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_AHRS
    | mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
)
PREARM = mavlink.MAV_SYS_STATUS_PREARM_CHECK
BATTERY_CELLS = 4
BATTERY_FULL_CELL_V = 4.15
BATTERY_DRAIN_PCT_S = 0.02  # while armed: 100 % lasts 83 minutes
UINT16_MAX = 0xFFFF
#: PX4 modes it arms in here (the manual ones need RC; LAND and RTL refuse).
PX4_ARMABLE = frozenset(
    {PX4Mode.HOLD, PX4Mode.TAKEOFF, PX4Mode.READY, PX4Mode.OFFBOARD, PX4Mode.MISSION}
)



class Result(int, Enum):
    """MAV_RESULT values the autopilot answers with."""

    ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink.MAV_RESULT_FAILED


class WorldAccess(Protocol):
    """What an autopilot asks of the world that simulates it."""

    def latch_command(self, row: int, mate_sysid: int,
                      action: LatchAction) -> tuple[bool, str]: ...

    def geodetic(self, row: int) -> tuple[float, float, float]: ...

    def model_param(self, field_name: str) -> float: ...

    def set_model_param(self, field_name: str, value: float) -> None: ...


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


@dataclass
class Command:
    """A COMMAND_LONG or COMMAND_INT, with params 5-7 as floats (lat/lon in degrees)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    src_system: int
    src_component: int
    channel: int
    is_int: bool = False


@dataclass
class AutopilotConfig:
    sysid: int
    row: int
    personality: AutopilotKind
    boot_pos_ned_m: tuple[float, float, float]
    home_geodetic: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL (boot position)
    unix_epoch_at_start_s: float = 1.7e9
    channel_count: int = 2
    control_rate_hz: float = CONTROL_RATE_HZ
    latch: bool = True  # False: no latch, its command UNSUPPORTED (as on a stock PX4)


class Autopilot:
    """PX4-style (or ArduCopter-style) flight logic and MAVLink endpoint of one vehicle."""

    def __init__(self, config: AutopilotConfig, world: WorldAccess) -> None:
        self.cfg = config
        self.sysid = config.sysid
        self.row = config.row
        self.personality = config.personality
        self.px4 = config.personality is AutopilotKind.PX4
        self.world = world
        self.outbox: list[tuple[int, OutMsg]] = []
        self.control = Control()
        self.params = ParamStore(
            config.personality, config.sysid, world.model_param, world.set_model_param
        )
        dt = 1.0 / config.control_rate_hz
        self.streams = [ChannelStreams(dt) for _ in range(config.channel_count)]
        if not config.latch:  # no latch, no LATCH report
            for streams in self.streams:
                streams.set_interval(mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT, 0.0, 0.0)
        self.boot = config.boot_pos_ned_m
        self.home_geodetic = config.home_geodetic
        self.home_ned_m = config.boot_pos_ned_m
        # Flight state.
        self.mode: PX4Mode | CopterMode = PX4Mode.HOLD if self.px4 else CopterMode.STABILIZE
        self.nav = self._nav_of(self.mode)
        self.armed = False
        self.landed = True
        self.took_off_since_arming = False
        self.ground_since_s: float | None = None
        self.terminated = False
        self.hold_ne_m: tuple[float, float] | None = None
        self.hold_down_m: float | None = None
        self.down_sp_m: float | None = None  # smoothed altitude target
        self.yaw_sp_rad = 0.0
        self.takeoff_down_m = 0.0
        self.rtl_phase = 0
        self.setpoint: Setpoint | None = None
        self.setpoint_rejects = 0
        self.last_setpoint_s = -math.inf
        self.battery_pct = 100.0
        self.latch_leader = self.sysid
        self.comm_errors = 0  # set by the I/O adapter: datagrams/frames dropped on receive
        self.t_s = 0.0
        self.state = VehicleState(list(self.boot), [0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, True)
        self._last_step_s: float | None = None
        self._tick_cache: dict[int, OutMsg] = {}
        self._handlers: dict[str, Callable[[Any, int], None]] = {
            "HEARTBEAT": self._on_heartbeat,
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "SET_MODE": self._on_set_mode,
            "PARAM_REQUEST_LIST": self._on_param_request_list,
            "PARAM_REQUEST_READ": self._on_param_request_read,
            "PARAM_SET": self._on_param_set,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "TIMESYNC": self._on_timesync,
            "PING": self._on_ping,
        }
        self._commands: dict[int, Callable[[Command], Result]] = {
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm_disarm,
            mavlink.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            mavlink.MAV_CMD_NAV_LAND: self._cmd_land,
            mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: self._cmd_rtl,
            mavlink.MAV_CMD_DO_SET_MODE: self._cmd_set_mode,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: self._cmd_set_message_interval,
            mavlink.MAV_CMD_GET_MESSAGE_INTERVAL: self._cmd_get_message_interval,
            mavlink.MAV_CMD_REQUEST_MESSAGE: self._cmd_request_message,
            mavlink.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home_position,
            mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: self._cmd_request_capabilities,
            mavlink.MAV_CMD_DO_FLIGHTTERMINATION: self._cmd_flight_termination,
            MAV_CMD_LATCH: self._cmd_latch,
        }
        if not config.latch:
            del self._commands[MAV_CMD_LATCH]
        self._requested: list[tuple[int, OutMsg]] = []
        M = mavlink
        self._builders: dict[int, Callable[[], OutMsg]] = {
            M.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position_int,
            M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_ned,
            M.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            M.MAVLINK_MSG_ID_NAMED_VALUE_INT: self._latch_report,
            M.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            M.MAVLINK_MSG_ID_SYSTEM_TIME: self._system_time,
            M.MAVLINK_MSG_ID_GPS_RAW_INT: self._gps_raw_int,
            M.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            M.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            M.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
        }

    # ==========================================================================================
    # Inputs
    # ==========================================================================================
    def handle(self, msg: Any, channel: int, t_s: float) -> None:
        """Process one message received on a channel."""
        self.t_s = t_s
        handler = self._handlers.get(msg.get_type())
        if handler is not None:
            handler(msg, channel)

    def _for_me(self, target_system: int, target_component: int) -> bool:
        return target_system in (0, self.sysid) and target_component in (
            0,
            mavlink.MAV_COMP_ID_AUTOPILOT1,
        )

    def _on_heartbeat(self, msg: Any, channel: int) -> None:
        pass  # a ground station's presence; no data-link-loss failsafe is simulated

    # --- commands ------------------------------------------------------------------------------
    def _on_command_long(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                  msg.param7)
        self._run_command(
            Command(msg.command, params, msg.get_srcSystem(), msg.get_srcComponent(), channel)
        )

    def _on_command_int(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7,
                  msg.z)
        self._run_command(
            Command(msg.command, params, msg.get_srcSystem(), msg.get_srcComponent(), channel,
                    is_int=True)
        )

    def _run_command(self, cmd: Command) -> None:
        handler = self._commands.get(cmd.command)
        result = Result.UNSUPPORTED if handler is None else handler(cmd)
        self._send(
            cmd.channel,
            OutMsg(mavlink.MAVLink_command_ack_message, cmd.command, int(result), 0, 0,
                   cmd.src_system, cmd.src_component),
        )
        self._flush_requested()

    def _cmd_arm_disarm(self, cmd: Command) -> Result:
        p1, p2 = cmd.params[0], cmd.params[1]
        force = p2 == FORCE_ARM_MAGIC
        if p1 == 1.0:
            return self._arm(force)
        if p1 == 0.0:
            return self._disarm(force)
        return Result.DENIED

    def _arm(self, force: bool) -> Result:
        if self.armed:
            return Result.ACCEPTED
        # Forcing skips the pre-arm checks, never a flight termination (it lasts until reboot).
        reason = self.prearm_failure() if not force or self.terminated else None
        if reason is not None:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, reason)
            return Result.DENIED if self.px4 else Result.FAILED
        self.armed = True
        self.took_off_since_arming = False
        self.ground_since_s = self.t_s
        self.home_ned_m = (self.state.pos_ned_m[0], self.state.pos_ned_m[1],
                           self.state.pos_ned_m[2])
        self.home_geodetic = self.world.geodetic(self.row)
        self.yaw_sp_rad = self.state.att_rad[2]
        self._enter_nav(self.nav)
        self.statustext(mavlink.MAV_SEVERITY_INFO,
                        "Armed by external command" if self.px4 else "Arming motors")
        self._emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        return Result.ACCEPTED

    def prearm_failure(self) -> str | None:
        """Why the vehicle refuses to arm now, or None (also the SYS_STATUS pre-arm bit)."""
        reason: str | None = None
        if self.terminated:
            reason = "Arming denied: flight termination active"
        elif not self.px4:
            if self.mode not in COPTER_ARMABLE:
                reason = "Arm: Mode not armable"
        elif int(self.params.get("COM_RC_IN_MODE")) != 4:
            reason = "Preflight Fail: No manual control input"
        elif self.mode is PX4Mode.OFFBOARD and not self._offboard_signal_ok():
            reason = "Arming denied: offboard control signal lost"
        elif self.mode not in PX4_ARMABLE:
            reason = "Arming denied: not possible in this flight mode"
        return reason

    def _disarm(self, force: bool, reason: str | None = None) -> Result:
        if not self.armed:
            return Result.ACCEPTED
        if not force and not self.landed:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return Result.DENIED if self.px4 else Result.FAILED
        self.armed = False
        self.statustext(mavlink.MAV_SEVERITY_INFO,
                        reason or ("Disarmed by external command" if self.px4
                                   else "Disarming motors"))
        self._emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        return Result.ACCEPTED

    def _cmd_takeoff(self, cmd: Command) -> Result:
        home_alt = self.home_geodetic[2]
        p7 = cmd.params[6]
        if self.px4:
            rel = p7 - home_alt if math.isfinite(p7) else math.nan
            if not (math.isfinite(rel) and rel > 0.0):
                rel = self.params.get("MIS_TAKEOFF_ALT")
            self.takeoff_down_m = self.home_ned_m[2] - rel
            self._set_mode(PX4Mode.TAKEOFF)
            return Result.ACCEPTED
        # ArduCopter: only in GUIDED, armed and landed; param7 is the relative altitude.
        if self.mode is not CopterMode.GUIDED or not self.armed:
            self.statustext(mavlink.MAV_SEVERITY_WARNING,
                            "Takeoff: need GUIDED mode and armed motors")
            return Result.FAILED
        if not self.landed:
            return Result.FAILED
        if not (math.isfinite(p7) and 0.0 < p7 < 10_000.0):
            return Result.DENIED
        self.takeoff_down_m = self.state.pos_ned_m[2] - p7
        self.nav = Nav.TAKEOFF
        self._enter_nav(Nav.TAKEOFF)
        return Result.ACCEPTED

    def _cmd_land(self, cmd: Command) -> Result:
        return self._request_mode(PX4Mode.LAND if self.px4 else CopterMode.LAND)

    def _cmd_rtl(self, cmd: Command) -> Result:
        return self._request_mode(PX4Mode.RTL if self.px4 else CopterMode.RTL)

    def _cmd_set_mode(self, cmd: Command) -> Result:
        base, main, sub = cmd.params[0], cmd.params[1], cmd.params[2]
        if not all(math.isfinite(v) for v in (base, main, sub)):
            return Result.DENIED
        if not int(base) & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Result.UNSUPPORTED
        mode: PX4Mode | CopterMode | None
        if self.px4:
            mode = PX4Mode.from_main_sub(int(main), int(sub))
        else:
            mode = CopterMode.from_number(int(main))
        if mode is None:
            return Result.DENIED if self.px4 else Result.FAILED
        return self._request_mode(mode)

    def _on_set_mode(self, msg: Any, channel: int) -> None:
        if msg.target_system != self.sysid:
            return
        if not msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return
        mode: PX4Mode | CopterMode | None
        if self.px4:
            mode = PX4Mode.from_custom_mode(msg.custom_mode)
        else:
            mode = CopterMode.from_number(msg.custom_mode)
        if mode is not None:
            self._request_mode(mode)

    def _request_mode(self, mode: PX4Mode | CopterMode) -> Result:
        """A mode change asked by a ground station: checks, then the switch."""
        if mode == self.mode and mode is not PX4Mode.TAKEOFF:
            return Result.ACCEPTED
        if isinstance(mode, PX4Mode):
            if mode in PX4_MANUAL_MODES and int(self.params.get("COM_RC_IN_MODE")) == 4:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                "Switching to this mode is not possible: no manual control")
                return Result.DENIED
            if mode is PX4Mode.OFFBOARD and not self._offboard_signal_ok():
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                "Switching to Offboard is currently not possible")
                return Result.DENIED
            if mode is PX4Mode.MISSION:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Mission mode: no mission")
                return Result.DENIED
            if mode is PX4Mode.TAKEOFF:
                self.takeoff_down_m = self.home_ned_m[2] - self.params.get("MIS_TAKEOFF_ALT")
        self._set_mode(mode)
        return Result.ACCEPTED

    def _set_mode(self, mode: PX4Mode | CopterMode) -> None:
        changed = mode != self.mode
        self.mode = mode
        nav = self._nav_of(mode)
        if nav is Nav.GUIDED:
            self.setpoint = None
        self.nav = nav
        self._enter_nav(nav)
        if changed:
            self._emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)

    def _nav_of(self, mode: PX4Mode | CopterMode) -> Nav:
        if isinstance(mode, PX4Mode):
            return PX4_NAV[mode]
        return COPTER_NAV[mode]

    def _enter_nav(self, nav: Nav) -> None:
        s = self.state
        self.hold_ne_m = self._stopping_point()
        self.hold_down_m = s.pos_ned_m[2]
        self.down_sp_m = s.pos_ned_m[2]
        self.yaw_sp_rad = s.att_rad[2]
        self.rtl_phase = 0

    def _stopping_point(self) -> tuple[float, float]:
        """Where the vehicle can stop, braking at BRAKE_FRACTION of the velocity loop limit."""
        s = self.state
        vn, ve = s.vel_ned_m_s[0], s.vel_ned_m_s[1]
        speed = math.hypot(vn, ve)
        if speed < 1e-3:
            return s.pos_ned_m[0], s.pos_ned_m[1]
        brake = BRAKE_FRACTION * self.world.model_param("u_max_m_s2")
        d = speed * speed / (2.0 * max(brake, 1e-3))
        return s.pos_ned_m[0] + vn / speed * d, s.pos_ned_m[1] + ve / speed * d

    def _cmd_flight_termination(self, cmd: Command) -> Result:
        if cmd.params[0] > 0.5:
            self.terminate("Flight termination by external command")
        return Result.ACCEPTED

    def terminate(self, reason: str) -> None:
        """Flight termination: cut the motors at once (the vehicle falls) and refuse to arm
        again, forced or not, until reboot (as PX4)."""
        self.terminated = True
        self.cut_motors(reason)

    def cut_motors(self, reason: str) -> None:
        """Disarm at once, in the air too (the vehicle falls)."""
        if self.armed:
            self.armed = False
            self._emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        self.statustext(mavlink.MAV_SEVERITY_EMERGENCY, reason)

    def _cmd_latch(self, cmd: Command) -> Result:
        mate, action = cmd.params[0], cmd.params[1]
        if not (math.isfinite(mate) and math.isfinite(action)) or action not in set(LatchAction):
            return Result.DENIED
        if mate != int(mate) or not 1 <= mate <= 254:
            return Result.DENIED
        ok, text = self.world.latch_command(self.row, int(mate), LatchAction(int(action)))
        if text:
            self.statustext(mavlink.MAV_SEVERITY_INFO if ok else mavlink.MAV_SEVERITY_WARNING,
                            text)
        return Result.ACCEPTED if ok else Result.DENIED

    # --- message intervals ---------------------------------------------------------------------
    def _cmd_set_message_interval(self, cmd: Command) -> Result:
        msg_id, interval_us = cmd.params[0], cmd.params[1]
        if not (math.isfinite(msg_id) and math.isfinite(interval_us)):
            return Result.DENIED
        mid = int(msg_id)
        if mid not in STREAMABLE:
            return Result.UNSUPPORTED
        if interval_us == 0:
            interval: float | None = None
        elif interval_us < 0:
            interval = -1.0
        else:
            interval = interval_us * 1e-6
        self._streams(cmd.channel).set_interval(mid, interval, self.t_s)
        return Result.ACCEPTED

    def _cmd_get_message_interval(self, cmd: Command) -> Result:
        msg_id = cmd.params[0]
        if not math.isfinite(msg_id):
            return Result.DENIED
        mid = int(msg_id)
        if mid not in STREAMABLE:
            return Result.UNSUPPORTED
        self._send(cmd.channel, OutMsg(mavlink.MAVLink_message_interval_message, mid,
                                    self._streams(cmd.channel).interval_us(mid)))
        return Result.ACCEPTED

    def _cmd_request_message(self, cmd: Command) -> Result:
        msg_id = cmd.params[0]
        if not math.isfinite(msg_id):
            return Result.DENIED
        mid = int(msg_id)
        if mid == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            self._requested.append((cmd.channel, self._autopilot_version()))
            return Result.ACCEPTED
        if mid in STREAMABLE:
            self._requested.append((cmd.channel, self._build(mid)))
            return Result.ACCEPTED
        return Result.UNSUPPORTED

    def _cmd_get_home_position(self, cmd: Command) -> Result:
        self._requested.append(
            (cmd.channel, self._build(mavlink.MAVLINK_MSG_ID_HOME_POSITION))
        )
        return Result.ACCEPTED

    def _cmd_request_capabilities(self, cmd: Command) -> Result:
        self._requested.append((cmd.channel, self._autopilot_version()))
        return Result.ACCEPTED

    def _flush_requested(self) -> None:
        """Messages a command asked for go out after its COMMAND_ACK (as PX4 does)."""
        if self._requested:
            self.outbox.extend(self._requested)
            self._requested = []

    def _on_request_data_stream(self, msg: Any, channel: int) -> None:
        if msg.target_system not in (0, self.sysid):
            return
        rate = msg.req_message_rate
        groups = (
            list(DATA_STREAM_GROUPS)
            if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL
            else [msg.req_stream_id]
        )
        streams = self._streams(channel)
        for g in groups:
            for mid in DATA_STREAM_GROUPS.get(g, ()):
                if not msg.start_stop or rate <= 0:
                    streams.set_interval(mid, -1.0 if not msg.start_stop else None, self.t_s)
                else:
                    streams.set_interval(mid, 1.0 / rate, self.t_s)

    def _streams(self, channel: int) -> ChannelStreams:
        return self.streams[channel if 0 <= channel < len(self.streams) else 0]

    # --- time sync, ping -----------------------------------------------------------------------
    def _on_timesync(self, msg: Any, channel: int) -> None:
        if msg.tc1 != 0:
            return
        self._send(channel, OutMsg(mavlink.MAVLink_timesync_message, self._time_ns(), msg.ts1))

    def _on_ping(self, msg: Any, channel: int) -> None:
        if msg.target_system != 0:
            return
        self._send(channel, OutMsg(mavlink.MAVLink_ping_message, msg.time_usec, msg.seq,
                                msg.get_srcSystem(), msg.get_srcComponent()))

    def _time_ns(self) -> int:
        return int(self.t_s * 1e9)

    # --- parameters ----------------------------------------------------------------------------
    def _param_value(self, index: int) -> OutMsg:
        spec = self.params.specs[index]
        value = self.params.encode_value(spec, self.params.get(spec.name))
        return OutMsg(mavlink.MAVLink_param_value_message, spec.name.encode("ascii"), value,
                      spec.param_type, len(self.params), index)

    def _on_param_request_list(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        for i in range(len(self.params)):
            self._send(channel, self._param_value(i))

    def _on_param_request_read(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        index = msg.param_index
        if index < 0:
            name = _param_name(msg.param_id)
            if self.params.spec(name) is None:
                return
            index = self.params.index(name)
        if not 0 <= index < len(self.params):
            return
        self._send(channel, self._param_value(index))

    def _on_param_set(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        name = _param_name(msg.param_id)
        spec = self.params.spec(name)
        if spec is None:
            return
        value = self.params.decode_value(spec, msg.param_value, msg.param_type)
        error = self.params.set(name, value)
        index = self.params.index(name)
        if error is not None:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"Param set refused: {error}")
            self._send(channel, self._param_value(index))
            return
        self._send(ALL_CHANNELS, self._param_value(index))

    # --- setpoints -----------------------------------------------------------------------------
    def _on_set_position_target_local_ned(self, msg: Any, channel: int) -> None:
        if not self._for_me(msg.target_system, msg.target_component):
            return
        if not self.px4 and self.mode is not CopterMode.GUIDED:
            return  # ArduCopter takes setpoints in GUIDED only
        s = self.state
        local = (s.pos_ned_m[0] - self.boot[0], s.pos_ned_m[1] - self.boot[1],
                 s.pos_ned_m[2] - self.boot[2])
        try:
            sp = parse_local_ned(
                self.personality, t_s=self.t_s, frame=msg.coordinate_frame,
                type_mask=msg.type_mask, pos=(msg.x, msg.y, msg.z), vel=(msg.vx, msg.vy, msg.vz),
                acc=(msg.afx, msg.afy, msg.afz), yaw=msg.yaw, yaw_rate=msg.yaw_rate,
                yaw_now_rad=s.att_rad[2], pos_now_local_m=local,
            )
        except SetpointError:
            self.setpoint_rejects += 1
            if not self.px4:  # ArduCopter: an unusable target stops the vehicle
                self.setpoint = None
                self._enter_nav(Nav.GUIDED)
            return
        self.last_setpoint_s = self.t_s
        self.setpoint = sp

    def _offboard_signal_ok(self) -> bool:
        """PX4's offboard signal check: a setpoint within COM_OF_LOSS_T (and, here, within the
        0.5 s that a > 2 Hz stream needs)."""
        age = self.t_s - self.last_setpoint_s
        return age <= min(self.params.get("COM_OF_LOSS_T"), OFFBOARD_MIN_RATE_GAP_S) + 1e-9

    # ==========================================================================================
    # World notifications
    # ==========================================================================================
    def on_latch_change(self, leader_sysid: int, text: str) -> None:
        self.latch_leader = leader_sysid
        if text:
            self.statustext(mavlink.MAV_SEVERITY_NOTICE, text)
        self._emit_now(mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT)

    def on_collision(self, other_sysid: int, distance_m: float, stop: bool) -> None:
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                        f"Collision with vehicle {other_sysid} at {distance_m:.2f} m")
        if stop:
            self.terminate("Collision: motors stopped")

    # ==========================================================================================
    # The step: flight logic, then telemetry
    # ==========================================================================================
    def step(self, t_s: float, state: VehicleState) -> None:
        dt = 0.0 if self._last_step_s is None else max(t_s - self._last_step_s, 0.0)
        self._last_step_s = t_s
        self.t_s = t_s
        self.state = state
        self._update_landed(t_s, state)
        self._failsafes(t_s)
        self._auto_disarm(t_s)
        self._control(dt, state)
        if self.armed:
            self.battery_pct = max(self.battery_pct - BATTERY_DRAIN_PCT_S * dt, 0.0)
        self._telemetry(t_s)

    # --- landed state --------------------------------------------------------------------------
    def _update_landed(self, t_s: float, s: VehicleState) -> None:
        if not self.armed:
            self.landed = s.on_ground or (self.landed and -s.pos_ned_m[2] < AIRBORNE_ALT_M)
            if not s.on_ground:
                self.ground_since_s = None
            elif self.ground_since_s is None:
                self.ground_since_s = t_s
            return
        if self.landed:
            if -s.pos_ned_m[2] > AIRBORNE_ALT_M:
                self.landed = False
                self.took_off_since_arming = True
                self.ground_since_s = None
            return
        climbing = self.control.vel_d_m_s < -0.05 or (
            not math.isnan(self.control.down_m) and self.control.down_m < s.pos_ned_m[2] - 0.05
        )
        if s.on_ground and not climbing:
            if self.ground_since_s is None:
                self.ground_since_s = t_s
            elif t_s - self.ground_since_s >= LAND_DETECT_S:
                self.landed = True
                self.ground_since_s = t_s
                if self.nav in (Nav.LAND, Nav.RTL):
                    self.statustext(mavlink.MAV_SEVERITY_INFO, "Landing detected")
        else:
            self.ground_since_s = None

    def landed_state(self) -> int:
        if self.landed:
            if self.armed and self.nav is Nav.TAKEOFF:
                return int(mavlink.MAV_LANDED_STATE_TAKEOFF)
            return int(mavlink.MAV_LANDED_STATE_ON_GROUND)
        if self.nav is Nav.TAKEOFF:
            return int(mavlink.MAV_LANDED_STATE_TAKEOFF)
        if self.nav is Nav.LAND or (self.nav is Nav.RTL and self.rtl_phase == 2):
            return int(mavlink.MAV_LANDED_STATE_LANDING)
        return int(mavlink.MAV_LANDED_STATE_IN_AIR)

    # --- failsafes and auto-disarm -------------------------------------------------------------
    def _failsafes(self, t_s: float) -> None:
        if self.px4 and self.mode is PX4Mode.OFFBOARD:
            if t_s - self.last_setpoint_s > self.params.get("COM_OF_LOSS_T"):
                action = int(self.params.get("COM_OBL_RC_ACT"))
                if action == 3:
                    target, name = PX4Mode.RTL, "Return"
                elif action == 4:
                    target, name = PX4Mode.LAND, "Land"
                else:
                    target, name = PX4Mode.HOLD, "Hold"
                if action in (6, 7):
                    self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                    "Failsafe: offboard signal lost, disarming")
                    self._set_mode(PX4Mode.HOLD)
                    self.cut_motors("Failsafe: motors stopped")
                    return
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                f"Failsafe: offboard signal lost, {name} activated")
                self._set_mode(target)
        elif not self.px4 and self.mode is CopterMode.GUIDED and self.setpoint is not None:
            sp = self.setpoint
            if (
                sp.has_velocity_or_accel
                and sp.pos_ne_m is None
                and t_s - self.last_setpoint_s > self.params.get("GUID_TIMEOUT")
            ):
                self.setpoint = None
                self._enter_nav(Nav.GUIDED)

    def _auto_disarm(self, t_s: float) -> None:
        if not self.armed or not self.landed or self.ground_since_s is None:
            return
        on_ground_s = t_s - self.ground_since_s
        if self.px4:
            if self.took_off_since_arming:
                limit = self.params.get("COM_DISARM_LAND")
                text = "Disarmed by landing"
            else:
                limit = self.params.get("COM_DISARM_PRFLT")
                text = "Disarmed by auto preflight disarming"
            if self.nav is Nav.TAKEOFF or (self.nav is Nav.OFFBOARD and self._climb_asked()):
                return
            if limit > 0 and on_ground_s >= limit:
                self._disarm(True, text)
            return
        if self.nav in (Nav.LAND, Nav.RTL) and self.took_off_since_arming:
            self._disarm(True, "Disarming motors")  # ArduCopter disarms at touchdown in LAND
            return
        if self.nav is Nav.TAKEOFF:
            return
        limit = self.params.get("DISARM_DELAY")
        if limit > 0 and on_ground_s >= limit:
            self._disarm(True, "Disarming motors (auto disarm)")

    def _climb_asked(self) -> bool:
        c = self.control
        return c.vel_d_m_s < -0.05 or (
            not math.isnan(c.down_m) and c.down_m < self.state.pos_ned_m[2] - 0.05
        )

    # --- the controller ------------------------------------------------------------------------
    def _control(self, dt: float, s: VehicleState) -> None:
        c = self.control
        if not self.armed:
            c.motors_on = False
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
            c.down_m = math.nan
            c.vel_d_m_s = 0.0
            c.yaw_rad = s.att_rad[2]
            return
        c.motors_on = True
        nav = self.nav
        if nav is Nav.TAKEOFF:
            self._fly_takeoff(dt, s)
        elif nav is Nav.LAND:
            self._fly_land(s)
        elif nav is Nav.RTL:
            self._fly_rtl(dt, s)
        elif nav is Nav.OFFBOARD or (nav is Nav.GUIDED and self.setpoint is not None):
            self._fly_setpoint(dt, s)
        elif self.landed:
            self._ground_idle(s)
        else:
            self._fly_hold(dt, s)
        c.yaw_rad = self.yaw_sp_rad

    def _ground_idle(self, s: VehicleState) -> None:
        c = self.control
        c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
        c.down_m = math.nan
        c.vel_d_m_s = 0.5  # idle thrust: pressed onto the ground
        self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        self.hold_down_m = s.pos_ned_m[2]
        self.down_sp_m = s.pos_ned_m[2]

    def _speed_limits(self) -> tuple[float, float, float, float]:
        """(horizontal max, auto cruise, climb max, descent max) in m/s."""
        p = self.params
        if self.px4:
            return (p.get("MPC_XY_VEL_MAX"), p.get("MPC_XY_CRUISE"), p.get("MPC_Z_VEL_MAX_UP"),
                    p.get("MPC_Z_VEL_MAX_DN"))
        wp = p.get("WPNAV_SPEED") / 100.0
        return wp, wp, p.get("WPNAV_SPEED_UP") / 100.0, p.get("WPNAV_SPEED_DN") / 100.0

    def _xy_gain(self) -> float:
        return self.params.get("MPC_XY_P") if self.px4 else self.params.get("PSC_POSXY_P")

    def _toward(self, s: VehicleState, target: tuple[float, float], vmax: float,
                ff: tuple[float, float] = (0.0, 0.0)) -> None:
        """Horizontal position P loop with a square-root braking curve and a speed limit."""
        en, ee = target[0] - s.pos_ned_m[0], target[1] - s.pos_ned_m[1]
        d = math.hypot(en, ee)
        vn, ve = ff
        if d > 1e-6:
            brake = BRAKE_FRACTION * self.world.model_param("u_max_m_s2")
            v = min(self._xy_gain() * d, math.sqrt(2.0 * brake * d))
            vn += v * en / d
            ve += v * ee / d
        sp = math.hypot(vn, ve)
        if sp > vmax > 0:
            vn, ve = vn * vmax / sp, ve * vmax / sp
        c = self.control
        c.vel_ne_m_s[0], c.vel_ne_m_s[1] = vn, ve

    def _altitude_toward(self, goal_down_m: float, up_m_s: float, down_m_s: float,
                         dt: float) -> None:
        """Move the smoothed altitude target towards the goal at the climb/descent limits."""
        cur = self.down_sp_m if self.down_sp_m is not None else self.state.pos_ned_m[2]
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

    def _fly_hold(self, dt: float, s: VehicleState) -> None:
        vmax, _, up, dn = self._speed_limits()
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        if self.hold_down_m is None:
            self.hold_down_m = s.pos_ned_m[2]
        self._toward(s, self.hold_ne_m, vmax)
        self._altitude_toward(self.hold_down_m, up, dn, dt)

    def _fly_takeoff(self, dt: float, s: VehicleState) -> None:
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        vmax, _, up, dn = self._speed_limits()
        if self.px4:
            up = min(up, self.params.get("MPC_TKO_SPEED"))
        self._toward(s, self.hold_ne_m, vmax)
        self._altitude_toward(self.takeoff_down_m, up, dn, dt)
        if abs(s.pos_ned_m[2] - self.takeoff_down_m) < 0.1:
            self.hold_down_m = self.takeoff_down_m
            if self.px4:
                self.mode = PX4Mode.HOLD
                self.nav = Nav.HOLD
                self._emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
            else:
                self.nav = Nav.GUIDED
                self.setpoint = None

    def _fly_land(self, s: VehicleState) -> None:
        if self.hold_ne_m is None:
            self.hold_ne_m = (s.pos_ned_m[0], s.pos_ned_m[1])
        vmax = self._speed_limits()[0]
        self._toward(s, self.hold_ne_m, vmax)
        c = self.control
        c.down_m = math.nan
        if self.px4:
            c.vel_d_m_s = self.params.get("MPC_LAND_SPEED")
        else:
            high = -s.pos_ned_m[2] > 10.0
            c.vel_d_m_s = (self._speed_limits()[3] if high
                           else self.params.get("LAND_SPEED") / 100.0)
        if self.landed:
            self._ground_idle(s)

    def _fly_rtl(self, dt: float, s: VehicleState) -> None:
        vmax, cruise, up, dn = self._speed_limits()
        home = self.home_ned_m
        if self.px4:
            rtl_alt = self.params.get("RTL_RETURN_ALT")
        else:
            rtl_alt = self.params.get("RTL_ALT") / 100.0
        rtl_down = min(home[2] - rtl_alt, s.pos_ned_m[2]) if self.rtl_phase == 0 else None
        if self.rtl_phase == 0:
            if self.landed:
                self._ground_idle(s)
                return
            assert rtl_down is not None
            self.hold_down_m = rtl_down
            self.rtl_phase = 1 if abs(s.pos_ned_m[2] - rtl_down) < 0.5 else 0
            self._toward(s, self.hold_ne_m or (s.pos_ned_m[0], s.pos_ned_m[1]), vmax)
            self._altitude_toward(rtl_down, up, dn, dt)
            return
        if self.rtl_phase == 1:
            self._toward(s, (home[0], home[1]), cruise)
            self._altitude_toward(self.hold_down_m or s.pos_ned_m[2], up, dn, dt)
            if math.hypot(home[0] - s.pos_ned_m[0], home[1] - s.pos_ned_m[1]) < 0.5:
                self.rtl_phase = 2
                self.hold_ne_m = (home[0], home[1])
            return
        self._fly_land(s)

    def _fly_setpoint(self, dt: float, s: VehicleState) -> None:
        sp = self.setpoint
        vmax, _, up, dn = self._speed_limits()
        c = self.control
        if sp is None:  # OFFBOARD entered without one cannot happen; be safe
            self._fly_hold(dt, s)
            return
        b = self.boot
        if sp.pos_ne_m is not None:
            target = (sp.pos_ne_m[0] + b[0], sp.pos_ne_m[1] + b[1])
            self._toward(s, target, vmax, sp.vel_ne_m_s or (0.0, 0.0))
        elif sp.vel_ne_m_s is not None:
            vn, ve = sp.vel_ne_m_s
            speed = math.hypot(vn, ve)
            if speed > vmax > 0:
                vn, ve = vn * vmax / speed, ve * vmax / speed
            c.vel_ne_m_s[0], c.vel_ne_m_s[1] = vn, ve
        elif sp.acc_ne_m_s2 is not None:
            kv = max(self.world.model_param("kv_1_s"), 1e-6)
            c.vel_ne_m_s[0] = s.vel_ned_m_s[0] + sp.acc_ne_m_s2[0] / kv
            c.vel_ne_m_s[1] = s.vel_ned_m_s[1] + sp.acc_ne_m_s2[1] / kv
        else:
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0
        if sp.pos_d_m is not None:
            self._altitude_toward(sp.pos_d_m + b[2], up, dn, dt)
            if sp.vel_d_m_s is not None:
                c.vel_d_m_s += min(max(sp.vel_d_m_s, -up), dn)
            self.hold_down_m = sp.pos_d_m + b[2]
        elif sp.vel_d_m_s is not None:
            c.down_m = math.nan
            c.vel_d_m_s = min(max(sp.vel_d_m_s, -up), dn)
            self.down_sp_m = s.pos_ned_m[2]
        elif sp.acc_d_m_s2 is not None:
            kv = max(self.world.model_param("kv_alt_1_s"), 1e-6)
            c.down_m = math.nan
            c.vel_d_m_s = min(max(s.vel_ned_m_s[2] + sp.acc_d_m_s2 / kv, -up), dn)
            self.down_sp_m = s.pos_ned_m[2]
        else:
            if self.hold_down_m is None:
                self.hold_down_m = s.pos_ned_m[2]
            self._altitude_toward(self.hold_down_m, up, dn, dt)
        if self.landed and c.vel_d_m_s >= 0 and (
            math.isnan(c.down_m) or c.down_m >= s.pos_ned_m[2] - 0.05
        ):
            c.vel_ne_m_s[0] = c.vel_ne_m_s[1] = 0.0  # on the ground: no sliding
        if sp.yaw_rad is not None:
            self.yaw_sp_rad = sp.yaw_rad
        elif sp.yaw_rate_rad_s is not None:
            self.yaw_sp_rad = math.remainder(self.yaw_sp_rad + sp.yaw_rate_rad_s * dt,
                                             2.0 * math.pi)

    # ==========================================================================================
    # Outputs
    # ==========================================================================================
    def _send(self, channel: int, msg: OutMsg) -> None:
        self.outbox.append((channel, msg))

    def statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT on every channel (at most 50 characters, as MAVLink allows)."""
        raw = text.encode("ascii", "replace")[:50]
        self._send(ALL_CHANNELS, OutMsg(mavlink.MAVLink_statustext_message, severity, raw, 0, 0))

    def _emit_now(self, msg_id: int) -> None:
        self._send(ALL_CHANNELS, self._build(msg_id))

    def _telemetry(self, t_s: float) -> None:
        cache = self._tick_cache
        cache.clear()
        for channel, streams in enumerate(self.streams):
            if t_s + 1e-9 < streams.earliest_s:
                continue
            for mid in streams.due(t_s):
                m = cache.get(mid)
                if m is None:
                    m = cache[mid] = self._build(mid)
                self.outbox.append((channel, m))

    def base_mode(self) -> int:
        flags = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.nav in (Nav.HOLD, Nav.TAKEOFF, Nav.LAND, Nav.RTL, Nav.OFFBOARD, Nav.GUIDED):
            flags |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
            if self.px4:
                flags |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        else:
            flags |= mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            flags |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return int(flags)

    def custom_mode(self) -> int:
        if isinstance(self.mode, PX4Mode):
            return self.mode.custom_mode
        return int(self.mode)

    def _time_boot_ms(self) -> int:
        return int(self.t_s * 1000.0) & 0xFFFFFFFF

    def _build(self, mid: int) -> OutMsg:
        """Build one telemetry message from the current state."""
        return self._builders[mid]()

    def _heartbeat(self) -> OutMsg:
        M = mavlink
        if self.terminated:
            status = M.MAV_STATE_FLIGHT_TERMINATION
        else:
            status = M.MAV_STATE_ACTIVE if self.armed else M.MAV_STATE_STANDBY
        return OutMsg(M.MAVLink_heartbeat_message, M.MAV_TYPE_QUADROTOR,
                      self.personality.mav_autopilot, self.base_mode(), self.custom_mode(),
                      status, 3)

    def _global_position_int(self) -> OutMsg:
        lat, lon, alt = self.world.geodetic(self.row)
        s = self.state
        v = s.vel_ned_m_s
        return OutMsg(mavlink.MAVLink_global_position_int_message, self._time_boot_ms(),
                      _deg_e7(lat), _deg_e7(lon), _mm(alt), _mm(alt - self.home_geodetic[2]),
                      _cm(v[0]), _cm(v[1]), _cm(v[2]), _cdeg_heading(s.att_rad[2]))

    def _local_position_ned(self) -> OutMsg:
        s = self.state
        p, v, b = s.pos_ned_m, s.vel_ned_m_s, self.boot
        return OutMsg(mavlink.MAVLink_local_position_ned_message, self._time_boot_ms(),
                      p[0] - b[0], p[1] - b[1], p[2] - b[2], v[0], v[1], v[2])

    def _attitude(self) -> OutMsg:
        a, r = self.state.att_rad, self.state.rates_body_rad_s
        return OutMsg(mavlink.MAVLink_attitude_message, self._time_boot_ms(), a[0], a[1],
                      math.remainder(a[2], 2.0 * math.pi), r[0], r[1], r[2])

    def _latch_report(self) -> OutMsg:
        return OutMsg(mavlink.MAVLink_named_value_int_message, self._time_boot_ms(),
                      LATCH_REPORT_NAME.encode("ascii"), self.latch_leader)

    def _sys_status(self) -> OutMsg:
        health = SENSORS | (PREARM if self.prearm_failure() is None else 0)
        volts = self._battery_voltage_v()
        return OutMsg(mavlink.MAVLink_sys_status_message, SENSORS | PREARM, SENSORS | PREARM,
                      health, 200, round(volts * 1000), -1, round(self.battery_pct), 0,
                      min(self.comm_errors, UINT16_MAX), 0, 0, 0, 0, 0, 0, 0)

    def _extended_sys_state(self) -> OutMsg:
        return OutMsg(mavlink.MAVLink_extended_sys_state_message,
                      mavlink.MAV_VTOL_STATE_UNDEFINED, self.landed_state())

    def _system_time(self) -> OutMsg:
        unix_us = int((self.cfg.unix_epoch_at_start_s + self.t_s) * 1e6)
        return OutMsg(mavlink.MAVLink_system_time_message, unix_us, self._time_boot_ms())

    def _gps_raw_int(self) -> OutMsg:
        lat, lon, alt = self.world.geodetic(self.row)
        v = self.state.vel_ned_m_s
        ground_speed = math.hypot(v[0], v[1])
        cog = _cdeg_heading(math.atan2(v[1], v[0])) if ground_speed > 0.1 else UINT16_MAX
        return OutMsg(mavlink.MAVLink_gps_raw_int_message, int(self.t_s * 1e6),
                      mavlink.GPS_FIX_TYPE_3D_FIX, _deg_e7(lat), _deg_e7(lon), _mm(alt), 70, 100,
                      _cm(ground_speed), cog, 12, _mm(alt), 300, 500, 50, 0, 0)

    def _battery_status(self) -> OutMsg:
        M = mavlink
        cell_mv = round(self._battery_voltage_v() / BATTERY_CELLS * 1000)
        cells = [cell_mv] * BATTERY_CELLS + [UINT16_MAX] * (10 - BATTERY_CELLS)
        return OutMsg(M.MAVLink_battery_status_message, 0, M.MAV_BATTERY_FUNCTION_ALL,
                      M.MAV_BATTERY_TYPE_LIPO, 2500, cells, -1, -1, -1,
                      round(self.battery_pct), 0, M.MAV_BATTERY_CHARGE_STATE_OK,
                      [0, 0, 0, 0], 0, 0)

    def _home_position(self) -> OutMsg:
        lat, lon, alt = self.home_geodetic
        h, b = self.home_ned_m, self.boot
        return OutMsg(mavlink.MAVLink_home_position_message, _deg_e7(lat), _deg_e7(lon),
                      _mm(alt), h[0] - b[0], h[1] - b[1], h[2] - b[2], [1.0, 0.0, 0.0, 0.0],
                      0.0, 0.0, 0.0, int(self.t_s * 1e6))

    def _attitude_quaternion(self) -> OutMsg:
        q = _quaternion(self.state.att_rad)
        r = self.state.rates_body_rad_s
        return OutMsg(mavlink.MAVLink_attitude_quaternion_message, self._time_boot_ms(), *q,
                      r[0], r[1], r[2], [0.0, 0.0, 0.0, 0.0])

    def _vfr_hud(self) -> OutMsg:
        v = self.state.vel_ned_m_s
        speed = math.hypot(v[0], v[1])
        heading = round(math.degrees(self.state.att_rad[2])) % 360
        throttle = 50 if self.armed else 0
        return OutMsg(mavlink.MAVLink_vfr_hud_message, speed, speed, heading, throttle,
                      self.world.geodetic(self.row)[2], -v[2])

    def _battery_voltage_v(self) -> float:
        return BATTERY_CELLS * (3.5 + (BATTERY_FULL_CELL_V - 3.5) * self.battery_pct / 100.0)

    def _autopilot_version(self) -> OutMsg:
        M = mavlink
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT)
        if self.px4:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            version = PX4_FLIGHT_SW_VERSION
        else:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            version = COPTER_FLIGHT_SW_VERSION
        uid = 0x4C494E4B00000000 | self.sysid  # "LINK" + sysid
        return OutMsg(M.MAVLink_autopilot_version_message, caps, version, 0, 0, 0,
                      [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


def _param_name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


def _deg_e7(deg: float) -> int:
    return max(min(round(deg * 1e7), 2**31 - 1), -(2**31))


def _mm(m: float) -> int:
    return max(min(round(m * 1000.0), 2**31 - 1), -(2**31))


def _cm(m_s: float) -> int:
    return max(min(round(m_s * 100.0), 32767), -32768)


def _cdeg_heading(yaw_rad: float) -> int:
    return round(math.degrees(yaw_rad) * 100.0) % 36000


def _quaternion(att: list[float]) -> tuple[float, float, float, float]:
    cr, sr = math.cos(att[0] / 2), math.sin(att[0] / 2)
    cp, sp = math.cos(att[1] / 2), math.sin(att[1] / 2)
    cy, sy = math.cos(att[2] / 2), math.sin(att[2] / 2)
    return (cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy)
