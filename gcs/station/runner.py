"""The linking mission over MAVLink: preflight, arm, take off, offboard, phases, hold or land.

The phase sequencing is `gcs.mission.LinkingController`, the same code as the in-process
backend's; this module feeds it common-frame positions at `rate_hz` and turns its output into
SET_POSITION_TARGET_LOCAL_NED, latch commands and events.

Safety rules (issues 4 and 8; docs/ground-station.md, "What the station promises"):
- every message is addressed to one vehicle's sysid; the station sends a 1 Hz heartbeat;
- a vehicle silent for `lost_timeout_s` in the fleet's time leaves the mission (its mate pairs
  again in the next phase) and is reported; one that comes back healthy and airborne rejoins
  at the next phase (unless `rejoin` is off). A stall of the station's own loop or a silence of
  the whole fleet is a stall, not everyone being lost; a silence longer than
  `fleet_silence_abort_wall_s` fails the mission;
- a vehicle that leaves OFFBOARD/GUIDED, disarms or reboots mid-mission is acted on at the
  next heartbeat by the `on_failsafe` policy (re-engage, drop, abort);
- a setpoint is only built from telemetry younger than `stale_s`, else that vehicle is held
  (zero velocity); setpoints are sent only from the guidance tick, so a stalled loop stops
  streaming (the autopilot's offboard-loss failsafe then holds) instead of repeating them;
- two sources claiming one sysid fail preflight, and are reported in flight;
- a phase over its timeout, a failure, Ctrl-C or SIGTERM ends in HOLD for every vehicle, and
  the HOLD (or LAND) must be confirmed by each vehicle, or the verdict names it.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import re
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.guidance import GuidanceParams
from gcs.link.tlog import TlogWriter
from gcs.link.transport import Address, VehicleKey
from gcs.link.urls import Endpoint, LinkMode
from gcs.mission import LinkingController, MissionEvent, MissionState
from gcs.mission.controller import TickOutput, TickSample
from gcs.mission.events import (
    CollisionReported,
    DuplicateSysid,
    EndConfirmed,
    Hold,
    Landed,
    MissionPaused,
    MissionResumed,
    OffboardEntered,
    PhaseStarted,
    PreflightOk,
    Ready,
    RouteChanged,
    TakeoffComplete,
    VerdictReached,
)
from gcs.mission.verdict import judge, judge_run
from gcs.report.console import lines_to, progress_line
from gcs.station.autopilots import offboard_mode
from gcs.station.commands import CommandError
from gcs.station.frame import CommonFrame
from gcs.station.latches import LatchCoordinator
from gcs.station.operator import OperatorCommand, StationState, decide
from gcs.station.setpoints import Setpoints
from gcs.station.station import Station
from gcs.station.vehicles import GPS_3D_FIX, VehicleTable, VehicleTrack
from gcs.station.watchdogs import FailsafePolicy, StationWatch, VehicleWatch
from linkwire.latch import LatchAction
from linkwire.modes import AutopilotKind

__all__ = ["Edge", "FailsafePolicy", "MissionError", "MissionRunner", "RunConfig", "RunResult",
           "StationState", "install_signal_handlers", "run_mission"]

log = logging.getLogger(__name__)

ORIGIN_SAMPLES = 10
HOME_POSITION_ID = mavlink.MAVLINK_MSG_ID_HOME_POSITION
#: After the last link, how long (simulated s) to wait for the vehicles' LATCH reports.
LATCH_REPORT_WAIT_S = 0.5
#: How long (simulated s) the end waits for every heartbeat to show HOLD.
END_CONFIRM_S = 3.0
#: The slowest default landing descent of the autopilots flown: ArduCopter's LAND_SPEED
#: (50 cm/s; PX4's MPC_LAND_SPEED is 0.7 m/s).
LAND_DESCENT_M_S = 0.5
#: What a landing takes beyond the descent (simulated s): touchdown, the autopilot's landing
#: detector, its disarm. From the default 10 m: 20 s + 50 s, the 70 s it always was.
LAND_MARGIN_S = 50.0
#: A vehicle's own collision report (link-sim's STATUSTEXT).
COLLISION_TEXT = re.compile(r"Collision with vehicle (\d+) at ([0-9.]+) m")
#: Two reports of one pair within this many simulated seconds are one collision.
COLLISION_DEDUP_S = 1.0


def _first_ten(items: Iterable[str]) -> str:
    """'a, b, ...' naming at most ten, then how many more ('' for none)."""
    names = list(items)
    more = f" and {len(names) - 10} more" if len(names) > 10 else ""
    return ", ".join(names[:10]) + more


def landing_timeout_s(altitude_m: float) -> float:
    """How long (simulated s) a landing from altitude_m may take until every vehicle
    disarmed: the descent at LAND_DESCENT_M_S, then LAND_MARGIN_S."""
    return altitude_m / LAND_DESCENT_M_S + LAND_MARGIN_S


class MissionError(Exception):
    """The mission cannot go on; the message is one line naming the vehicle and the reason."""


@dataclass(frozen=True)
class RunConfig:
    count: int
    endpoints: tuple[Endpoint, ...]
    out_dir: Path
    speed: float = 1.0
    rate_hz: float = 20.0
    altitude_m: float = 10.0
    land: bool = False
    signing_key: bytes | None = None
    guidance: GuidanceParams = field(default_factory=lambda: GuidanceParams(speed_limit_m_s=5.0))
    preflight_timeout_s: float = 60.0
    takeoff_timeout_s: float = 60.0
    phase_timeout_s: float = 300.0
    lost_timeout_s: float = 3.0
    stale_s: float = 0.5
    position_rate_hz: float = 25.0
    progress_every_s: float = 5.0
    wait_for_start: bool = False  # `link-gcs serve`: fly only after a start command
    on_failsafe: FailsafePolicy = FailsafePolicy.REENGAGE
    failsafe_tries: int = 3
    rejoin: bool = True  # a lost vehicle that comes back healthy rejoins at the next phase
    fleet_silence_abort_wall_s: float = 30.0

    def __post_init__(self) -> None:
        if self.count < 1:
            raise ValueError(f"--count must be at least 1, got {self.count}")
        for name in ("speed", "rate_hz", "altitude_m", "preflight_timeout_s", "phase_timeout_s",
                     "lost_timeout_s", "stale_s", "takeoff_timeout_s",
                     "fleet_silence_abort_wall_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name.replace('_', '-')} must be a positive number, got {value}")
        if self.failsafe_tries < 1:
            raise ValueError(f"failsafe tries must be at least 1, got {self.failsafe_tries}")


@dataclass
class RunResult:
    controller: LinkingController | None
    events: list[MissionEvent]
    samples: list[TickSample]
    total_time_s: float
    meta: dict[str, Any]
    error: str | None = None
    interrupted: bool = False


class MissionRunner:
    def __init__(
        self,
        cfg: RunConfig,
        station: Station,
        on_event: Callable[[MissionEvent], None] | None = None,
        say: Callable[[str], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.station = station
        #: Every callback here sees every event (the terminal, MQTT, ...); none may block.
        self.listeners: list[Callable[[MissionEvent], None]] = [on_event] if on_event else []
        #: Every callback here sees every guidance tick's sample (the trace); none may block.
        self.sample_listeners: list[Callable[[TickSample], None]] = []
        self.say = say or (lambda _text: None)
        self.events: list[MissionEvent] = []
        self.samples: list[TickSample] = []
        self.fleet: list[VehicleTrack] = []
        self.frame: CommonFrame | None = None
        self.controller: LinkingController | None = None
        self.abort_requested: str | None = None
        self.state = StationState.CONNECTING
        self.start_event = asyncio.Event()
        if not cfg.wait_for_start:
            self.start_event.set()
        self.land_requested = False
        self._land_decided = False  # past the point where a land request is still honoured
        self.signalled = False  # Ctrl-C or SIGTERM (exit 130), not an operator's abort
        self.mission_t0_s = 0.0
        self.missed_ticks = 0
        #: The latch counts (gcs.station.latches): physical, virtual, refused, unengaged.
        self.latches = {"physical": 0, "virtual": 0, "refused": 0, "unengaged": 0}
        self._warned_behind = False
        self._stream_problems: dict[int, str] = {}
        #: The watchdogs (gcs.station.watchdogs): the station's loop and the fleet's silence,
        #: each vehicle's link, failsafe and way back.
        self.station_watch = StationWatch(cfg, station, self)
        self.fleet_watch = VehicleWatch(cfg, station, self.station_watch, self)
        self.setpoints: Setpoints | None = None  # from preflight on (the common frame)
        self._next_tick_s = 0.0
        self._next_progress_s = 0.0
        self._last_pos: NDArray[np.float64] = np.empty((0, 2))
        self.end_unconfirmed: list[int] = []
        self.collisions_reported = 0
        self.docking_contacts = 0  # reported contacts between vehicles meant to meet
        self.latching: LatchCoordinator | None = None  # from the first phase on
        self._collision_seen_s: dict[tuple[int, int], float] = {}
        station.table.on_statustext = self._on_statustext
        station.links.on_conflict = self._on_conflict
        station.links.on_route_change = self._on_route_change

    # --- events ---------------------------------------------------------------------------
    def now_s(self) -> float:
        """The station's clock (simulated s): when an event happens."""
        return self.station.clock.now_s()

    def record(self, event: MissionEvent) -> None:
        self.events.append(event)
        for listener in self.listeners:
            listener(event)

    def request_abort(self, reason: str) -> None:
        if self.abort_requested is None:
            self.abort_requested = reason
        self.start_event.set()  # a station waiting for start stops waiting

    # --- operator commands (MQTT): each returns None when accepted, else why not -------------
    def command(self, command: OperatorCommand, reason: str | None = None) -> str | None:
        """An operator's command, by the table of gcs.station.operator: None when accepted,
        else why not (one line). `reason` is an abort's."""
        outcome = decide(self.state, command, started=self.start_event.is_set(),
                         end_decided=self._land_decided)
        if isinstance(outcome, str):
            return outcome
        self.state = outcome
        match command:
            case OperatorCommand.START:
                self.start_event.set()
            case OperatorCommand.PAUSE:
                self._linking().pause(self.station.clock.now_s())
                self.record(MissionPaused(self.now_s()))
            case OperatorCommand.RESUME:
                paused_for = self._linking().resume(self.station.clock.now_s())
                self.record(MissionResumed(self.now_s(), paused_s=paused_for))
            case OperatorCommand.ABORT:
                self.request_abort(reason or "abort from the operator")
            case OperatorCommand.LAND:
                self.land_requested = True
                if outcome in (StationState.LINKING, StationState.PAUSED,
                               StationState.TAKING_OFF):
                    self.request_abort("land from the operator")
        return None

    def _linking(self) -> LinkingController:
        """The controller (the linking phases have begun: LINKING or PAUSED)."""
        assert self.controller is not None
        return self.controller

    def command_start(self) -> str | None:
        return self.command(OperatorCommand.START)

    def command_pause(self) -> str | None:
        return self.command(OperatorCommand.PAUSE)

    def command_resume(self) -> str | None:
        return self.command(OperatorCommand.RESUME)

    def command_abort(self, reason: str = "abort from the operator") -> str | None:
        return self.command(OperatorCommand.ABORT, reason)

    def command_land(self) -> str | None:
        return self.command(OperatorCommand.LAND)

    # --- preflight --------------------------------------------------------------------------
    async def discover(self) -> None:
        cfg, clock, table = self.cfg, self.station.clock, self.station.table
        deadline = clock.now_s() + cfg.preflight_timeout_s
        while True:
            known = sorted(k for k, t in table.vehicles.items() if t.autopilot is not None)
            if len(known) >= cfg.count:
                break
            if clock.now_s() > deadline:
                raise MissionError(self._missing_text(known))
            await clock.sleep(0.1)
        self.fleet = [table.vehicles[k] for k in known[: cfg.count]]
        self.station.clock_keys = {t.key for t in self.fleet}
        self._refuse_conflicts("preflight")
        if len(known) > cfg.count:
            extra = ", ".join(table.vehicles[k].name for k in known[cfg.count:])
            log.info("flying the first %d vehicles; ignoring %s", cfg.count, extra)
        self.say(f"connected: {len(self.fleet)} vehicles ("
                 f"{', '.join(sorted({t.autopilot.value for t in self.fleet if t.autopilot}))})")

    def _missing_text(self, known: list[VehicleKey]) -> str:
        """Who is missing: by sysid when the fleet is numbered as PX4 SITL numbers it (1..N on
        one network), else by count."""
        cfg, table = self.cfg, self.station.table
        where = ", ".join(str(e) for e in cfg.endpoints)
        expected = set(range(1, cfg.count + 1))
        missing = f"{cfg.count - len(known)} missing"
        heard_sysids = {sysid for _net, sysid in known}
        if len(cfg.endpoints) == 1 and heard_sysids <= expected:
            missing = "missing sysid " + _first_ten(map(str, sorted(expected - heard_sysids)))
        heard = _first_ten(table.vehicles[k].name for k in known) or "none"
        return (f"preflight: heard {len(known)} of {cfg.count} vehicles on {where} after "
                f"{cfg.preflight_timeout_s:g} s ({missing}; heard: {heard})")

    # --- one sysid, one vehicle --------------------------------------------------------------
    def _conflict_text(self, key: VehicleKey, kept: Address, other: Address) -> str:
        name = self.station.name(key)
        return (f"two sources claim {name}: {kept[0]}:{kept[1]} (kept) and {other[0]}:{other[1]}"
                " - two vehicles with one sysid, or a spoofer; give every vehicle its own sysid"
                " (and use --signing-key)")

    def _refuse_conflicts(self, step: str) -> None:
        """Until the vehicles fly offboard, a duplicate sysid among the mission's vehicles
        fails the mission (airborne ones then HOLD); later it is reported (_on_conflict)."""
        links = self.station.links
        for t in self.fleet:
            others = links.conflicts.get(t.key)
            if others:
                kept = links.routes.get(t.key, others[0])
                raise MissionError(f"{step}: " + self._conflict_text(t.key, kept, others[0]))

    def _on_conflict(self, key: VehicleKey, kept: Address, other: Address) -> None:
        if any(t.key == key for t in self.fleet) and self.state not in (
            StationState.CONNECTING, StationState.PREFLIGHT, StationState.READY,
            StationState.TAKING_OFF,  # these fail the mission instead (_refuse_conflicts)
        ):
            text = self._conflict_text(key, kept, other)
            self.record(DuplicateSysid(self.now_s(), vehicle=VehicleTable.vehicle_id_of(key),
                                       kept=list(kept), other=list(other), reason=text))

    def _on_route_change(self, key: VehicleKey, old: Address, new: Address) -> None:
        if any(t.key == key for t in self.fleet):
            self.record(RouteChanged(self.now_s(), vehicle=VehicleTable.vehicle_id_of(key),
                                     old=list(old), new=list(new)))

    def _on_statustext(self, t: VehicleTrack, text: str) -> None:
        """A vehicle's own collision report counts, beside the station's estimate."""
        m = COLLISION_TEXT.search(text)
        if m is None or t not in self.fleet:
            return
        other = VehicleTable.vehicle_id_of((t.key[0], int(m.group(1))))
        pair = (min(t.vehicle_id, other), max(t.vehicle_id, other))
        now = self.station.clock.now_s()
        new = now - self._collision_seen_s.get(pair, -math.inf) > COLLISION_DEDUP_S
        self._collision_seen_s[pair] = now
        if not new:
            return
        if self._meant_to_meet(*pair):
            self.docking_contacts += 1
            return
        self.collisions_reported += 1
        self.record(CollisionReported(self.now_s(), vehicles=list(pair),
                                      distance_m=float(m.group(2)), reported_by=t.vehicle_id))

    def _meant_to_meet(self, a: int, b: int) -> bool:
        """Two vehicles whose contact is the link itself, as the station's own count has it
        (mates are meant to meet): the members the latch is sent to, members of one agent,
        or members of two agents mated in the current phase (two merging ensembles: the
        paper's linked pair becomes one vehicle). Contacts of anyone else are collisions."""
        if self.latching is not None and frozenset((a, b)) in self.latching.docking:
            return True
        ctrl = self.controller
        if ctrl is None:
            return False
        plan = ctrl.plan
        agent_of = {v: k for k, agent in enumerate(plan.agents) for v in agent}
        ka, kb = agent_of.get(a), agent_of.get(b)
        if ka is None or kb is None:
            return False  # a vehicle out of the mission is nobody's mate
        return ka == kb or (plan.phase is not None and plan.phase.mates[ka] == kb)

    async def preflight(self) -> None:
        cfg, clock, st = self.cfg, self.station.clock, self.station
        await asyncio.gather(*(self._request_streams(t) for t in self.fleet))
        deadline = clock.now_s() + cfg.preflight_timeout_s
        while True:
            self._refuse_conflicts("preflight")
            problems = [p for p in map(self._not_ready, self.fleet) if p]
            if not problems:
                break
            if clock.now_s() > deadline:
                raise MissionError(f"preflight: not ready after {cfg.preflight_timeout_s:g} s: "
                                   + "; ".join(problems[:6]))
            missing_home = [t for t in self.fleet if t.home is None]
            if missing_home:
                await asyncio.gather(*(st.request_message(t.key, HOME_POSITION_ID)
                                       for t in missing_home), return_exceptions=True)
            await clock.sleep(0.25)
        reference = self.fleet[0].home
        assert reference is not None
        self.frame = CommonFrame(reference)
        self.setpoints = Setpoints(self.station, self.frame, cfg.altitude_m)
        for _ in range(ORIGIN_SAMPLES):
            for t in self.fleet:
                assert t.global_fix is not None and t.local_fix is not None
                self.frame.add_sample(t.vehicle_id, t.global_fix, t.local_fix)
            await clock.sleep(0.1)
        self.record(PreflightOk(self.now_s(), vehicles=[t.vehicle_id for t in self.fleet],
                                reference=[reference.lat_deg, reference.lon_deg,
                                           reference.alt_m]))

    async def _request_streams(self, t: VehicleTrack) -> None:
        """Ask for what the mission uses, at the rates it needs, on this link: the precise
        local position faster than the guidance rate, the rest slowly (a ground station's
        receive path is the bottleneck of a large fleet: docs/performance.md)."""
        st = self.station
        rates = {
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self.cfg.position_rate_hz,
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
            mavlink.MAVLINK_MSG_ID_ATTITUDE: 2.0,
            mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 2.0,
        }
        for msg_id, rate_hz in rates.items():
            try:
                await st.set_message_interval(t.key, msg_id, rate_hz)
            except CommandError as exc:  # what arrives anyway decides; say it if not ready
                self._stream_problems[t.vehicle_id] = str(exc)

    def _not_ready(self, t: VehicleTrack) -> str | None:
        why = []
        if t.gps_fix_type < GPS_3D_FIX:
            why.append("no 3D GPS fix")
        if t.home is None:
            why.append("no home position")
        if not t.prearm_ok:
            text = t.last_statustext
            why.append("pre-arm checks failing" + (f" ({text})" if text else ""))
        if t.global_fix is None or t.local_fix is None:
            why.append("no position")
        if why and t.vehicle_id in self._stream_problems:
            why.append(f"streams not set: {self._stream_problems[t.vehicle_id]}")
        return f"{t.name}: {', '.join(why)}" if why else None

    # --- take-off and offboard --------------------------------------------------------------
    @property
    def steer(self) -> Setpoints:
        """The setpoints to the vehicles (there are none before preflight fixed the frame)."""
        assert self.setpoints is not None, "no setpoints before preflight"
        return self.setpoints

    def _common_ned(self, t: VehicleTrack) -> NDArray[np.float64]:
        return self.steer.common_ned(t)

    async def take_off(self) -> None:
        cfg, st, clock = self.cfg, self.station, self.station.clock
        assert self.frame is not None
        amsl = self.frame.reference.alt_m + cfg.altitude_m

        async def one(t: VehicleTrack) -> None:
            if t.autopilot is AutopilotKind.ARDUPILOT:  # ArduCopter: GUIDED, arm, then take off
                await st.set_mode(t.key, offboard_mode(AutopilotKind.ARDUPILOT))
            await st.arm(t.key)
            await st.takeoff(t, amsl, cfg.altitude_m)

        await self._all(one)
        deadline = clock.now_s() + cfg.takeoff_timeout_s
        retakes: dict[int, int] = {}
        while True:
            low = [t for t in self.fleet
                   if not t.lost and -self._common_ned(t)[2] < cfg.altitude_m - 0.5]
            if not low:
                break
            # A vehicle that disarmed on the ground before it took off (PX4's auto-disarm when
            # the take-off came late, e.g. over a lossy link) is armed and sent off again.
            grounded = [t for t in low if not t.armed and retakes.get(t.vehicle_id, 0) < 3]
            for t in grounded:
                retakes[t.vehicle_id] = retakes.get(t.vehicle_id, 0) + 1
                log.warning("%s disarmed on the ground: arming and taking off again", t.name,
                            extra={"vehicle": t.vehicle_id})
            if grounded:
                results = await asyncio.gather(*(one(t) for t in grounded),
                                               return_exceptions=True)
                self._raise_first(results)
            self._refuse_conflicts("take-off")
            if clock.now_s() > deadline:
                names = ", ".join(f"{t.name} at {-self._common_ned(t)[2]:.1f} m" for t in low[:6])
                raise MissionError(f"take-off: not at {cfg.altitude_m:g} m after "
                                   f"{cfg.takeoff_timeout_s:g} s: {names}")
            await clock.sleep(0.2)
        self.record(TakeoffComplete(self.now_s(), altitude_m=cfg.altitude_m))

    async def enter_offboard(self) -> None:
        """Stream hold setpoints for 1 s (PX4 needs > 2 Hz before OFFBOARD), then switch."""
        clock = self.station.clock
        t_end = clock.now_s() + 1.0
        while clock.now_s() < t_end:
            for t in self.fleet:
                self._send_hold_setpoint(t)
            await clock.sleep(1.0 / self.cfg.rate_hz)

        async def one(t: VehicleTrack) -> None:
            if t.autopilot is AutopilotKind.PX4:
                await self.station.set_mode(t.key, offboard_mode(AutopilotKind.PX4))

        stream = asyncio.create_task(self._stream_hold_until_cancelled())
        try:
            await self._all(one)
            deadline = clock.now_s() + 5.0
            while not all(t.in_offboard for t in self.fleet):
                self._refuse_conflicts("offboard")
                if clock.now_s() > deadline:
                    names = ", ".join(f"{t.name} in {t.mode}" for t in self.fleet
                                      if not t.in_offboard)
                    raise MissionError(f"offboard: not following setpoints: {names}")
                await clock.sleep(0.1)
        finally:
            stream.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await stream
        self.record(OffboardEntered(self.now_s()))

    async def _stream_hold_until_cancelled(self) -> None:
        while True:
            for t in self.fleet:
                self._send_hold_setpoint(t)
            await self.station.clock.sleep(1.0 / self.cfg.rate_hz)

    def _send_hold_setpoint(self, t: VehicleTrack) -> None:
        self.steer.hold(t)

    async def _all(self, action: Callable[[VehicleTrack], Any]) -> None:
        """Run an action on every vehicle at once; the first failure names its vehicle."""
        results = await asyncio.gather(*(action(t) for t in self.fleet if not t.lost),
                                       return_exceptions=True)
        self._raise_first(results)

    @staticmethod
    def _raise_first(results: Sequence[Any]) -> None:
        for r in results:
            if isinstance(r, CommandError):
                raise MissionError(str(r))
            if isinstance(r, BaseException):
                raise r

    # --- the phases -------------------------------------------------------------------------
    async def fly_phases(self) -> None:
        """Guidance ticks at rate_hz until the linking completes or ends, then the last
        latches' answers."""
        ctrl = self._begin_linking()
        try:
            while not ctrl.finished:
                await self._tick()
        finally:
            self.fleet_watch.cancel()
        await self._settle_latches()

    def _begin_linking(self) -> LinkingController:
        cfg = self.cfg
        ids = [t.vehicle_id for t in self.fleet]
        self.controller = ctrl = LinkingController(ids, cfg.guidance, cfg.phase_timeout_s)
        ctrl.await_latches = True  # a pair's phase closes once its latch engaged (or not)
        self.latching = LatchCoordinator(self.station, self.fleet, ctrl, self.record,
                                         self.latches)
        self.mission_t0_s = self.station.clock.now_s()
        self._next_tick_s = self._next_progress_s = self.mission_t0_s
        self._last_pos = np.full((len(ids), 2), np.nan)
        self.fleet_watch.begin(self.fleet, ctrl, self.steer, self.mission_t0_s)
        return ctrl

    async def _tick(self) -> None:
        """One guidance tick: the watchdogs, then (unless paused) the guidance."""
        clock = self.station.clock
        # At most half the stall bound: a stopped fleet's clock is no station stall.
        reached = await clock.sleep_until(self._next_tick_s,
                                          max_wall_s=self.station_watch.stall_wall_s / 2)
        now = clock.now_s()
        self.station_watch.check_stall(now)
        if self._aborted(now) or self._fleet_gone(now) or not reached:
            return  # not reached: the fleet's clock stands still, nothing to steer yet
        self._keep_pace(now)
        self.fleet_watch.check_links(now)
        self.fleet_watch.check_failsafes(now)
        if self._aborted(now):
            return
        if self.state is StationState.PAUSED:  # hover where they are, no guidance
            for t in self._commanded():
                self._send_hold_setpoint(t)
            return
        self._guide(now)

    def _aborted(self, now: float) -> bool:
        """An abort was asked for (the operator, a signal, the failsafe policy): it ends the
        linking."""
        if self.abort_requested is None:
            return False
        assert self.controller is not None
        self.record(self.controller.abort(now, self.abort_requested))
        return True

    def _fleet_gone(self, now: float) -> bool:
        """The whole fleet silent for too long: it ends the linking."""
        reason = self.station_watch.check_silence(now)
        if reason is None:
            return False
        assert self.controller is not None
        self.record(self.controller.abort(now, reason))
        return True

    def _keep_pace(self, now: float) -> None:
        """The next tick one period on; fallen behind, skip the missed ticks, never burst."""
        period = 1.0 / self.cfg.rate_hz
        if now - self._next_tick_s > period:
            self.missed_ticks += int((now - self._next_tick_s) / period)
            self._next_tick_s = now
            if self.missed_ticks >= 20 and not self._warned_behind:
                self._warned_behind = True
                log.warning("warning: the station is falling behind (%d guidance ticks "
                            "missed); a lower --speed keeps it in step", self.missed_ticks)
        self._next_tick_s += period

    def _guide(self, now: float) -> None:
        """Positions in, the controller's tick, latches and velocity commands out."""
        ctrl, latching = self.controller, self.latching
        assert ctrl is not None and latching is not None
        fresh = self._read_positions(now)
        latching.confirm()
        latching.expire(now)
        for vid in self.fleet_watch.take_rejoined():
            ctrl.plan.rejoin_vehicle(vid)
        out = ctrl.tick(now, self._last_pos)
        self._take(out)
        if ctrl.finished:
            return
        self._command(out, fresh)
        if now >= self._next_progress_s:
            self._next_progress_s = now + self.cfg.progress_every_s
            self.say(self._progress_line(now, out.sample))

    def _read_positions(self, now: float) -> NDArray[np.bool_]:
        """Every mission vehicle's latest position (common frame) into `_last_pos`; which are
        fresh enough (`stale_s`) to steer by."""
        fresh = np.zeros(len(self.fleet), dtype=bool)
        for k, t in enumerate(self.fleet):
            if t.lost or t.local_fix is None:
                continue
            self._last_pos[k] = self._common_ned(t)[:2]
            fresh[k] = now - t.local_fix.received_s <= self.cfg.stale_s
        return fresh

    def _take(self, out: TickOutput) -> None:
        """The tick's events and sample to the listeners; its pairs to the latches."""
        for event in out.events:
            self.record(event)
        if out.sample is not None:
            self.samples.append(out.sample)
            for sample_listener in self.sample_listeners:
                sample_listener(out.sample)
        self._start_latches(out)

    def _start_latches(self, out: TickOutput) -> None:
        """APPROACH to the pairs a phase announced, ARM to those linked within delta."""
        latching = self.latching
        assert latching is not None
        for event in out.events:  # mates announced: their meeting is no collision
            if isinstance(event, PhaseStarted):
                for mate_a, mate_b in event.pairs:
                    latching.start(tuple(mate_a), tuple(mate_b), self._last_pos,
                                   LatchAction.APPROACH)
        for a, b in out.latch_requests:  # linked within delta: latch them physically
            latching.start(a, b, self._last_pos, LatchAction.ARM)

    def _command(self, out: TickOutput, fresh: NDArray[np.bool_]) -> None:
        """The tick's velocity to each vehicle steered by fresh telemetry; the others hold."""
        for k, t in enumerate(self.fleet):
            if t.lost:
                if self.fleet_watch.reengaging(t):  # coming back: hold it there
                    self._send_hold_setpoint(t)
                continue
            if not fresh[k]:
                self.fleet_watch.hold_stale(t)
                continue
            self.fleet_watch.fresh_again(t)
            v = out.vel_cmd_ne_m_s[k]
            self.steer.velocity(t, (float(v[0]), float(v[1])))

    async def _settle_latches(self) -> None:
        """The last latches' answers and reports, with hold setpoints streaming meanwhile."""
        latching = self.latching
        assert latching is not None
        stream = asyncio.create_task(self._stream_hold_until_cancelled())
        try:
            await latching.drain(timeout_wall_s=2.0 / self.cfg.speed + 1.0)
            await self.station.clock.sleep(LATCH_REPORT_WAIT_S)
            latching.confirm()
        finally:
            stream.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await stream
        latching.finish()

    def _commanded(self) -> list[VehicleTrack]:
        """The vehicles the station flies now."""
        return [t for t in self.fleet if not t.lost]

    def _progress_line(self, now: float, sample: TickSample | None) -> str:
        assert self.controller is not None
        lost = sum(t.lost for t in self.fleet)
        return progress_line(now, self.controller.plan, sample, connected=len(self.fleet) - lost,
                             lost=lost, not_offboard=sum(1 for t in self.fleet
                                                         if not t.lost and not t.in_offboard))

    # --- the end ----------------------------------------------------------------------------
    async def hold_all(self, reason: str) -> None:
        """HOLD for every vehicle in the mission; each must acknowledge it or show it in its
        heartbeat within END_CONFIRM_S, else it is named in `end_unconfirmed`."""
        flying = self._commanded()
        sent_s = self.station.clock.now_s()
        results = await asyncio.gather(*(self.station.hold(t) for t in flying),
                                       return_exceptions=True)
        failed = [str(r) for r in results if isinstance(r, BaseException)]
        acked = {t.vehicle_id for t, r in zip(flying, results, strict=True)
                 if not isinstance(r, BaseException)}
        self.record(Hold(self.now_s(), reason=reason, failed=failed))
        await self._confirm_end(flying, acked, sent_s, "HOLD",
                                lambda t: t.in_hold and t.heartbeat_s > sent_s)

    async def _confirm_end(self, flying: list[VehicleTrack], acked: set[int], sent_s: float,
                           what: str, shows: Callable[[VehicleTrack], bool]) -> None:
        clock = self.station.clock
        deadline = clock.now_s() + END_CONFIRM_S
        wall_deadline = time.monotonic() + max(END_CONFIRM_S / self.cfg.speed, 1.0)
        while True:
            missing = [t for t in flying if t.vehicle_id not in acked and not shows(t)]
            if not missing or clock.now_s() > deadline or time.monotonic() > wall_deadline:
                break
            await clock.sleep(0.1)
        unconfirmed = sorted(t.vehicle_id for t in missing)
        self.end_unconfirmed = sorted(set(self.end_unconfirmed) | set(unconfirmed))
        if unconfirmed:
            names = _first_ten(t.name for t in missing)
            log.warning("warning: %s not confirmed (no acknowledgement, not in the heartbeat) "
                        "by %s", what, names, extra={"vehicles": unconfirmed})
        self.record(EndConfirmed(
            self.now_s(), what=what,
            confirmed=sorted(t.vehicle_id for t in flying if t not in missing),
            unconfirmed=unconfirmed))

    async def land_all(self) -> None:
        clock = self.station.clock
        flying = self._commanded()
        await self._all(self.station.land)
        deadline = clock.now_s() + landing_timeout_s(self.cfg.altitude_m)
        while any(t.armed for t in flying):
            if clock.now_s() > deadline:
                names = ", ".join(t.name for t in flying if t.armed)
                raise MissionError(f"land: still armed after the landing timeout: {names}")
            await clock.sleep(0.25)
        self.record(Landed(self.now_s(), vehicles=[t.vehicle_id for t in flying]))

    async def run(self) -> RunResult:
        """Fly the whole mission; its diagnostics (logging, gcs.station) go to `say` too."""
        with lines_to("gcs.station", say=self.say, warn=self.say):
            return await self._run()

    async def _run(self) -> RunResult:
        error: str | None = None
        airborne = False
        try:
            await self.discover()
            self.state = StationState.PREFLIGHT
            await self.preflight()
            self.state = StationState.READY
            if not self.start_event.is_set():
                self.record(Ready(self.now_s(), vehicles=[t.vehicle_id for t in self.fleet]))
                self.say("ready: waiting for a start command")
            await self.start_event.wait()
            if self.abort_requested is not None:
                raise MissionError(f"not started: {self.abort_requested}")
            airborne = True
            self.state = StationState.TAKING_OFF
            await self.take_off()
            await self.enter_offboard()
            self.state = StationState.LINKING
            await self.fly_phases()
            ctrl = self.controller
            assert ctrl is not None
            self.state = StationState.HOLDING
            if ctrl.state is MissionState.COMPLETED:
                await self.hold_all("mission complete")
            else:
                error = ctrl.abort_reason
                await self.hold_all(f"mission aborted: {error}")
            self._land_decided = True
            if self.cfg.land or self.land_requested:
                self.state = StationState.LANDING
                await self.land_all()
                self.state = StationState.LANDED
        except (MissionError, CommandError) as exc:
            error = str(exc)
            self.state = StationState.FAILED
            if airborne and self.fleet:
                await self.hold_all(f"mission failed: {error}")
        except asyncio.CancelledError:
            error = "interrupted"
            if airborne and self.fleet:
                await self.hold_all("interrupted")
            raise
        result = self.result(error)
        # The verdict as an event too (events.jsonl, MQTT), judged as summary.json judges it.
        verdict = (judge(None, error=error) if self.controller is None
                   else judge_run(self.controller, result.meta))
        self.record(VerdictReached(self.now_s(), outcome=verdict.outcome.value,
                                   linked=verdict.linked, final_ensemble=verdict.final_ensemble,
                                   reasons=verdict.reasons))
        return result

    def result(self, error: str | None) -> RunResult:
        stats = self.station.links.stats
        links, clock = self.station.links, self.station.clock
        meta = {
            "backend": "mavlink",
            "connections": [str(e) for e in self.cfg.endpoints],
            "speed": self.cfg.speed,
            "rate_hz": self.cfg.rate_hz,
            "altitude_m": self.cfg.altitude_m,
            "signed": self.cfg.signing_key is not None,
            "autopilots": {str(t.vehicle_id): t.autopilot.value if t.autopilot else None
                           for t in self.fleet},
            "lost_vehicles": [t.vehicle_id for t in self.fleet if t.lost],
            "left_mission": {str(vid): why for vid, why
                             in sorted(self.fleet_watch.left_mission.items())},
            "on_failsafe": self.cfg.on_failsafe.value,
            "failsafes": self.fleet_watch.failsafes,
            "station_stalls": self.station_watch.stalls,
            "end_unconfirmed": self.end_unconfirmed,
            "collisions_reported_by_vehicles": self.collisions_reported,
            "docking_contacts_reported": self.docking_contacts,
            "latches": self.latches,
            "missed_ticks": self.missed_ticks,
            "clock": {"follows_vehicles": clock.follows_vehicles, "jumps_refused": clock.jumps,
                      "rebased": clock.rebased},
            "mavlink": {"messages_in": stats.messages_in, "messages_out": stats.messages_out,
                        "dropped": stats.dropped, "dropped_by_reason": stats.dropped_by_reason,
                        "duplicate_sources": {self.station.name(k): [f"{a}:{p}" for a, p in v]
                                              for k, v in links.conflicts.items()},
                        "peers": links.peer_count, "peers_forgotten": links.peers_forgotten,
                        "receive_buffer_bytes": links.rcvbuf_bytes},
            "error": error,
        }
        total = self.samples[-1].t_s - self.samples[0].t_s if self.samples else 0.0
        return RunResult(self.controller, self.events, self.samples, total, meta, error)


def install_signal_handlers(runner: MissionRunner, task: asyncio.Task[Any]) -> None:
    """Ctrl-C or SIGTERM: abort to HOLD at the next tick (never leave vehicles in OFFBOARD
    without setpoints); a second signal cancels at once (the runner still sends HOLD)."""
    loop = asyncio.get_running_loop()

    def on_signal(signame: str) -> None:
        runner.signalled = True
        if runner.abort_requested is None and runner.controller is not None:
            runner.request_abort(f"{signame} from the operator")
        else:
            task.cancel()

    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, on_signal, sig.name)


#: An edge of the mission (e.g. the MQTT bridge): given the runner, an async context that
#: runs beside the mission (subscribing with runner.listeners) and ends with it.
Edge = Callable[[MissionRunner], contextlib.AbstractAsyncContextManager[Any]]


async def run_mission(
    cfg: RunConfig,
    on_event: Callable[[MissionEvent], None] | None = None,
    say: Callable[[str], None] | None = None,
    edges: Sequence[Edge] = (),
) -> RunResult:
    """Connect, fly the whole mission, and return what happened (the caller writes it)."""
    cfg.out_dir.mkdir(parents=True, exist_ok=True)
    tlog = TlogWriter(cfg.out_dir / "telemetry.tlog")
    try:
        async with contextlib.AsyncExitStack() as stack:
            station = await stack.enter_async_context(
                Station(cfg.endpoints, cfg.speed, cfg.signing_key, tlog, cfg.lost_timeout_s)
            )
            for network, ep in enumerate(cfg.endpoints):
                if ep.mode is LinkMode.LISTEN and ep.port == 0 and say is not None:
                    # Port 0: the OS chose it; say which, for whoever starts the vehicles.
                    say(f"listening on udp {ep.host}:{station.links.local_port(network)}")
            runner = MissionRunner(cfg, station, on_event, say)
            for edge in edges:
                await stack.enter_async_context(edge(runner))
            task = asyncio.current_task()
            assert task is not None
            install_signal_handlers(runner, task)
            try:
                result = await runner.run()
            except asyncio.CancelledError:
                result = runner.result("interrupted")
                result.interrupted = True
            if runner.signalled:
                result.interrupted = True
            return result
    finally:
        tlog.close()
