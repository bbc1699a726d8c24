"""What the ground station does differently for each autopilot firmware: one module per
firmware (`px4.py`, `ardupilot.py`) implementing `base.Profile`, and `profile_for` (registry.py)
to find a vehicle's (`VehicleTrack.profile`). No other station code branches on the firmware.
"""

from gcs.station.profiles.base import ModeRequest, Profile, VelocitySetpoint
from gcs.station.profiles.registry import PROFILES, profile_for

__all__ = ["PROFILES", "ModeRequest", "Profile", "VelocitySetpoint", "profile_for"]
