"""The MAVLink channels of a simulated vehicle.

A channel is one MAVLink endpoint of one vehicle (PX4 SITL's two UDP ports per instance); the
autopilot addresses what it sends to a channel, or to ALL_CHANNELS. ("Link" is the mission's
word, the paper's pairing of vehicles, and is not used for this here.)
"""

from __future__ import annotations

from enum import IntEnum
from typing import Final


class Channel(IntEnum):
    """A vehicle's channels, by index."""

    GCS = 0  # to the ground station's port (14550 by default)
    API = 1  # to the offboard API's port (14540 + instance by default)


#: Outbox address of a message for every channel of the vehicle.
ALL_CHANNELS: Final = -1
