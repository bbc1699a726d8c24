"""What the station does when a vehicle leaves offboard control mid-mission (`--on-failsafe`):
a plain enum, so that what reads a configuration (the scenario files) needs nothing of the
station's I/O."""

from __future__ import annotations

import enum


class FailsafePolicy(enum.Enum):
    """What the station does when a vehicle leaves offboard control mid-mission."""

    REENGAGE = "reengage"  # stream setpoints, switch back; drop it after `failsafe_tries`
    DROP = "drop"  # take it out of the mission at once (its mate pairs again)
    ABORT = "abort"  # end the mission: HOLD for everyone, a failed verdict
