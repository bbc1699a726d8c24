"""One simulated autopilot: a sans-I/O state machine (MAVLink messages in, messages out).

`handle(msg, channel, t_s)` takes one decoded pymavlink message that arrived on a channel
(`Channel.GCS` or `Channel.API`); `step(t_s, state)` runs the flight logic and the telemetry
streams at the world's simulated time. Outgoing messages are queued in `outbox` as
(channel, OutMsg) pairs, channel ALL_CHANNELS for every channel; the I/O adapter drains it.
What the vehicle asks its motors and loops to do is left in `control`, which the world feeds
to the vehicle model. Nothing here touches a socket or a clock.

The `Autopilot` holds the vehicle's state (mode, navigation state, armed, landed, home,
setpoint...) and the rules every firmware shares (arming, mode switches, landing detection,
termination). The rest is delegated: what differs between PX4 and ArduCopter to its
`Personality` (personality.py, px4.py, ardupilot.py), received messages to messages.py and
commands.py, the flying to the `PositionController` (controller.py) in the states of
navigation.py, the telemetry to telemetry.py.

Frames: the world is NED about the fleet's home; `state.pos_ned_m` is in that world frame.
LOCAL_POSITION_NED and local setpoints are relative to this vehicle's boot position (its own
EKF origin, as on a real PX4).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot import commands, messages, readiness, telemetry
from vehicle_sim.autopilot.command_types import Command, Result
from vehicle_sim.autopilot.controller import FlightLimits, PositionController
from vehicle_sim.autopilot.failures import motors_stopped, restores_link
from vehicle_sim.autopilot.geofence import Fence
from vehicle_sim.autopilot.mission import MissionProtocol
from vehicle_sim.autopilot.mission_flight import MissionNavigator
from vehicle_sim.autopilot.mission_items import MissionType
from vehicle_sim.autopilot.navigation import ENTRY, Nav, NavEvent, NavState
from vehicle_sim.autopilot.params import ParamStore
from vehicle_sim.autopilot.personality import Mode, Personality
from vehicle_sim.autopilot.setpoint import Setpoint
from vehicle_sim.autopilot.state import Control, Failures, Readiness, VehicleState, WorldAccess
from vehicle_sim.autopilot.streams import ChannelStreams
from vehicle_sim.channels import ALL_CHANNELS
from vehicle_sim.codec import OutMsg

__all__ = [
    "CONTROL_RATE_HZ",
    "Autopilot",
    "AutopilotConfig",
    "Control",
    "VehicleState",
    "WorldAccess",
]

#: How many other systems' components a channel remembers (hostile input cannot grow it).
MAX_SEEN_COMPONENTS = 16
#: Control rate of the autopilot's outer loops (and the finest telemetry interval).
CONTROL_RATE_HZ = 50.0
#: Altitude above the ground (m) at which a vehicle counts as airborne.
AIRBORNE_ALT_M = 0.3
#: How long (s) on the ground, armed and not climbing, before a touchdown is detected.
LAND_DETECT_S = 0.5
BATTERY_DRAIN_PCT_S = 0.02  # while armed: 100 % lasts 83 minutes
#: STATUSTEXT.text's length; longer texts go in chunks.
STATUSTEXT_CHUNK = 50


@dataclass
class AutopilotConfig:
    sysid: int
    row: int
    personality: Personality  # the world names it (registry.py's default of a kind)
    boot_pos_ned_m: tuple[float, float, float]
    home_geodetic: tuple[float, float, float]  # lat deg, lon deg, alt m AMSL (boot position)
    unix_epoch_at_start_s: float = 1.7e9
    channel_count: int = 2
    control_rate_hz: float = CONTROL_RATE_HZ
    latch: bool = True  # False: no latch, its command UNSUPPORTED (as on a stock PX4)
    #: The world's time (s) at which this autopilot booted: its own clock (time_boot_ms,
    #: timers) counts from there. 0 for a fleet's first boot; a reboot's time after.
    boot_at_s: float = 0.0


class Autopilot:
    """The flight logic and MAVLink endpoint of one vehicle, PX4-style or ArduCopter-style."""

    def __init__(self, config: AutopilotConfig, world: WorldAccess) -> None:
        self.cfg = config
        self.sysid = config.sysid
        self.row = config.row
        self.personality = p = config.personality
        self.world = world
        self.outbox: list[tuple[int, OutMsg]] = []
        self.requested: list[tuple[int, OutMsg]] = []  # sent after the COMMAND_ACK
        #: The (sysid, compid) of other systems heard on each channel (at most
        #: MAX_SEEN_COMPONENTS each): a COMMAND_ACK goes out on every channel that has heard
        #: its requester, as PX4's MAVLink instances send it (component_was_seen).
        self.seen_on: list[set[tuple[int, int]]] = [set() for _ in range(config.channel_count)]
        self.params = ParamStore(p.param_specs(config.sysid), world.model_param,
                                 world.set_model_param, bytewise=p.param_bytewise)
        dt = 1.0 / config.control_rate_hz
        self.streams = [ChannelStreams(dt, p.stream_intervals_s)
                        for _ in range(config.channel_count)]
        if not config.latch:  # no latch, no LATCH report
            for streams in self.streams:
                streams.set_interval(mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT, 0.0, 0.0)
        self.controller = PositionController(world.model_param)
        self.mission = MissionProtocol(self.sysid, config.channel_count, p.mission_rules(),
                                       self.send, self.statustext)
        self.mission.download_view = lambda kind, items: p.mission_download(self, kind, items)
        self.mission.on_change = self._mission_changed
        self.mission_navigator = MissionNavigator(self)
        self.mission.on_set_current = lambda _seq: self.mission_navigator.jumped()
        self.mission.running_state = self._mission_state
        self.fence = Fence()
        self.fence_breached = False
        self.boot = config.boot_pos_ned_m
        self.home_geodetic = config.home_geodetic
        self.home_ned_m = config.boot_pos_ned_m
        # Flight state.
        self.mode: Mode = p.boot_mode
        self.nav_state = ENTRY[p.nav_of(self.mode)]
        self.armed = False
        self.landed = True
        self.took_off_since_arming = False
        self.ground_since_s: float | None = None
        self.terminated = False  # until reboot
        self.setpoint: Setpoint | None = None
        self.setpoint_rejects = 0
        self.last_setpoint_s = -math.inf
        self.battery_pct = 100.0
        self.failures = Failures()  # injected failures (failures.py) and their failsafe state
        self.readiness = Readiness()  # the boot's progress (readiness.py)
        self.latch_leader = self.sysid
        self._statustext_id = 0  # the id of the last chunked STATUSTEXT
        self.comm_errors = 0  # set by the I/O adapter: datagrams/frames dropped on receive
        self.t_s = 0.0
        self.state = VehicleState(list(self.boot), [0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, True)
        self._last_step_s: float | None = None
        self._commands = commands.handlers(config.latch)
        self._limits: FlightLimits | None = None
        self._limits_generation = -1

    @property
    def control(self) -> Control:
        """What the vehicle model is asked to do until the next step."""
        return self.controller.control

    @property
    def nav(self) -> Nav:
        """What the vehicle does now (the navigation state's behaviour)."""
        return self.nav_state.nav

    @property
    def limits(self) -> FlightLimits:
        """The personality's speed limits, read again after a parameter set."""
        generation = self.params.generation
        if self._limits is None or generation != self._limits_generation:
            self._limits = self.personality.limits(self.params)
            self._limits_generation = generation
        return self._limits

    # ==========================================================================================
    # Inputs
    # ==========================================================================================
    def handle(self, msg: Any, channel: int, t_s: float) -> None:
        """Process one message received on a channel at the world's time t_s."""
        self.t_s = t_s - self.cfg.boot_at_s
        if 0 <= channel < len(self.seen_on):
            seen = self.seen_on[channel]
            if len(seen) < MAX_SEEN_COMPONENTS:
                seen.add((int(msg.get_srcSystem()), int(msg.get_srcComponent())))
        if self.failures.link_off and not restores_link(self, msg):
            self.failures.link_dropped += 1  # the MAVLink signal is failed: nothing is read
            return
        handler = messages.HANDLERS.get(msg.get_type())
        if handler is not None:
            handler(self, msg, channel)

    def channels_that_heard(self, sysid: int, compid: int, channel: int) -> list[int]:
        """The channels that heard this system's component, the given one always among them."""
        heard = [ch for ch, seen in enumerate(self.seen_on)
                 if ch != channel and (sysid, compid) in seen]
        return [channel, *heard]

    def run_command(self, cmd: Command) -> None:
        commands.run(self, self._commands, cmd)

    def channel_streams(self, channel: int) -> ChannelStreams:
        return self.streams[channel if 0 <= channel < len(self.streams) else 0]

    # --- arming and termination ---------------------------------------------------------------
    def arm(self, force: bool) -> Result:
        if self.armed:
            return Result.ACCEPTED
        # Forcing skips the pre-arm checks, never a flight termination (it lasts until reboot).
        reason = self.prearm_failure() if not force or self.terminated else None
        if reason is not None:
            for line in reason.splitlines():  # e.g. a check's text, then the summary
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, line)
            return self.personality.refused
        self.armed = True
        self.took_off_since_arming = False
        self.ground_since_s = self.t_s
        self.home_ned_m = (self.state.pos_ned_m[0], self.state.pos_ned_m[1],
                           self.state.pos_ned_m[2])
        self.home_geodetic = self.world.geodetic(self.row)
        self.enter(ENTRY[self.nav])  # hold here; a Return starts over
        self.statustext(mavlink.MAV_SEVERITY_INFO, self.personality.text_armed)
        self.emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        return Result.ACCEPTED

    def prearm_failure(self) -> str | None:
        """Why the vehicle refuses to arm now (its STATUSTEXT lines), or None (also the
        SYS_STATUS pre-arm bit)."""
        if self.terminated:
            return self.personality.text_terminated
        return self.personality.arm_refusal(self)

    def disarm(self, force: bool, reason: str | None = None) -> Result:
        if not self.armed:
            return Result.ACCEPTED
        if not force and not self.landed:
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, self.personality.text_disarm_refused)
            return self.personality.refused
        self.armed = False
        self.statustext(mavlink.MAV_SEVERITY_INFO, reason or self.personality.text_disarmed)
        self.emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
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
            self.emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)
        self.statustext(mavlink.MAV_SEVERITY_EMERGENCY, reason)

    # --- modes and navigation -----------------------------------------------------------------
    def request_mode(self, mode: Mode) -> Result:
        """A mode change asked by a ground station (the personality's checks, then the switch)."""
        return self.personality.request_mode(self, mode)

    def set_mode(self, mode: Mode) -> None:
        """Switch to a mode: its behaviour starts from where the vehicle can stop."""
        changed = mode != self.mode
        self.mode = mode
        nav = self.personality.nav_of(mode)
        if nav is Nav.GUIDED:
            self.setpoint = None
        self.enter(ENTRY[nav])
        if changed:
            self.emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)

    def enter(self, state: NavState) -> None:
        """Enter a navigation state, holding where the vehicle can stop."""
        self.nav_state = state
        self.controller.capture(self.state)
        if state.nav is Nav.MISSION:
            self.mission_navigator.enter()

    def enter_phase(self, state: NavState) -> None:
        """Go on to another phase of the behaviour flown, with the targets it has set."""
        self.nav_state = state

    # --- missions and the geofence ------------------------------------------------------------
    def _mission_changed(self, kind: MissionType) -> None:
        if kind is MissionType.MISSION:
            self.mission_navigator.changed()
        elif kind is MissionType.FENCE:
            self.fence = Fence.of(self.mission.lists[kind], self.world.ned_of)
            self.fence_breached = False

    def _mission_state(self) -> int:
        """MISSION_CURRENT.mission_state of a started mission: flown, paused (Hold), else
        unknown (as PX4)."""
        if self.nav is Nav.MISSION:
            return int(mavlink.MISSION_STATE_ACTIVE)
        if self.nav is Nav.HOLD:
            return int(mavlink.MISSION_STATE_PAUSED)
        return int(mavlink.MISSION_STATE_UNKNOWN)

    def _on_nav_event(self, event: NavEvent) -> None:
        """A phase is done: the personality's transition table says what follows."""
        new = self.personality.transitions.get((self.nav_state, event))
        if new is None:
            return
        self.nav_state = new
        if new.nav is Nav.GUIDED:
            self.setpoint = None
        if self.personality.nav_of(self.mode) is not new.nav:
            mode = self.personality.modes_after.get(new.nav)
            if mode is not None and mode != self.mode:
                self.mode = mode
                self.emit_now(mavlink.MAVLINK_MSG_ID_HEARTBEAT)

    # ==========================================================================================
    # World notifications
    # ==========================================================================================
    def on_latch_change(self, leader_sysid: int, text: str) -> None:
        self.latch_leader = leader_sysid
        if text:
            self.statustext(mavlink.MAV_SEVERITY_NOTICE, text)
        self.emit_now(mavlink.MAVLINK_MSG_ID_NAMED_VALUE_INT)

    def on_collision(self, other_sysid: int, distance_m: float, stop: bool) -> None:
        self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                        f"Collision with vehicle {other_sysid} at {distance_m:.2f} m")
        if stop:
            self.terminate("Collision: motors stopped")

    # ==========================================================================================
    # The step: flight logic, then telemetry
    # ==========================================================================================
    def step(self, world_t_s: float, state: VehicleState) -> None:
        """One control step at the world's time."""
        t_s = world_t_s - self.cfg.boot_at_s
        dt = 0.0 if self._last_step_s is None else max(t_s - self._last_step_s, 0.0)
        self._last_step_s = t_s
        self.t_s = t_s
        self.state = state
        if self.failures.link_cut_pending:  # after the COMMAND_ACK that cut it went out
            self.failures.link_off, self.failures.link_cut_pending = True, False
        readiness.step(self)
        self._update_landed(t_s, state)
        self.personality.failsafes(self, t_s)
        if self.armed:
            self.personality.fence_check(self)
        self._auto_disarm(t_s)
        if self.armed:
            if self.nav is Nav.MISSION:
                self.mission_navigator.step(t_s)
            event = self.controller.fly(self.nav_state, dt, state, self.limits, self.landed,
                                        self.setpoint, self.boot, self.home_ned_m)
            if event is not None:
                self._on_nav_event(event)
            if motors_stopped(self):  # a quadrotor short of a motor: no thrust, no torque
                self.controller.control.motors_on = False
            self.battery_pct = max(self.battery_pct - BATTERY_DRAIN_PCT_S * dt, 0.0)
        else:
            self.controller.motors_off(state)
        telemetry.stream(self, t_s)
        self.mission.tick(t_s)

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
        if s.on_ground and (not self.controller.climb_asked(s) or not self.control.motors_on):
            if self.ground_since_s is None:
                self.ground_since_s = t_s
            elif t_s - self.ground_since_s >= LAND_DETECT_S:
                self.landed = True
                self.ground_since_s = t_s
                if self.nav in (Nav.LAND, Nav.RTL) or self.nav_state is NavState.MISSION_LAND:
                    self.statustext(mavlink.MAV_SEVERITY_INFO, self.personality.text_touchdown)
        else:
            self.ground_since_s = None

    def _auto_disarm(self, t_s: float) -> None:
        if not self.armed or not self.landed or self.ground_since_s is None:
            return
        reason = self.personality.auto_disarm(self, t_s - self.ground_since_s)
        if reason is not None:
            self.disarm(True, reason)

    # ==========================================================================================
    # Outputs
    # ==========================================================================================
    def send(self, channel: int, msg: OutMsg) -> None:
        if self.failures.link_off:  # the MAVLink signal is failed: nothing leaves
            self.failures.link_dropped += 1
            return
        self.outbox.append((channel, msg))

    def statustext(self, severity: int, text: str) -> None:
        """A STATUSTEXT on every channel; a text longer than MAVLink's 50 characters goes in
        chunks of one id (chunk_seq 0, 1, ...; the last one shorter), as PX4 sends it."""
        raw = text.encode("ascii", "replace")
        if len(raw) <= STATUSTEXT_CHUNK:
            self.send(ALL_CHANNELS, OutMsg(mavlink.MAVLink_statustext_message, severity, raw,
                                           0, 0))
            return
        self._statustext_id = self._statustext_id % 0xFFFF + 1
        chunks = [raw[i:i + STATUSTEXT_CHUNK] for i in range(0, len(raw), STATUSTEXT_CHUNK)]
        if len(chunks[-1]) == STATUSTEXT_CHUNK:
            chunks.append(b"")  # the end of a text is a chunk with its terminator
        for seq, chunk in enumerate(chunks):
            self.send(ALL_CHANNELS, OutMsg(mavlink.MAVLink_statustext_message, severity, chunk,
                                           self._statustext_id, seq))

    def emit_now(self, msg_id: int) -> None:
        """A telemetry message at once, on every channel (a change the GCS must see)."""
        self.send(ALL_CHANNELS, telemetry.build(self, msg_id))
