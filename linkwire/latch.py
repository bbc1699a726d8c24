"""The project's physical latch over MAVLink, as both sides speak it (docs/mavlink.md).

COMMAND_LONG MAV_CMD_USER_1 to the vehicle that latches: param1 = the mate's sysid, param2 =
a `LatchAction`. The vehicle reports its rigid group in NAMED_VALUE_INT `LATCH_REPORT_NAME`,
value = the lowest sysid in the group (its own sysid when unlatched), at 1 Hz and on change.
"""

from __future__ import annotations

import enum

from pymavlink.dialects.v20 import ardupilotmega as mavlink

#: The latch command: MAV_CMD_USER_1 (31010).
MAV_CMD_LATCH = mavlink.MAV_CMD_USER_1
#: NAMED_VALUE_INT name of the latch report.
LATCH_REPORT_NAME = "LATCH"


class LatchAction(enum.IntEnum):
    """param2 of the latch command."""

    RELEASE = 0  # leave the rigid group, disarm the latch
    ARM = 1  # engage within the capture distance (at once if already within it)
    APPROACH = 2  # the mate is coming: no collision between the two groups, no engagement yet
