"""The linking mission, written once against positions in and velocity commands out.

`LinkingController` is sans-I/O: the in-process backend (gcs.sim) and the MAVLink ground
station both feed it positions each guidance tick and fly the commands it returns.
"""

from gcs.mission.controller import LinkingController, MissionState, TickOutput
from gcs.mission.events import EventKind, MissionEvent

__all__ = ["EventKind", "LinkingController", "MissionEvent", "MissionState", "TickOutput"]
