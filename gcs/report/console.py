"""Live progress on the terminal: one line per mission event worth a person's attention, and
the station's periodic progress line (`progress_line`)."""

from __future__ import annotations

import contextlib
import contextvars
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from gcs.guidance import LinkingPlan
from gcs.mission import MissionEvent
from gcs.mission.controller import TickSample
from gcs.mission.events import (
    Collision,
    CollisionReported,
    DuplicateSysid,
    EndConfirmed,
    Failsafe,
    FailsafeRecovered,
    FleetHeard,
    Hold,
    Landed,
    LatchNotEngaged,
    MissionAborted,
    OffboardEntered,
    PairLinked,
    PhaseCompleted,
    PhaseStarted,
    PreflightOk,
    RouteChanged,
    StationLate,
    StationStalled,
    TakeoffComplete,
    VehicleBack,
    VehicleHeld,
    VehicleLost,
    VehicleRejoined,
    VirtualLink,
)


def _fmt(event: MissionEvent) -> str | None:  # noqa: PLR0911 - one return per event kind
    match event:
        case PhaseStarted():
            return (f"phase {event.phase}/{event.of}: {len(event.agents)} agents, "
                    f"{len(event.pairs)} pair(s)")
        case PairLinked(pair=[a, b], separation_m=float() as separation_m):
            return (f"  linked {a} + {b} at {event.distance_m * 100:.1f} cm: a standoff link "
                    f"(no latch), flown {separation_m:.2f} m apart")
        case PairLinked(pair=[a, b]):
            return f"  linked {a} + {b} at {event.distance_m * 100:.1f} cm"
        case PhaseCompleted():
            return f"phase {event.phase} complete in {event.duration_s:.1f} s"
        case Collision():
            return f"COLLISION: vehicles {event.vehicles} closer than {event.radius_m} m"
        case MissionAborted():
            return f"mission aborted: {event.reason}"
        case VehicleLost():
            return (f"LOST vehicle {event.vehicle}: {event.reason}; the mission goes on "
                    "without it")
        case VehicleBack():
            return f"vehicle {event.vehicle} is back ({event.note})"
        case VehicleHeld():
            return f"holding vehicle {event.vehicle}: {event.reason}"
        case Failsafe():
            return f"FAILSAFE: vehicle {event.vehicle} {event.reason}: {event.action}"
        case FailsafeRecovered():
            return (f"vehicle {event.vehicle} follows the setpoints again "
                    f"(try {event.attempt})")
        case VehicleRejoined():
            return f"vehicle {event.vehicle} rejoins the mission at the next phase"
        case StationStalled():
            return f"the station stalled for {event.wall_s:.2f} s (wall); {event.note}"
        case StationLate():
            return (f"the station is late: its freshest telemetry is {event.age_s:.2f} s old "
                    f"and its last setpoint lasted {event.setpoint_life_s:.2f} s (simulated; "
                    f"{event.wall_s:.2f} s wall); {event.note}")
        case FleetHeard():
            return f"vehicles heard again after {event.silent_wall_s:.1f} s (wall) of silence"
        case DuplicateSysid():
            return f"DUPLICATE SYSID: {event.reason}"
        case RouteChanged(new=[host, port]):
            return f"vehicle {event.vehicle} now heard from {host}:{port}"
        case CollisionReported():
            return (f"COLLISION reported by vehicle {event.reported_by}: vehicles "
                    f"{event.vehicles} at {event.distance_m:.2f} m")
        case EndConfirmed(unconfirmed=[_, *_]):
            return f"{event.what} NOT confirmed by vehicle(s) {event.unconfirmed}"
        case LatchNotEngaged(pair=[a, b]):
            return f"  LATCH NOT ENGAGED {a} + {b}: {event.reason}"
        case VirtualLink(pair=[a, b]):
            return f"  virtual link {a} + {b} ({event.reason})"
        case PreflightOk():
            return (f"preflight OK: {len(event.vehicles)} vehicles, GPS, home and pre-arm "
                    "checks")
        case TakeoffComplete():
            return f"every vehicle at {event.altitude_m:g} m"
        case OffboardEntered():
            return "every vehicle follows the ground station's setpoints"
        case Hold():
            failed = (f" (not acknowledged: {'; '.join(event.failed)})" if event.failed
                      else "")
            return f"HOLD: {event.reason}{failed}"
        case Landed():
            return f"landed and disarmed: {len(event.vehicles)} vehicles"
    return None


def progress_printer(quiet: bool, out: Callable[[str], None] = print) -> Callable[
    [MissionEvent], None
]:
    """An on_event callback printing `[   t s] what happened` lines (nothing when quiet)."""

    def on_event(event: MissionEvent) -> None:
        if quiet:
            return
        text = _fmt(event)
        if text is not None:
            out(f"[{event.t_s:7.1f} s] {text}")

    return on_event


def progress_line(now_s: float, plan: LinkingPlan, sample: TickSample | None, *, connected: int,
                  lost: int, not_offboard: int) -> str:
    """`[   t s] phase k/n | pair distances (m): ... | c connected, l lost[, f not in
    offboard]`: the station's progress every `progress_every_s` (the first 8 distances)."""
    phase = plan.phase.index if plan.phase else len(plan.history)
    dists = ""
    if sample is not None and sample.pair_distance_m.size:
        shown = ", ".join(f"{d:.2f}" for d in sample.pair_distance_m[:8])
        more = " ..." if sample.pair_distance_m.size > 8 else ""
        dists = f" | pair distances (m): {shown}{more}"
    held = f", {not_offboard} not in offboard" if not_offboard else ""
    return (f"[{now_s:7.1f} s] phase {phase}/{plan.total_phases}"
            f"{dists} | {connected} connected, {lost} lost{held}")


# --- diagnostics: the `logging` records of gcs, as terminal lines ------------------------------
#: Each module of gcs logs its diagnostics to its own logger (`logging.getLogger(__name__)`,
#: the vehicle in `extra={"vehicle": id}`). Whoever runs a part of gcs and shows lines to a
#: person names, for the time it runs (`lines_to`), where that part's records go: their
#: message alone, the line the terminal always showed. The sinks are per asyncio task (a
#: context variable, inherited by the tasks it starts), so two missions in one process each
#: see their own; records nobody routes go only where the application's logging sends them.


@dataclass(frozen=True)
class LineSink:
    logger: str  # the records of this logger and of its children
    say: Callable[[str], None] | None  # INFO (and below)
    warn: Callable[[str], None] | None  # WARNING and above


_SINKS: contextvars.ContextVar[tuple[LineSink, ...]] = contextvars.ContextVar(
    "gcs_line_sinks", default=())


class _SinkHandler(logging.Handler):
    """On the `gcs` logger: a record's message to the sinks of the task that logged it."""

    def emit(self, record: logging.LogRecord) -> None:
        for sink in _SINKS.get():
            if record.name == sink.logger or record.name.startswith(sink.logger + "."):
                out = sink.warn if record.levelno >= logging.WARNING else sink.say
                if out is not None:
                    try:
                        out(record.getMessage())
                    except Exception:  # a terminal gone away must not stop the mission
                        self.handleError(record)


_HANDLER = _SinkHandler()


def _install() -> None:
    root = logging.getLogger("gcs")
    if _HANDLER not in root.handlers:
        root.addHandler(_HANDLER)  # also keeps Python's last-resort stderr printer quiet
        if root.level == logging.NOTSET:
            root.setLevel(logging.INFO)


@contextlib.contextmanager
def lines_to(logger: str, *, say: Callable[[str], None] | None = None,
             warn: Callable[[str], None] | None = None) -> Iterator[None]:
    """While inside: the records of `logger` (and its children) logged by this task, or by
    tasks it starts, go to `say` (INFO) and `warn` (WARNING and above) as their messages."""
    _install()
    token = _SINKS.set((*_SINKS.get(), LineSink(logger, say, warn)))
    try:
        yield
    finally:
        _SINKS.reset(token)
