"""The personalities link-sim offers, by `--autopilot` name.

A world is configured with a personality (an instance) or an AutopilotKind, which names the
default personality of that firmware here. A new personality needs its file and, to be
offered on the command line, one entry below.
"""

from __future__ import annotations

from collections.abc import Mapping

from linkwire.modes import AutopilotKind
from vehicle_sim.autopilot.ardupilot import ArduCopter
from vehicle_sim.autopilot.personality import Personality
from vehicle_sim.autopilot.px4 import PX4

PERSONALITIES: Mapping[str, Personality] = {p.name: p for p in (PX4(), ArduCopter())}
#: The personality an AutopilotKind stands for.
DEFAULTS: Mapping[AutopilotKind, Personality] = {
    AutopilotKind.PX4: PERSONALITIES["px4"],
    AutopilotKind.ARDUPILOT: PERSONALITIES["ardupilot"],
}


def personality_of(spec: AutopilotKind | Personality) -> Personality:
    return DEFAULTS[spec] if isinstance(spec, AutopilotKind) else spec
