"""`Mission`: the real ground station (gcs.station.runner's `run_mission`) driven by a test.

Against a `SimFleet` the station binds `udpin://127.0.0.1:0` (the OS chooses the port, the
fleet is told it); against connection URLs it listens where they say (real PX4 or ArduPilot
SITL, or vehicles). The station waits, ready, after preflight (as `link-gcs serve` does), so a
test can go step by step (`preflight`, `take_off`, `start`, `until`, `pause`, `resume`,
`abort`, `land`) or at once (`run_to_end`). Leaving the context ends a mission still flying
with an abort (every vehicle in HOLD, confirmed), and writes the usual run directory
(summary.json, events.jsonl, telemetry.tlog, samples; figures when asked) in `out_dir`.

Deadlines are simulated seconds: on the virtual clock they are the loop's seconds, on the
wall clock they are divided by the speed.
"""

from __future__ import annotations

import asyncio
import contextlib
import difflib
import enum
import math
from collections.abc import AsyncIterator, Callable, Sequence
from dataclasses import fields
from pathlib import Path
from types import TracebackType
from typing import Any

from gcs.cli_outdir import write_outputs
from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint, EndpointMode, parse_url
from gcs.mission.events import EVENT_CLASSES, EventKind, Failsafe, MissionEvent
from gcs.report.recorder import RunRecorder, in_progress_summary, recording_edge
from gcs.report.rundir import build_failed_summary
from gcs.station.config import RunConfig, RunResult
from gcs.station.policy import FailsafePolicy
from gcs.station.runner import MissionRunner, run_mission
from linktest.errors import FleetInUseError, NotEnteredError
from linktest.fleet import SimFleet
from linktest.outcome import Outcome, PhaseOutcome

#: The default deadline of a step (simulated s).
STEP_TIMEOUT_S = 300.0


class MissionError(Exception):
    """The mission ended (or could not go on) before what a step waited for: why, one line."""


class CommandRefusedError(Exception):
    """The station refused an operator command in its state (pause before the phases, ...)."""


class Step(enum.Enum):
    """How far a `Mission` has gone."""

    CREATED = "created"
    FLYING = "flying"  # the station's task runs
    ENDED = "ended"


#: Events that come before the flight starts (waiting for them does not start it).
_BEFORE_START = frozenset({EventKind.PREFLIGHT_OK, EventKind.READY})


#: The events' names (events.jsonl's "event"), as `until` takes them.
EVENT_NAMES = sorted(k.value for k in EventKind)


def event_kind(event: object) -> EventKind:
    """The kind a test named: an `EventKind` or its events.jsonl name; ValueError listing the
    names for an unknown one, TypeError for anything else."""
    if isinstance(event, EventKind):
        return event
    if isinstance(event, str):
        try:
            return EventKind(event)
        except ValueError:
            close = difflib.get_close_matches(event, EVENT_NAMES, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ValueError(f"unknown event {event!r}{hint}: the events are "
                             f"{', '.join(EVENT_NAMES)}") from None
    raise TypeError(f"an event is its events.jsonl name (a str) or an EventKind, got "
                    f"{type(event).__name__} {event!r}")


def match_fields(kind: EventKind) -> list[str]:
    """The fields of an event of this kind that `until(kind, **match)` can match (not t_s)."""
    return [f.name for f in fields(EVENT_CLASSES[kind]) if f.name != "t_s"]


def check_match(kind: EventKind, match: dict[str, Any]) -> None:
    """ValueError listing the kind's fields when `match` names a field it does not have."""
    known = match_fields(kind)
    unknown = [name for name in match if name not in known]
    if not unknown:
        return
    guesses = [g for name in unknown for g in difflib.get_close_matches(name, known, n=1)]
    hint = f" (did you mean {', '.join(guesses)}?)" if guesses else ""
    has = f"its fields are {', '.join(known)}" if known else "it has no fields to match"
    raise ValueError(f"until({kind.value!r}): {kind.value} has no field "
                     f"{', '.join(unknown)}{hint}: {has} (the deadline is timeout_sim_s=)")


def _event_matches(event: MissionEvent, kind: EventKind, match: dict[str, Any]) -> bool:
    if event.kind is not kind:
        return False
    return all(getattr(event, name, None) == value for name, value in match.items())


class Mission:
    """The linking mission of a test (an async context manager)."""

    def __init__(
        self,
        fleet: SimFleet | None = None,
        *,
        out_dir: Path,
        connect: Sequence[str] = (),
        count: int | None = None,
        speed: float | None = None,
        guidance: GuidanceParams | None = None,
        altitude_m: float = 10.0,
        land: bool = False,
        phase_timeout_s: float = 300.0,
        preflight_timeout_s: float = 60.0,
        lost_timeout_s: float = 3.0,
        on_failsafe: str = "reengage",
        rejoin: bool = True,
        figures: bool = False,
        say: Callable[[str], None] | None = None,
    ) -> None:
        if fleet is None and not connect:
            raise ValueError("a Mission needs a SimFleet or connection URLs")
        if fleet is not None and connect:
            raise ValueError("a Mission flies a SimFleet or connection URLs, not both")
        endpoints: list[Endpoint]
        if fleet is not None:
            endpoints = [Endpoint(EndpointMode.LISTEN, "127.0.0.1", 0)]
            n = fleet.count if count is None else count
            pace = fleet.speed if speed is None else speed
        else:
            endpoints = [parse_url(u) for u in connect]
            if count is None:
                raise ValueError("count is needed with connection URLs")
            n, pace = count, 1.0 if speed is None else speed
        self.fleet = fleet
        self.out_dir = Path(out_dir)
        self.figures = figures
        self.say = say
        self.cfg = RunConfig(
            count=n, endpoints=tuple(endpoints), out_dir=self.out_dir, speed=pace,
            altitude_m=altitude_m, land=land,
            guidance=guidance or GuidanceParams(speed_limit_m_s=5.0),
            preflight_timeout_s=preflight_timeout_s, phase_timeout_s=phase_timeout_s,
            lost_timeout_s=lost_timeout_s, wait_for_start=True,
            on_failsafe=FailsafePolicy(on_failsafe), rejoin=rejoin)
        self.events: list[MissionEvent] = []
        self.step = Step.CREATED
        self.runner: MissionRunner | None = None
        self.outcome: Outcome | None = None
        self._recorder = RunRecorder(self.out_dir)
        self._changed = asyncio.Event()
        self._attached = asyncio.Event()
        self._task: asyncio.Task[RunResult] | None = None
        #: Whether the station waits at READY (after `preflight()`) instead of flying on.
        self._hold_at_ready = False
        #: The fleet's message counts when this mission began (the outcome counts its own).
        self._messages_before: dict[int, dict[str, int]] = {}

    # --- the context ---------------------------------------------------------------------
    async def __aenter__(self) -> Mission:
        if self.step is not Step.CREATED:
            raise NotEnteredError(f"the Mission writing to {self.out_dir} has flown: a Mission "
                                  "flies once, make a new one for another flight")
        fleet = self.fleet
        if fleet is not None:
            fleet.require_open(f"Mission(out_dir={str(self.out_dir)!r})")
            if fleet.flown_by is not None:
                raise FleetInUseError(
                    f"this SimFleet is flown by the Mission writing to {fleet.flown_by}: "
                    "leave that Mission's `async with` before entering another (missions "
                    "in turn), or give each Mission a SimFleet of its own")
        meta = {"backend": "mavlink", "connections": [str(e) for e in self.cfg.endpoints]}
        self._recorder.open(in_progress_summary(meta=meta))
        if fleet is not None:
            fleet.flown_by = self.out_dir
            self._messages_before = {v.sysid: v.messages for v in fleet.vehicles}
        self._task = asyncio.get_running_loop().create_task(
            run_mission(self.cfg, self._on_event, self.say,
                        edges=[recording_edge(self._recorder), self._edge]),
            name="link-gcs station")
        self.step = Step.FLYING
        waiter = asyncio.ensure_future(self._attached.wait())
        await asyncio.wait([waiter, self._task], return_when=asyncio.FIRST_COMPLETED)
        waiter.cancel()
        if self._task.done():
            await self._finish()
            raise MissionError(self.outcome.error if self.outcome else "the station ended")
        return self

    async def __aexit__(self, exc_type: type[BaseException] | None,
                        exc: BaseException | None, tb: TracebackType | None) -> None:
        task = self._task
        if task is not None and not task.done():
            try:
                self.abort("the test ended" if exc is None else f"the test failed: {exc!r}")
            except (CommandRefusedError, MissionError):
                task.cancel()  # the runner still sends HOLD to a fleet in the air
        await self._finish()

    @contextlib.asynccontextmanager
    async def _edge(self, runner: MissionRunner) -> AsyncIterator[None]:
        self.runner = runner
        if self.fleet is not None:
            self.fleet.attach(("127.0.0.1", runner.station.transport.local_port(0)))
        self._attached.set()
        yield

    def _on_event(self, event: MissionEvent) -> None:
        self.events.append(event)
        self._changed.set()
        if event.kind is EventKind.READY and not self._hold_at_ready:
            self._start_if_ready()

    def _start_if_ready(self) -> None:
        """Start the flight once the station is ready (and not yet started)."""
        runner = self.runner
        if runner is not None and not runner.start_event.is_set() and any(
                e.kind is EventKind.READY for e in self.events):
            self._command(runner.command_start())

    @property
    def listen_port(self) -> int:
        """The port the station listens on (the OS chose it for `udpin://...:0`)."""
        self._require_entered("listen_port")
        return self._runner.station.transport.local_port(0)

    @property
    def time_s(self) -> float:
        """The station's clock (simulated s since the fleet was first heard): the time its
        events carry. The fleet's own clock (`SimFleet.time_s`) runs the same, from when the
        fleet started."""
        self._require_entered("time_s")
        return self._runner.now_s()

    # --- waiting -------------------------------------------------------------------------
    def _wall_s(self, sim_s: float) -> float:
        return sim_s / self.cfg.speed

    async def until(self, event: str | EventKind, *, timeout_sim_s: float = STEP_TIMEOUT_S,
                    **match: Any) -> MissionEvent:
        """Wait for an event of this kind (events.jsonl's "event" name) whose fields match;
        an event that already happened counts. Waiting for anything after preflight starts
        the flight (a mission held at `preflight()` goes on). MissionError if the mission
        ends first or the deadline passes."""
        kind = event_kind(event)
        check_match(kind, match)
        self._require_entered(f"until({kind.value!r})")
        if kind not in _BEFORE_START:
            self._hold_at_ready = False  # "until X" flies on to X
            self._start_if_ready()
        what = f"{kind.value} {match}" if match else kind.value
        seen = 0
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self._wall_s(timeout_sim_s)
        while True:
            for e in self.events[seen:]:
                if _event_matches(e, kind, match):
                    return e
            seen = len(self.events)
            if self._task is None or self._task.done():
                raise MissionError(f"the mission ended before {what}: "
                                   f"{self._why_ended()}".rstrip(": "))
            left = deadline - loop.time()
            self._changed.clear()
            changed = asyncio.ensure_future(self._changed.wait())
            done, _ = await asyncio.wait([changed, self._task], timeout=max(left, 0.0),
                                         return_when=asyncio.FIRST_COMPLETED)
            changed.cancel()
            if not done:  # the timer fired (not `left <= 0`: a float left below the
                # clock's resolution would fire the timer at once, forever)
                raise MissionError(f"no {what} within {timeout_sim_s:g} simulated s")

    def _why_ended(self) -> str:
        if self._task is not None and self._task.done() and not self._task.cancelled():
            exc = self._task.exception()
            if exc is not None:
                return str(exc)
            return self._task.result().error or "it completed"
        return ""

    def _require_entered(self, what: str) -> None:
        if self.step is Step.CREATED:
            raise NotEnteredError(
                f"mission.{what}: the Mission is not entered: use it as `async with "
                "Mission(...) as mission:` (the plugin enters its mission fixture around an "
                "async test)")

    # --- steps ---------------------------------------------------------------------------
    async def preflight(self, timeout_sim_s: float = STEP_TIMEOUT_S) -> None:
        """Until every vehicle passed preflight; the station then waits, ready, until
        `start()`, `take_off()`, `run_to_end()` or an `until` of a later event."""
        self._require_entered("preflight()")
        self._hold_at_ready = True
        await self.until(EventKind.READY, timeout_sim_s=timeout_sim_s)

    def start(self) -> None:
        """Let the station take off and fly the phases: now when it is ready, else as soon
        as it is."""
        self._require_entered("start()")
        self._hold_at_ready = False
        self._start_if_ready()

    async def take_off(self, timeout_sim_s: float = STEP_TIMEOUT_S) -> None:
        """Start, and wait until the fleet is in the air and in offboard (the phases
        begin at once after)."""
        await self.until(EventKind.OFFBOARD_ENTERED, timeout_sim_s=timeout_sim_s)

    def pause(self) -> None:
        self._require_entered("pause()")
        self._command(self._runner.command_pause())

    def resume(self) -> None:
        self._require_entered("resume()")
        self._command(self._runner.command_resume())

    def abort(self, reason: str = "abort from the test") -> None:
        """End the phases now: every vehicle in HOLD (the verdict is then a failure)."""
        self._require_entered("abort()")
        if self._task is None or self._task.done():
            return
        self._command(self._runner.command_abort(reason))

    def land(self) -> None:
        """Land every vehicle at the end (or now, when the phases are flying)."""
        self._require_entered("land()")
        self._command(self._runner.command_land())

    async def run_to_end(self, timeout_sim_s: float = 1200.0) -> Outcome:
        """Start if not started, fly to the end, and return the outcome. Past the deadline
        the mission is aborted (every vehicle in HOLD) and the outcome says so."""
        self._require_entered("run_to_end()")
        if self._task is None:
            raise MissionError("the station did not start")
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self._wall_s(timeout_sim_s)
        self._hold_at_ready = False
        self._start_if_ready()
        left = max(deadline - loop.time(), 0.0)
        done, _ = await asyncio.wait([self._task], timeout=left)
        if not done:
            self.abort(f"no end within {timeout_sim_s:g} simulated s")
        return await self._finish()

    @property
    def _runner(self) -> MissionRunner:
        if self.runner is None:
            raise MissionError("the station is not running")
        return self.runner

    def _command(self, refused: str | None) -> None:
        if refused is not None:
            raise CommandRefusedError(refused)

    # --- the end -------------------------------------------------------------------------
    async def _finish(self) -> Outcome:
        if self.outcome is not None:
            return self.outcome
        if self._task is None:  # refused before the station started
            raise MissionError("the station did not start")
        error: str | None = None
        result: RunResult | None = None
        try:
            result = await self._task
        except asyncio.CancelledError:
            error = "interrupted"
        except Exception as exc:  # an endpoint that could not bind, ...
            error = str(exc)
        self.step = Step.ENDED
        if self.fleet is not None and self.fleet.flown_by == self.out_dir:
            self.fleet.flown_by = None
        self.outcome = self._write(result, error)
        return self.outcome

    def _write(self, result: RunResult | None, error: str | None) -> Outcome:
        meta: dict[str, Any] = {} if result is None else dict(result.meta)
        if self.fleet is not None:
            meta["link_sim"] = {"collisions": self.fleet.collisions,
                                "time_s": round(self.fleet.time_s, 3),
                                "messages": self._messages_flown(self.fleet)}
            (self.out_dir / "link-sim.log").write_text(
                "".join(line + "\n" for line in self.fleet.lines))
        events = self.events if result is None else result.events
        if result is None or result.controller is None:
            why = error or (result.error if result else None) or "the mission never started"
            vehicles = [int(v) for v in meta.get("autopilots", {})]
            summary = build_failed_summary(vehicles, events, why, {**meta, "error": why})
            self._recorder.extend_events(events)
            self._recorder.summary(summary)
            self._recorder.close()
        else:
            summary = write_outputs(self.out_dir, result.controller, result.events,
                                    result.samples, result.total_time_s, meta=meta,
                                    figures=self.figures, recorder=self._recorder)
        return outcome_of(summary, events, self.out_dir,
                          None if self.fleet is None else self.fleet.collisions)


    def _messages_flown(self, fleet: SimFleet) -> dict[str, dict[str, int]]:
        """Per vehicle, the messages of its GCS channel since this mission began."""
        out: dict[str, dict[str, int]] = {}
        for v in fleet.vehicles:
            before = self._messages_before.get(v.sysid, {})
            out[str(v.sysid)] = {k: n - before.get(k, 0) for k, n in v.messages.items()}
        return out


def outcome_of(summary: dict[str, Any], events: list[MissionEvent], run_dir: Path,
               true_collisions: int | None) -> Outcome:
    """An `Outcome` from a summary.json and the mission's events."""
    min_sep = summary.get("min_nonmate_separation_m")
    return Outcome(
        linked=bool(summary.get("linked")),
        verdict=str(summary.get("outcome", "failed")),
        reasons=list(summary.get("reasons", [])),
        phases=[PhaseOutcome(int(p["index"]),
                             None if p.get("duration_s") is None else float(p["duration_s"]),
                             p.get("pairs", []))
                for p in summary.get("phases", [])],
        total_time_s=float(summary.get("total_time_s") or 0.0),
        min_nonmate_separation_m=(None if min_sep is None or not math.isfinite(min_sep)
                                  else float(min_sep)),
        collisions=int(summary.get("collisions") or 0),
        lost_vehicles=[int(v) for v in summary.get("lost_vehicles", [])],
        left_mission={int(k): str(v) for k, v in summary.get("left_mission", {}).items()},
        failsafes=[e for e in events if isinstance(e, Failsafe)],
        commands_refused=list(summary.get("commands_refused", [])),
        error=summary.get("error"),
        run_dir=run_dir,
        summary=summary,
        events=list(events),
        true_collisions=true_collisions,
        messages={int(sysid): {str(k): int(n) for k, n in counts.items()}
                  for sysid, counts in (summary.get("link_sim") or {}).get("messages",
                                                                            {}).items()},
    )
