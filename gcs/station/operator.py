"""The station's states and the operator's commands between them, as one table; and the
operator's signals (Ctrl-C, SIGTERM: `install_signal_handlers`).

`TRANSITIONS[(state, command)]` is the state the station is in once it accepted the command,
or a `Refusal` (why not, one line). Two rules are not the state's alone and are checked
before the table (`decide`): a mission started once is not started again (`link-gcs run`
starts at once, `serve` on the first start), and once the end is decided (HOLD sent and
confirmed, landing or not) a land request is refused. What an accepted command does besides
(the pause clock, the abort) is the runner's (`MissionRunner.command`).

Accepted commands change the state only where the table says so: start in READY stays READY
(the runner then takes off), abort and land keep the state until the mission loop acts on
them (HOLDING, LANDING).
"""

from __future__ import annotations

import asyncio
import contextlib
import enum
import signal
from dataclasses import dataclass
from typing import Any, Protocol


class StationState(enum.Enum):
    """Where the station's mission stands (published over MQTT, checked by operator commands)."""

    CONNECTING = "connecting"
    PREFLIGHT = "preflight"
    READY = "ready"  # preflight done, waiting for a start command (`link-gcs serve`)
    TAKING_OFF = "taking_off"
    LINKING = "linking"
    PAUSED = "paused"
    HOLDING = "holding"  # linking over (complete or aborted), vehicles in HOLD
    LANDING = "landing"
    LANDED = "landed"
    FAILED = "failed"


class OperatorCommand(enum.Enum):
    START = "start"
    PAUSE = "pause"  # hold everyone where they are; the phase clock stops
    RESUME = "resume"
    ABORT = "abort"  # end the linking, every vehicle in HOLD
    LAND = "land"


@dataclass(frozen=True)
class Refusal:
    """Why a command is refused in a state; `{state}` is replaced by the state's name."""

    why: str

    def text(self, state: StationState) -> str:
        return self.why.format(state=state.value)


S, C = StationState, OperatorCommand
_NOT_READY = Refusal("not ready to start yet (state {state})")
_NOT_LINKING = Refusal("only a linking mission can pause (state {state})")
_NOT_PAUSED = Refusal("not paused (state {state})")
_NOTHING_TO_ABORT = Refusal("nothing to abort (state {state})")
_CANNOT_LAND = Refusal("cannot land now (state {state})")
_NOT_FLYING = Refusal("the vehicles are not flying (state {state})")
_OVER = {S.HOLDING, S.LANDING, S.LANDED, S.FAILED}

#: (state, command) -> the state after the command, or why it is refused.
TRANSITIONS: dict[tuple[StationState, OperatorCommand], StationState | Refusal] = {
    **{(s, C.START): s if s is S.READY else _NOT_READY for s in S},
    **{(s, C.PAUSE): S.PAUSED if s is S.LINKING else _NOT_LINKING for s in S},
    **{(s, C.RESUME): S.LINKING if s is S.PAUSED else _NOT_PAUSED for s in S},
    **{(s, C.ABORT): _NOTHING_TO_ABORT if s in _OVER else s for s in S},
    **{(s, C.LAND): s for s in (S.TAKING_OFF, S.LINKING, S.PAUSED, S.HOLDING)},
    **{(s, C.LAND): _NOT_FLYING for s in (S.CONNECTING, S.PREFLIGHT, S.READY)},
    **{(s, C.LAND): _CANNOT_LAND for s in (S.LANDING, S.LANDED, S.FAILED)},
}
del S, C

_ALREADY_STARTED = Refusal("already started (state {state})")
_MISSION_OVER = Refusal("the mission is over (state {state}): land from the vehicles' GCS")


def decide(state: StationState, command: OperatorCommand, *, started: bool,
           end_decided: bool) -> StationState | str:
    """The state after `command` in `state`, or why it is refused (one line).

    started: the mission was started (or told to stop waiting for a start); end_decided: the
    mission's end was sent and confirmed, so that a land request comes too late."""
    if command is OperatorCommand.START and started:
        return _ALREADY_STARTED.text(state)
    outcome = TRANSITIONS[(state, command)]
    if isinstance(outcome, Refusal):
        return outcome.text(state)
    if command is OperatorCommand.LAND and end_decided:
        return _MISSION_OVER.text(state)
    return outcome


class Interruptible(Protocol):
    """What a signal acts on: `gcs.station.runner.MissionRunner`."""

    signalled: bool

    @property
    def abort_requested(self) -> str | None: ...
    @property
    def linking_started(self) -> bool: ...

    def request_abort(self, reason: str) -> None: ...


def install_signal_handlers(runner: Interruptible, task: asyncio.Task[Any]) -> None:
    """Ctrl-C or SIGTERM: abort to HOLD at the next tick (never leave vehicles in OFFBOARD
    without setpoints); a second signal cancels at once (the runner still sends HOLD)."""
    loop = asyncio.get_running_loop()

    def on_signal(signame: str) -> None:
        runner.signalled = True
        if runner.abort_requested is None and runner.linking_started:
            runner.request_abort(f"{signame} from the operator")
        else:
            task.cancel()

    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, on_signal, sig.name)
