"""The linking mission, written once against positions in and velocity commands out.

`LinkingController` is sans-I/O: the in-process backend (gcs.sim) and the MAVLink ground
station both feed it positions each guidance tick and fly the commands it returns. Its
output and the station's are `MissionEvent`s, one dataclass a kind (gcs.mission.events).
"""

from gcs.mission.controller import LinkingController, MissionState, TickOutput
from gcs.mission.events import EventKind, MissionEvent, event_from_json

__all__ = ["EventKind", "LinkingController", "MissionEvent", "MissionState", "TickOutput",
           "event_from_json"]
