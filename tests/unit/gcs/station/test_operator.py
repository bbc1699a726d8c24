"""The operator's commands as a transition table (gcs.station.operator): every state and
command has an entry, and the table decides as the runner's command hooks used to."""

from __future__ import annotations

import itertools

import pytest

from gcs.mqtt.commands import CommandName
from gcs.station.operator import TRANSITIONS, OperatorCommand, StationState, decide

S, C = StationState, OperatorCommand


def old_rules(state: StationState, command: OperatorCommand, started: bool,  # noqa: PLR0911
              land_decided: bool) -> StationState | str:
    """The runner's command_* hooks before the table, as they were written."""
    v = state.value
    if command is C.START:
        if started:
            return f"already started (state {v})"
        return state if state is S.READY else f"not ready to start yet (state {v})"
    if command is C.PAUSE:
        return S.PAUSED if state is S.LINKING else f"only a linking mission can pause (state {v})"
    if command is C.RESUME:
        return S.LINKING if state is S.PAUSED else f"not paused (state {v})"
    if command is C.ABORT:
        if state in (S.HOLDING, S.LANDING, S.LANDED, S.FAILED):
            return f"nothing to abort (state {v})"
        return state
    if state in (S.LANDING, S.LANDED, S.FAILED):
        return f"cannot land now (state {v})"
    if state in (S.CONNECTING, S.PREFLIGHT, S.READY):
        return f"the vehicles are not flying (state {v})"
    if land_decided:
        return f"the mission is over (state {v}): land from the vehicles' GCS"
    return state


def test_every_state_and_command_has_an_entry() -> None:
    assert set(TRANSITIONS) == set(itertools.product(S, C))


@pytest.mark.parametrize("started", [False, True])
@pytest.mark.parametrize("end_decided", [False, True])
def test_the_table_decides_as_the_hooks_did(started: bool, end_decided: bool) -> None:
    for state, command in itertools.product(S, C):
        assert decide(state, command, started=started, end_decided=end_decided) == old_rules(
            state, command, started, end_decided), (state, command)


def test_the_mqtt_commands_are_the_operators() -> None:
    assert CommandName is OperatorCommand
    assert [c.value for c in CommandName] == ["start", "pause", "resume", "abort", "land"]
