"""A command received (COMMAND_LONG or COMMAND_INT) and the MAV_RESULT it is answered with.

The values commands.py's handlers, the personalities and the parts that carry out a command
(reposition.py, orbit.py, failures.py) share; they sit below all of them in the layering.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink


class Result(int, Enum):
    """MAV_RESULT values the autopilot answers with."""

    ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = mavlink.MAV_RESULT_DENIED
    UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
    FAILED = mavlink.MAV_RESULT_FAILED


@dataclass
class Command:
    """A COMMAND_LONG or COMMAND_INT, with params 5-7 as floats (lat/lon in degrees)."""

    command: int
    params: tuple[float, float, float, float, float, float, float]
    src_system: int
    src_component: int
    channel: int
    is_int: bool = False
    frame: int = -1  # COMMAND_INT's MAV_FRAME (a COMMAND_LONG has none)
