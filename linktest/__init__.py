"""Scripted mission tests: a simulated fleet and the real ground station in one event loop.

The stable names of the API (docs/scripted-tests.md):

- `SimFleet`, `SimVehicle`, `Fault`: link-sim's autopilots in process, on loopback UDP;
- `Mission`, `Outcome`, `PhaseOutcome`, `MissionError`, `CommandRefusedError`: the station;
- `NotEnteredError`, `FleetInUseError`: a test's mistakes in using them (linktest.errors);
- `run`: run a test's coroutine on the virtual clock (or the wall clock);
- `VirtualTimeLoop`: the event loop behind the virtual clock.

Each name is imported from its module when first used (`from linktest import Mission` as
ever), so that importing one light module of the package (`linktest.scenario`, which reads a
scenario file) does not load the fleet's sockets and the whole station with it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from linktest.errors import FleetInUseError, NotEnteredError
    from linktest.faults import Fault
    from linktest.fleet import SimFleet, SimVehicle
    from linktest.mission import CommandRefusedError, Mission, MissionError
    from linktest.outcome import Outcome, PhaseOutcome
    from linktest.runner import run
    from linktest.virtual_loop import VirtualTimeLoop

#: Where each name of the API lives.
_HOMES = {
    "CommandRefusedError": "linktest.mission",
    "Fault": "linktest.faults",
    "FleetInUseError": "linktest.errors",
    "Mission": "linktest.mission",
    "MissionError": "linktest.mission",
    "NotEnteredError": "linktest.errors",
    "Outcome": "linktest.outcome",
    "PhaseOutcome": "linktest.outcome",
    "SimFleet": "linktest.fleet",
    "SimVehicle": "linktest.fleet",
    "VirtualTimeLoop": "linktest.virtual_loop",
    "run": "linktest.runner",
}

__all__ = [
    "CommandRefusedError",
    "Fault",
    "FleetInUseError",
    "Mission",
    "MissionError",
    "NotEnteredError",
    "Outcome",
    "PhaseOutcome",
    "SimFleet",
    "SimVehicle",
    "VirtualTimeLoop",
    "run",
]


def __getattr__(name: str) -> Any:
    home = _HOMES.get(name)
    if home is None:
        raise AttributeError(f"module 'linktest' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # once: the next use is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
