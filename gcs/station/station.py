"""The ground station's connection to a fleet: the MAVLink transport, the vehicle table,
commands, its clock and its 1 Hz GCS heartbeat, with one method per MAVLink action the
mission needs.

Clock: simulated seconds = wall seconds since start x speed (`--speed`, the same factor the
fleet runs at; 1 for real vehicles). Every vehicle is addressed by its own sysid: nothing is
ever sent to target 0.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import secrets
import time
from collections.abc import Callable, Sequence
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.loopclock import wall_s
from gcs.mavlink.codec import GCS_COMPID, GCS_SYSID
from gcs.mavlink.forward import Forwarder
from gcs.mavlink.tlog import TlogWriter
from gcs.mavlink.transport import Address, MavlinkTransport, VehicleKey
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.station.commands import CommandClient
from gcs.station.others import OtherStations
from gcs.station.profiles import ModeRequest, VelocitySetpoint
from gcs.station.vehicles import VehicleTable, VehicleTrack
from linkwire.latch import MAV_CMD_LATCH, LatchAction

#: COMMAND_LONG retry interval, simulated seconds, and its floor in wall seconds (loopback and
#: the fleet's step must answer within it; MAVSDK retries after 0.5 s of wall time).
COMMAND_RETRY_S = 1.0
COMMAND_RETRY_MAX_S = 2.0  # the retry interval grows x1.5 a try up to this (simulated s)
COMMAND_RETRY_MIN_WALL_S = 0.1


#: How far (simulated s) the clock may run on beyond the fleet's latest stamp: a fleet that
#: stalls (or a station that cannot hear it) stops the mission's time, instead of making every
#: vehicle look silent.
MAX_LEAD_S = 0.5
#: A stamp this far (simulated s) ahead of the clock is a jump, not time passing: the clock
#: does not follow it (that vehicle's stamps are re-based on the clock instead).
MAX_JUMP_S = 2.0


class StationClock:
    """The mission's clock: simulated seconds since the fleet was first heard.

    It stands at 0 while the station waits for its fleet (that wait is a wall-clock one, said
    in wall seconds), and starts with the first message of a vehicle that moves it (`start`:
    a heartbeat will do). At --speed 1 (real vehicles) it then runs with the wall clock; at
    any other speed at --speed times the wall clock until a message stamps the vehicles' own
    time, and from then on it follows
    the simulated time that the mission's vehicles stamp on their messages (time_boot_ms):
    each vehicle's stamps are mapped onto the clock by an offset fixed at its first message
    and again after each reboot the vehicle table saw (so fleets booted at different times, and
    a rebooted vehicle, agree), the clock runs at
    the nominal speed between messages, at most MAX_LEAD_S beyond the latest stamp, and never
    backwards. Only the vehicles in `Station.clock_keys` move it (the discovered vehicles,
    then only the mission's), and a stamp more than MAX_JUMP_S ahead is
    counted in `jumps` and re-based, not followed: one datagram cannot throw the clock ahead.
    A fleet that cannot keep up with the asked speed slows the mission down instead of
    starving it of fresh telemetry; a stalled fleet stops it. A simulated fleet's clock and
    this one then agree to within about MAX_LEAD_S (link-sim says its own `t=` since it
    started).
    """

    def __init__(self, speed: float) -> None:
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"--speed must be a positive number, got {speed}")
        self.speed = speed
        self.follows_vehicles = speed != 1.0
        # Read once per message: the running loop's own time, without looking the loop up
        # each time; outside a loop, wall_s (which looks for one at every call).
        self._wall: Callable[[], float]
        try:
            self._wall = asyncio.get_running_loop().time
        except RuntimeError:
            self._wall = wall_s
        self._ref: tuple[float, float] | None = None  # (clock s, wall at that stamp's receipt)
        #: The wall time (the loop's clock) at which the clock started (None: not yet).
        self.started_wall_s: float | None = None
        #: Per vehicle: (its reboot count, clock minus its time since that boot).
        self._offset_s: dict[Any, tuple[int, float]] = {}
        self._last = 0.0
        self.jumps = 0
        self.rebased = 0

    def observe(self, source: Any, time_boot_ms: int, reboots: int = 0,
                received_wall_s: float | None = None) -> None:
        """A message stamped with a mission vehicle's simulated time arrived; `reboots` is how
        often the vehicle table saw that vehicle's boot time go back; `received_wall_s` when
        the kernel received it (the loop's clock; None: now). A stamp read late from a queue
        is then placed at its receipt, not at its reading."""
        self.start(received_wall_s)
        if not self.follows_vehicles:
            return
        stamp = time_boot_ms / 1000.0
        now = self.now_s()
        known = self._offset_s.get(source)
        if known is None or known[0] != reboots:
            self._offset_s[source] = (reboots, now - stamp)  # first stamp, or a new boot
            if known is not None:
                self.rebased += 1
            return
        clock_s = stamp + known[1]
        if clock_s > now + MAX_JUMP_S:
            self.jumps += 1
            self._offset_s[source] = (reboots, now - stamp)
            return
        if self._ref is None or clock_s > self._ref[0]:
            wall = self._wall()
            self._ref = (clock_s, wall if received_wall_s is None else min(received_wall_s, wall))

    def start(self, received_wall_s: float | None = None) -> None:
        """A message of the fleet arrived (when the kernel received it; None: now): the clock
        starts at 0 then, if it has not yet."""
        if self.started_wall_s is None:
            wall = self._wall()
            self.started_wall_s = wall if received_wall_s is None else min(received_wall_s, wall)

    def now_s(self) -> float:
        wall = self._wall()
        if self.started_wall_s is None:
            t = 0.0  # waiting for the fleet
        elif self._ref is None or not self.follows_vehicles:  # no stamp to follow (yet)
            t = (wall - self.started_wall_s) * self.speed
        else:
            at_s, received = self._ref
            t = at_s + min((wall - received) * self.speed, MAX_LEAD_S)
        self._last = max(self._last, t)
        return self._last

    async def sleep(self, sim_s: float) -> None:
        await asyncio.sleep(max(0.0, sim_s) / self.speed)

    async def sleep_until(self, t_s: float, max_wall_s: float = math.inf) -> bool:
        """Until simulated time t_s, or at most max_wall_s of wall time (a stalled fleet
        stops the clock); True when t_s was reached. Always yields once, so that a late loop
        still reads its sockets between ticks instead of running them back to back."""
        await asyncio.sleep(0)
        wall_end = wall_s() + max_wall_s
        while (remaining := t_s - self.now_s()) > 0:
            wall_left = wall_end - wall_s()
            if wall_left <= 0:
                return False
            await asyncio.sleep(min(max(remaining / self.speed, 0.0005), wall_left))
        return True


#: The GCS HEARTBEAT period (simulated s, as MAVLink's 1 Hz) and its floor in wall seconds.
HEARTBEAT_S = 1.0
HEARTBEAT_MIN_WALL_S = 0.05
#: Results a stream request takes as an answer (what arrives then decides).
_ANY_RESULT = tuple(range(256))


class Station:
    """Owns the transport and knows every vehicle heard on it."""

    def __init__(
        self,
        endpoints: Sequence[Endpoint],
        speed: float = 1.0,
        signing_key: bytes | None = None,
        tlog: TlogWriter | None = None,
        lost_timeout_s: float = 3.0,
        *,
        forward: Sequence[Endpoint] = (),
        forward_commands: bool = False,
        on_forward_refused: Callable[[str], None] | None = None,
        on_link: Callable[[str], None] | None = None,
    ) -> None:
        """`on_link` is told, in one line each, that a TCP or serial link is down or up
        again, or that a peer connected to a tcpin link or left it."""
        self.clock = StationClock(speed)
        self.table = VehicleTable(self.clock.now_s)
        self.transport = MavlinkTransport(endpoints, self._on_message, signing_key, tlog,
                                  takeover_after_wall_s=max(min(lost_timeout_s, 1.0) / speed,
                                                            0.2), say=on_link)
        #: Whose stamps move the clock: None = every discovered vehicle; the runner narrows
        #: it to the mission's vehicles once it has chosen them.
        self.clock_keys: set[VehicleKey] | None = None
        #: Wall time (the loop's clock) at which the kernel received the last message from a
        #: vehicle that moves the clock.
        self.last_fleet_message_wall = wall_s()
        #: The longest gap (wall s) between two such messages since the watchdog last reset
        #: it (`StationWatch.check_silence`): how long a silent fleet really was silent.
        self.longest_fleet_gap_wall_s = 0.0
        #: Per vehicle: when the kernel received its latest LOCAL_POSITION_NED (wall s, the
        #: loop's clock), what `position_age_s` measures from.
        self.position_received_wall_s: dict[VehicleKey, float] = {}
        #: Other ground stations heard on the links (gcs.station.others). With
        #: --forward-commands the ACKs of the forwarded station's commands are expected.
        self.others = OtherStations(GCS_SYSID, GCS_COMPID, unasked_acks=not forward_commands)
        self.transport.on_ground_station = self._on_ground_station
        #: Our HEARTBEAT's custom_mode (meaningless for a ground station): a heartbeat of ours
        #: that an autopilot forwards back to us from another of its links is not another
        #: station's.
        self.heartbeat_tag = secrets.randbits(31) | 1
        self.commands = CommandClient(
            self._send_command,
            vehicle_name=self.name,
            last_statustext=lambda key: (
                self.table.vehicles[key].last_statustext if key in self.table.vehicles else None
            ),
            # Retries in the vehicles' (simulated) time: a fast fleet's autopilot timers, such
            # as PX4's 10 s auto-disarm after arming, run at its speed too.
            attempt_timeout_wall_s=max(COMMAND_RETRY_S / speed, COMMAND_RETRY_MIN_WALL_S),
            max_attempt_timeout_wall_s=max(COMMAND_RETRY_MAX_S / speed, COMMAND_RETRY_MIN_WALL_S),
        )
        self._heartbeat_task: asyncio.Task[None] | None = None
        #: The second ground station the fleet's traffic is forwarded to (--forward), if any.
        self.forwarder: Forwarder | None = None
        if forward:
            self.forwarder = Forwarder(forward, forward_commands=forward_commands,
                                       send_to_vehicles=self._forward_to_vehicles,
                                       on_refused=on_forward_refused, say=on_link)
            forwarder = self.forwarder
            self.transport.on_vehicle_frame = lambda _key, frame: forwarder.vehicle_frame(frame)
        self.tlog = tlog
        self._started_unix_s: float | None = None
        if tlog is not None:  # the log's durations are the mission's (simulated) seconds
            tlog.clock_unix_s = self._tlog_unix_s

    def _tlog_unix_s(self) -> float:
        """A tlog record's time: the Unix time at which the clock started, plus the clock."""
        started_wall = self.clock.started_wall_s
        if started_wall is None:
            return time.time()
        if self._started_unix_s is None:
            self._started_unix_s = time.time() - (wall_s() - started_wall)
        return self._started_unix_s + self.clock.now_s()

    def position_age_s(self, key: VehicleKey) -> float:
        """How old (simulated s: wall s since the kernel received it x speed) the vehicle's
        latest LOCAL_POSITION_NED is; inf before the first one."""
        received = self.position_received_wall_s.get(key)
        if received is None:
            return math.inf
        return max(0.0, wall_s() - received) * self.clock.speed

    def name(self, key: VehicleKey) -> str:
        track = self.table.vehicles.get(key)
        return track.name if track else f"sysid {key.sysid}"

    def opening_lines(self) -> list[str]:
        """What to say once the endpoints are open: the port the OS chose for each
        `udpin://HOST:0` (for whoever starts the vehicles), and where the fleet is forwarded."""
        kinds = {EndpointMode.LISTEN: "udp", EndpointMode.TCP_SERVER: "tcp"}
        lines = [f"listening on {kinds[ep.mode]} {host}:{self.transport.local_port(network)}"
                 for network, ep in enumerate(self.transport.endpoints)
                 for host in [f"[{ep.host}]" if ":" in ep.host else ep.host]
                 if ep.mode in kinds and ep.port == 0]
        if self.forwarder is not None:
            what = ("telemetry and commands" if self.forwarder.forward_commands
                    else "telemetry only")
            where = ", ".join(str(target.endpoint) for target in self.forwarder.targets)
            lines.append(f"forwarding to {where} ({what})")
        return lines

    def _forward_to_vehicles(self, target_sysid: int, frame: bytes) -> int:
        """A frame from the second ground station, on to the mission's vehicles with that
        sysid (0: all of them); how many it reached."""
        keys = [key for key in self.transport.routes
                if target_sysid in (0, key.sysid)
                and (self.clock_keys is None or key in self.clock_keys)]
        return sum(self.transport.send_frame(key, frame) for key in keys)

    async def __aenter__(self) -> Station:
        await self.transport.open()
        if self.forwarder is not None:
            try:
                await self.forwarder.open()
            except OSError:
                self.transport.close()
                raise
        self._heartbeat_task = asyncio.create_task(self._heartbeats())
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self._heartbeat_task is not None:
            self._heartbeat_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._heartbeat_task
        if self.forwarder is not None:
            self.forwarder.close()
        self.transport.close()

    def _on_message(self, key: VehicleKey, msg: Any) -> None:
        track = self.table.handle(key, msg)
        if track is None:
            return
        received_wall = self.transport.received_wall_s
        if msg.get_type() == "LOCAL_POSITION_NED":
            self.position_received_wall_s[key] = received_wall
        if self.clock_keys is None or key in self.clock_keys:
            gap = received_wall - self.last_fleet_message_wall
            self.longest_fleet_gap_wall_s = max(self.longest_fleet_gap_wall_s, gap)
            self.last_fleet_message_wall = max(self.last_fleet_message_wall, received_wall)
            if msg.get_srcComponent() == 1:
                self.clock.start(received_wall)
                stamp = getattr(msg, "time_boot_ms", None)
                if stamp is not None:
                    self.clock.observe(key, int(stamp), track.reboots, received_wall)
        if msg.get_type() == "COMMAND_ACK" and self.others.vehicle_ack(key, msg,
                                                                      self.clock.now_s()):
            self.commands.on_ack(key, msg)

    def _send_command(self, key: VehicleKey, msg: Any) -> bool:
        self.others.sent_command(key, int(msg.command), self.clock.now_s())
        return self.transport.send(key, msg)

    def _on_ground_station(self, network: int, address: Address, via: VehicleKey | None,
                           msg: Any) -> None:
        """A message from another ground station (or our own heartbeat, forwarded back)."""
        if (msg.get_type() == "HEARTBEAT" and msg.custom_mode == self.heartbeat_tag
                and (msg.get_srcSystem(), msg.get_srcComponent()) == (GCS_SYSID, GCS_COMPID)):
            return
        self.others.gcs_message(network, address, via, msg, self.clock.now_s())

    async def _heartbeats(self) -> None:
        """GCS HEARTBEAT at 1 Hz of the fleet's (simulated) time, to every vehicle: they learn
        where we are, and a fast fleet's data-link-loss timers (PX4's COM_DL_LOSS_T, 10 s of
        its time) do not fire between two beats; never faster than HEARTBEAT_MIN_WALL_S."""
        while True:
            self.transport.broadcast(
                mavlink.MAVLink_heartbeat_message(
                    mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, self.heartbeat_tag,
                    mavlink.MAV_STATE_ACTIVE, 3,
                )
            )
            await asyncio.sleep(max(HEARTBEAT_S / self.clock.speed, HEARTBEAT_MIN_WALL_S))

    # --- actions ------------------------------------------------------------------------------
    async def set_message_interval(self, key: VehicleKey, msg_id: int, rate_hz: float,
                                   attempts: int | None = None) -> int:
        """The MAV_RESULT (ACCEPTED, or a refusal such as UNSUPPORTED or DENIED: what
        arrives decides); CommandError when never answered."""
        return await self.commands.send(
            key, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / rate_hz,
            accept=_ANY_RESULT, attempts=attempts,
        )

    async def request_message(self, key: VehicleKey, msg_id: int,
                              attempts: int | None = None) -> int:
        return await self.commands.send(
            key, mavlink.MAV_CMD_REQUEST_MESSAGE, msg_id, accept=_ANY_RESULT, attempts=attempts,
        )

    def request_data_stream(self, key: VehicleKey, stream_id: int, rate_hz: float) -> None:
        """ArduPilot's legacy stream request (no answer comes): one group at a rate."""
        self.transport.send(key, mavlink.MAVLink_request_data_stream_message(
            key.sysid, 1, stream_id, max(1, min(round(rate_hz), 0xFFFF)), 1))

    async def set_mode(self, key: VehicleKey, mode: ModeRequest) -> None:
        await self.commands.send(
            key, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
            mode.custom_main, mode.custom_sub,
        )

    async def arm(self, key: VehicleKey) -> None:
        await self.commands.send(key, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    async def takeoff(self, track: VehicleTrack, altitude_amsl_m: float, rel_alt_m: float) -> None:
        """Its firmware says whether param7 is the AMSL or the relative altitude."""
        nan = math.nan
        alt = track.profile.takeoff_altitude_m(altitude_amsl_m, rel_alt_m)
        await self.commands.send(
            track.key, mavlink.MAV_CMD_NAV_TAKEOFF, nan, 0, 0, nan, nan, nan, alt
        )

    async def hold(self, track: VehicleTrack) -> None:
        if track.autopilot is not None:
            await self.set_mode(track.key, track.profile.hold_mode())

    async def land(self, track: VehicleTrack) -> None:
        nan = math.nan
        await self.commands.send(track.key, mavlink.MAV_CMD_NAV_LAND, 0, 0, 0, nan, nan, nan, nan)

    async def latch(self, key: VehicleKey, mate_sysid: int,
                    action: LatchAction = LatchAction.ARM) -> int:
        """Announce the mate or arm the physical latch; returns the MAV_RESULT
        (UNSUPPORTED: no latch)."""
        return await self.commands.send(
            key, MAV_CMD_LATCH, mate_sysid, int(action),
            accept=(mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_UNSUPPORTED,
                    mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED),
        )

    def send_velocity(self, track: VehicleTrack, setpoint: VelocitySetpoint) -> bool:
        """One SET_POSITION_TARGET_LOCAL_NED, addressed to this vehicle only (its profile
        built the setpoint: `Profile.velocity_setpoint`)."""
        time_boot_ms = int(self.clock.now_s() * 1000) & 0xFFFFFFFF
        vn, ve = setpoint.vel_ne_m_s
        msg = mavlink.MAVLink_set_position_target_local_ned_message(
            time_boot_ms, track.sysid, 1, mavlink.MAV_FRAME_LOCAL_NED, setpoint.type_mask,
            0.0, 0.0, setpoint.local_down_m, vn, ve, setpoint.vd_m_s, 0.0, 0.0, 0.0, 0.0, 0.0,
        )
        return self.transport.send(track.key, msg)
