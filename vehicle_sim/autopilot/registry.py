"""The personalities link-sim offers, by `--autopilot` name.

A world is configured with a personality (an instance) or an AutopilotKind, which names the
default personality of that firmware here. A new personality needs its file and, to be
offered on the command line, one entry below.
"""

from __future__ import annotations

from collections.abc import Mapping

from linkwire.modes import AutopilotKind
from vehicle_sim.autopilot.ardupilot import ArduCopter, ArduCopterPreset
from vehicle_sim.autopilot.personality import Personality
from vehicle_sim.autopilot.px4 import PX4

PERSONALITIES: Mapping[str, Personality] = {p.name: p for p in (PX4(), ArduCopter())}
#: The personality an AutopilotKind stands for in-process (a WorldConfig given a kind): for
#: ArduCopter the preset one (streams on, ready at boot), as runs and tests that talk to the
#: autopilot without asking for streams expect; `link-sim --autopilot ardupilot` is ArduCopter
#: SITL's behaviour.
DEFAULTS: Mapping[AutopilotKind, Personality] = {
    AutopilotKind.PX4: PERSONALITIES["px4"],
    AutopilotKind.ARDUPILOT: ArduCopterPreset(),
}


def personality_of(spec: AutopilotKind | Personality) -> Personality:
    return DEFAULTS[spec] if isinstance(spec, AutopilotKind) else spec
