"""Live progress on the terminal: one line per mission event worth a person's attention, and
the station's periodic progress line (`progress_line`)."""

from __future__ import annotations

import contextlib
import contextvars
import logging
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from gcs.guidance import LinkingPlan
from gcs.mission import EventKind, MissionEvent
from gcs.mission.controller import TickSample


def _fmt(event: MissionEvent) -> str | None:  # noqa: PLR0911 - one return per event kind
    d = event.details
    k = event.kind
    if k is EventKind.PHASE_STARTED:
        return f"phase {d['phase']}/{d['of']}: {len(d['agents'])} agents, {len(d['pairs'])} pair(s)"
    if k is EventKind.PAIR_LINKED:
        a, b = d["pair"]
        return f"  linked {a} + {b} at {d['distance_m'] * 100:.1f} cm"
    if k is EventKind.PHASE_COMPLETED:
        return f"phase {d['phase']} complete in {d['duration_s']:.1f} s"
    if k is EventKind.COLLISION:
        return f"COLLISION: vehicles {d['vehicles']} closer than {d['radius_m']} m"
    if k is EventKind.MISSION_ABORTED:
        return f"mission aborted: {d['reason']}"
    if k is EventKind.VEHICLE_LOST:
        return f"LOST vehicle {d['vehicle']}: {d['reason']}; the mission goes on without it"
    if k is EventKind.VEHICLE_BACK:
        return f"vehicle {d['vehicle']} is back ({d['note']})"
    if k is EventKind.VEHICLE_HELD:
        return f"holding vehicle {d['vehicle']}: {d['reason']}"
    if k is EventKind.FAILSAFE:
        return f"FAILSAFE: vehicle {d['vehicle']} {d['reason']}: {d['action']}"
    if k is EventKind.FAILSAFE_RECOVERED:
        return f"vehicle {d['vehicle']} follows the setpoints again (try {d['attempt']})"
    if k is EventKind.VEHICLE_REJOINED:
        return f"vehicle {d['vehicle']} rejoins the mission at the next phase"
    if k is EventKind.STATION_STALLED:
        return f"the station stalled for {d['wall_s']:.2f} s (wall); {d['note']}"
    if k is EventKind.FLEET_HEARD:
        return f"vehicles heard again after {d['silent_wall_s']:.1f} s (wall) of silence"
    if k is EventKind.DUPLICATE_SYSID:
        return f"DUPLICATE SYSID: {d['reason']}"
    if k is EventKind.ROUTE_CHANGED:
        return f"vehicle {d['vehicle']} now heard from {d['new'][0]}:{d['new'][1]}"
    if k is EventKind.COLLISION_REPORTED:
        return (f"COLLISION reported by vehicle {d['reported_by']}: vehicles {d['vehicles']} at "
                f"{d['distance_m']:.2f} m")
    if k is EventKind.END_CONFIRMED and d["unconfirmed"]:
        return f"{d['what']} NOT confirmed by vehicle(s) {d['unconfirmed']}"
    if k is EventKind.LATCH_NOT_ENGAGED:
        return f"  LATCH NOT ENGAGED {d['pair'][0]} + {d['pair'][1]}: {d['reason']}"
    if k is EventKind.VIRTUAL_LINK:
        return f"  virtual link {d['pair'][0]} + {d['pair'][1]} ({d['reason']})"
    if k is EventKind.PREFLIGHT_OK:
        return f"preflight OK: {len(d['vehicles'])} vehicles, GPS, home and pre-arm checks"
    if k is EventKind.TAKEOFF_COMPLETE:
        return f"every vehicle at {d['altitude_m']:g} m"
    if k is EventKind.OFFBOARD_ENTERED:
        return "every vehicle follows the ground station's setpoints"
    if k is EventKind.HOLD:
        failed = f" (not acknowledged: {'; '.join(d['failed'])})" if d.get("failed") else ""
        return f"HOLD: {d['reason']}{failed}"
    if k is EventKind.LANDED:
        return f"landed and disarmed: {len(d['vehicles'])} vehicles"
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
