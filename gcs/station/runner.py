"""The linking mission over MAVLink: preflight, arm, take off, offboard, phases, hold or land.

The station's decisions are `supervisor.FleetSupervisor`, sans I/O: the watchdogs, the
failsafe policy, the guidance (driving `gcs.mission.LinkingController`, the same code as the
in-process backend's) and the operator's commands. `MissionRunner` is its adapter: it reads as
the mission goes (`run`), each step a part of its own:

- `preflight.Preflight`: the fleet discovered and checked, the common frame fixed;
- `flight.Flight`: take-off, offboard, and the end (HOLD or LAND), confirmed by each vehicle;
- the phases (`fly_phases`, below): at every guidance tick the runner sleeps until it is due,
  reads the telemetry into a `TickInput`, calls `FleetSupervisor.tick` and carries out its
  `TickActions` (velocity and hold setpoints by `setpoints.Setpoints`, mode switches); the
  latches (`latches.LatchCoordinator`) are the supervisor's port to the latch commands;
- `operator`: the operator's commands (MQTT) as a table of state transitions;
- `sightings.Sightings`: duplicate sysids, route changes and the vehicles' collision reports.

Safety rules (docs/ground-station.md, "What the station promises"):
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
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gcs.loopclock import wall_s
from gcs.mavlink.tlog import TlogWriter
from gcs.mission import LinkingController, MissionEvent, MissionState
from gcs.mission.controller import TickSample
from gcs.mission.events import PreflightOk, Ready, VerdictReached
from gcs.mission.verdict import judge, judge_run
from gcs.report.console import lines_to
from gcs.report.rundir import linking_time_s
from gcs.station.commands import CommandError
from gcs.station.config import (
    RunConfig,
    RunResult,
    StationError,
    config_meta,
    station_meta,
)
from gcs.station.flight import Flight
from gcs.station.frame import CommonFrame
from gcs.station.latches import LatchCoordinator
from gcs.station.operator import OperatorCommand, StationState, install_signal_handlers
from gcs.station.policy import FailsafePolicy
from gcs.station.preflight import Preflight, accuracy_line, refuse_conflicts
from gcs.station.setpoints import Setpoints
from gcs.station.sightings import Sightings
from gcs.station.station import Station
from gcs.station.supervisor import FleetSupervisor, TickActions, TickInput
from gcs.station.takeover import refuse_taken_fleet
from gcs.station.vehicles import VehicleTrack

__all__ = [
    "Edge",
    "FailsafePolicy",
    "MissionRunner",
    "RunConfig",
    "RunResult",
    "StationError",
    "StationState",
    "install_signal_handlers",
    "run_mission",
]

log = logging.getLogger(__name__)

#: After the last link, how long (simulated s) to wait for the vehicles' LATCH reports.
LATCH_REPORT_WAIT_S = 0.5


class MissionRunner:
    """The adapter around the sans-I/O `FleetSupervisor`: sleeps until each guidance tick,
    reads the telemetry in, carries the setpoints and mode switches out; and the mission's
    steps before and after the phases, which wait on the vehicles."""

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
        self.frame: CommonFrame | None = None
        self.setpoints: Setpoints | None = None  # from preflight on (the common frame)
        self.latching: LatchCoordinator | None = None  # from the first phase on
        #: The station's decisions: the watchdogs, the failsafe policy, the guidance, the
        #: operator's commands (gcs.station.supervisor).
        self.supervisor = FleetSupervisor(cfg, self.record, station.name, station.others)
        self.start_event = asyncio.Event()
        if self.supervisor.started:
            self.start_event.set()
        self.signalled = False  # Ctrl-C or SIGTERM (exit 130), not an operator's abort
        self.mission_t0_s = 0.0
        #: The latch counts (gcs.station.latches): physical, virtual, refused, unengaged.
        self.latches = {"physical": 0, "virtual": 0, "refused": 0, "unengaged": 0}
        self.checks = Preflight(cfg, station)
        self.flight = Flight(cfg, station, self.record)
        self.sightings = Sightings(station, self.supervisor, self.record)
        self._mode_switches: set[asyncio.Task[None]] = set()
        station.table.on_statustext = self.sightings.on_statustext
        station.transport.on_conflict = self.sightings.on_conflict
        station.transport.on_route_change = self.sightings.on_route_change

    # --- what the supervisor decides, as the edges see it ------------------------------------
    @property
    def state(self) -> StationState:
        return self.supervisor.state

    @state.setter
    def state(self, state: StationState) -> None:
        self.supervisor.state = state

    @property
    def fleet(self) -> list[VehicleTrack]:
        return self.supervisor.fleet

    @property
    def controller(self) -> LinkingController | None:
        return self.supervisor.controller

    @controller.setter
    def controller(self, controller: LinkingController | None) -> None:
        self.supervisor.controller = controller

    @property
    def abort_requested(self) -> str | None:
        return self.supervisor.abort_requested

    @property
    def missed_ticks(self) -> int:
        return self.supervisor.missed_ticks

    # --- events ---------------------------------------------------------------------------
    def now_s(self) -> float:
        """The station's clock (simulated s): when an event happens."""
        return self.station.clock.now_s()

    def record(self, event: MissionEvent) -> None:
        self.events.append(event)
        for listener in self.listeners:
            listener(event)

    @property
    def linking_started(self) -> bool:
        """Whether the phases have begun (an abort then ends them in HOLD)."""
        return self.controller is not None

    def request_abort(self, reason: str) -> None:
        self.supervisor.request_abort(reason)
        self.start_event.set()  # a station waiting for start stops waiting

    # --- operator commands (MQTT): each returns None when accepted, else why not -------------
    def command(self, command: OperatorCommand, reason: str | None = None) -> str | None:
        """An operator's command, by the table of gcs.station.operator: None when accepted,
        else why not (one line). `reason` is an abort's."""
        refused = self.supervisor.command(command, self.station.clock.now_s(), reason)
        if self.supervisor.started:
            self.start_event.set()
        return refused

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

    # --- before the phases -----------------------------------------------------------------
    async def discover(self) -> None:
        """The first `count` autopilots heard are the fleet (the others are ignored)."""
        cfg = self.cfg
        waited_from_wall_s = wall_s()
        known = await self.checks.wait_for_fleet()
        self.supervisor.fleet = known[: cfg.count]
        self.station.clock_keys = {t.key for t in self.fleet}
        refuse_conflicts(self.station, self.fleet, "preflight")
        await refuse_taken_fleet(self.station, self.fleet, "preflight")
        if len(known) > cfg.count:
            extra = ", ".join(t.name for t in known[cfg.count:])
            log.info("flying the first %d vehicles; ignoring %s", cfg.count, extra)
        autopilots = ", ".join(sorted({t.autopilot.value for t in self.fleet if t.autopilot}))
        self.say(f"connected: {len(self.fleet)} vehicles ({autopilots}) after "
                 f"{wall_s() - waited_from_wall_s:.1f} s (wall)")

    async def preflight(self) -> None:
        """Every vehicle ready; the common frame at the first one's home."""
        reference = await self.checks.wait_until_ready(self.fleet)
        self.frame = CommonFrame(reference)
        self.setpoints = Setpoints(self.station, self.frame, self.cfg.altitude_m)
        await self.checks.sample_origins(self.fleet, self.frame)
        accuracy = accuracy_line(self.fleet, self.cfg.guidance)
        if accuracy is not None:
            self.say(accuracy)
        self.record(PreflightOk(self.now_s(), vehicles=[t.vehicle_id for t in self.fleet],
                                reference=[reference.lat_deg, reference.lon_deg,
                                           reference.alt_m]))

    @property
    def steer(self) -> Setpoints:
        """The setpoints to the vehicles (there are none before preflight fixed the frame)."""
        assert self.setpoints is not None, "no setpoints before preflight"
        return self.setpoints

    async def take_off(self) -> None:
        assert self.frame is not None
        await self.flight.take_off(self.fleet, self.frame, self.steer)

    async def enter_offboard(self) -> None:
        await self.flight.enter_offboard(self.fleet, self.steer)

    # --- the phases -------------------------------------------------------------------------
    async def fly_phases(self) -> None:
        """Guidance ticks at rate_hz until the linking completes or ends, then the last
        latches' answers."""
        self._begin_linking()
        try:
            while not self.supervisor.finished:
                await self._tick()
        finally:
            self.supervisor.end()
            for task in self._mode_switches:
                task.cancel()
        await self._settle_latches()

    def _begin_linking(self) -> None:
        cfg, sup = self.cfg, self.supervisor
        ids = [t.vehicle_id for t in self.fleet]
        ctrl = LinkingController(ids, cfg.guidance, cfg.phase_timeout_s)
        ctrl.await_latches = True  # a pair's phase closes once its latch engaged (or not)
        self.latching = LatchCoordinator(self.station, self.fleet, ctrl, self.record,
                                         self.latches)
        self.sightings.latching = self.latching
        self.mission_t0_s = self.station.clock.now_s()
        sup.begin(self.fleet, ctrl, self.latching, self.steer.altitude_of, self.mission_t0_s)

    async def _tick(self) -> None:
        """One guidance tick: sleep until it is due, the telemetry in, the supervisor's
        decisions out."""
        sup, clock, station = self.supervisor, self.station.clock, self.station
        # At most half the stall bound: a stopped fleet's clock is no station stall.
        reached = await clock.sleep_until(sup.next_tick_s, max_wall_s=sup.stall_wall_s / 2)
        now = clock.now_s()
        fresh = self.steer.read_positions(self.fleet, now, self.cfg.stale_s, sup.positions_ne_m)
        station.others.reattribute(station.transport.routes)
        seen = TickInput(
            now_s=now, wall_s=wall_s(), reached=reached,
            last_fleet_message_wall_s=station.last_fleet_message_wall,
            longest_fleet_gap_wall_s=station.longest_fleet_gap_wall_s,
            positions_ne_m=sup.positions_ne_m, fresh=fresh,
            ages_s=np.array([math.inf if t.lost else station.position_age_s(t.key)
                             for t in self.fleet], dtype=np.float64),
            other_news=station.others.take_news())
        self._carry_out(sup.tick(seen))

    def _carry_out(self, actions: TickActions) -> None:
        """A tick's decisions to the vehicles, its sample and progress to the listeners."""
        if actions.reset_fleet_gap:
            self.station.longest_fleet_gap_wall_s = 0.0
        for t, vel_ne_m_s in actions.setpoints:
            if vel_ne_m_s is None:
                self.steer.hold(t)
            else:
                self.steer.velocity(t, vel_ne_m_s)
        for t in actions.mode_switches:
            task = asyncio.create_task(self._switch_back(t))
            self._mode_switches.add(task)
            task.add_done_callback(self._mode_switches.discard)
        if actions.sample is not None:
            self.samples.append(actions.sample)
            for sample_listener in self.sample_listeners:
                sample_listener(actions.sample)
        if actions.progress is not None:
            self.say(actions.progress)

    async def _switch_back(self, t: VehicleTrack) -> None:
        """A re-engage's mode switch (OFFBOARD, GUIDED); the supervisor then waits for the
        heartbeat that shows it."""
        with contextlib.suppress(CommandError):
            await self.station.set_mode(t.key, t.profile.offboard_mode())
        self.supervisor.mode_switch_done(t.vehicle_id, self.station.clock.now_s())

    async def _settle_latches(self) -> None:
        """The last latches' answers and reports, with hold setpoints streaming meanwhile."""
        latching = self.latching
        assert latching is not None
        stream = asyncio.create_task(self.flight.stream_hold(self.fleet, self.steer))
        try:
            await latching.drain(timeout_wall_s=2.0 / self.cfg.speed + 1.0)
            await self.station.clock.sleep(LATCH_REPORT_WAIT_S)
            latching.confirm()
        finally:
            stream.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await stream
        latching.finish()

    # --- the end ----------------------------------------------------------------------------
    async def hold_all(self, reason: str) -> None:
        await self.flight.hold_all(self.supervisor.commanded(), reason)

    async def land_all(self) -> None:
        await self.flight.land_all(self.supervisor.commanded())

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
                if not self.start_event.is_set():  # a listener (linktest) may start it at once
                    self.say("ready: waiting for a start command")
            await self.start_event.wait()
            if self.abort_requested is not None:
                raise StationError(f"not started: {self.abort_requested}")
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
            self.supervisor.end_decided = True
            if self.cfg.land or self.supervisor.land_requested:
                self.state = StationState.LANDING
                await self.land_all()
                self.state = StationState.LANDED
        except (StationError, CommandError) as exc:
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
        """What happened so far, with summary.json's `meta` of the MAVLink run."""
        meta = {
            **config_meta(self.cfg, self.fleet),
            "lost_vehicles": [t.vehicle_id for t in self.fleet if t.lost],
            "left_mission": {str(vid): why for vid, why
                             in sorted(self.supervisor.left_mission.items())},
            "failsafes": self.supervisor.failsafes,
            "station_stalls": self.supervisor.stalls,
            "end_unconfirmed": self.flight.end_unconfirmed,
            "collisions_reported_by_vehicles": self.sightings.collisions_reported,
            "vehicle_collisions": self.sightings.reported,
            "docking_contacts_reported": self.sightings.docking_contacts,
            "latches": self.latches,
            "formation_max_drift_m": (self.supervisor.formation
                                      and round(self.supervisor.formation.max_drift_m, 3)),
            "missed_ticks": self.missed_ticks,
            "lateness": {**self.supervisor.lateness.meta(),
                         "max_queue_wait_wall_s": round(
                             self.station.transport.max_received_age_wall_s, 3),
                         "largest_read_batch": self.station.transport.largest_read_batch},
            **station_meta(self.station),
            "error": error,
        }
        return RunResult(self.controller, self.events, self.samples,
                         linking_time_s(self.events, self.samples), meta, error)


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
                Station(cfg.endpoints, cfg.speed, cfg.signing_key, tlog, cfg.lost_timeout_s,
                        forward=cfg.forward, forward_commands=cfg.forward_commands,
                        # said at once: a datagram callback runs outside lines_to's task
                        on_forward_refused=say or log.warning, on_link=say or log.warning)
            )
            for line in station.opening_lines() if say is not None else ():
                say(line)  # type: ignore[misc]  # say is not None here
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
