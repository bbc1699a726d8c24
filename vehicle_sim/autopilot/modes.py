"""Flight modes a simulated autopilot reports that the wire contract (linkwire.modes) does not
name: PX4's Orbit, which is POSCTL with the sub mode ORBIT (PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT),
as PX4's commander reports NAVIGATION_STATE_ORBIT. `linkwire.modes.PX4Mode` keeps only the
modes a ground station of this project asks for; this one is entered by MAV_CMD_DO_ORBIT.
"""

from __future__ import annotations

from enum import Enum

from pymavlink import mavutil

#: PX4_CUSTOM_SUB_MODE_POSCTL_ORBIT (pymavlink has no name for it).
SUB_MODE_POSCTL_ORBIT = 1


class PX4SimMode(Enum):
    """PX4 modes as (main mode, sub mode), with PX4Mode's interface."""

    ORBIT = (mavutil.PX4_CUSTOM_MAIN_MODE_POSCTL, SUB_MODE_POSCTL_ORBIT)

    @property
    def main(self) -> int:
        return int(self.value[0])

    @property
    def sub(self) -> int:
        return int(self.value[1])

    @property
    def custom_mode(self) -> int:
        return (self.main << 16) | (self.sub << 24)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> PX4SimMode | None:
        for mode in cls:
            if mode.value == (main, sub):
                return mode
        return None
