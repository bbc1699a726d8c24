"""The common frame both ways: the vehicles' positions in it, and what the station sends a
vehicle to fly, a horizontal velocity at the mission's altitude.

Every setpoint is SET_POSITION_TARGET_LOCAL_NED in the vehicle's own local frame; the
mission's positions are in the common frame (gcs.station.frame), fixed at preflight. How a
firmware holds the altitude while it flies a horizontal velocity is its profile's
(`Profile.velocity_setpoint`, gcs.station.profiles).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.station.frame import CommonFrame
from gcs.station.station import Station
from gcs.station.vehicles import VehicleTrack


class Setpoints:
    """The mission's setpoints to each vehicle, in the common frame fixed at preflight."""

    def __init__(self, station: Station, frame: CommonFrame, altitude_m: float) -> None:
        self.station = station
        self.frame = frame
        self.altitude_m = altitude_m

    def common_ned(self, t: VehicleTrack) -> NDArray[np.float64]:
        """The vehicle's latest local position in the common frame (north, east, down m)."""
        assert t.local_fix is not None
        return self.frame.to_common(t.vehicle_id, t.local_fix)

    def read_positions(self, fleet: list[VehicleTrack], now: float, stale_s: float,
                       into: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Every mission vehicle's latest position (common frame, north and east) into the
        rows of `into` (a lost one keeps its last); which are fresh enough (`stale_s`) to
        steer by."""
        fresh = np.zeros(len(fleet), dtype=bool)
        for k, t in enumerate(fleet):
            if t.lost or t.local_fix is None:
                continue
            into[k] = self.common_ned(t)[:2]
            fresh[k] = now - t.local_fix.received_s <= stale_s
        return fresh

    def altitude_of(self, t: VehicleTrack) -> float:
        """Its height above the common frame's reference (m)."""
        return float(-self.common_ned(t)[2])

    def _target_local_down(self, t: VehicleTrack) -> float:
        return self.frame.local_down_for(t.vehicle_id, -self.altitude_m)

    def velocity(self, t: VehicleTrack, vel_ne: tuple[float, float]) -> None:
        """Fly north/east at vel_ne (m/s), holding the mission's altitude."""
        down_now = t.local_fix.down_m if t.local_fix is not None else None
        setpoint = t.profile.velocity_setpoint(vel_ne, self._target_local_down(t), down_now)
        self.station.send_velocity(t, setpoint)

    def hold(self, t: VehicleTrack) -> None:
        """Stay where it is, at the mission's altitude (zero velocity)."""
        self.velocity(t, (0.0, 0.0))
