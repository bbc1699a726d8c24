"""Which profile the station uses for each autopilot firmware: the one place that maps an
`AutopilotKind` to its profile (a new firmware is its module and one line here)."""

from __future__ import annotations

from gcs.station.profiles.ardupilot import ArduCopterProfile
from gcs.station.profiles.base import Profile
from gcs.station.profiles.px4 import PX4Profile
from linkwire.modes import AutopilotKind

PROFILES: dict[AutopilotKind, Profile] = {
    AutopilotKind.PX4: PX4Profile(),
    AutopilotKind.ARDUPILOT: ArduCopterProfile(),
}


def profile_for(kind: AutopilotKind) -> Profile:
    """The station's profile of this firmware."""
    return PROFILES[kind]
