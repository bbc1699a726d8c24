"""One common frame for the fleet, never by assuming that local frames coincide.

Each vehicle's LOCAL_POSITION_NED is relative to its own origin (where it booted, as on a real
PX4). The common frame is a local tangent plane (NED) at a reference point, the home of the
first vehicle. For every vehicle the station estimates where its origin sits in that frame:
offset = NED(GLOBAL_POSITION_INT) - LOCAL_POSITION_NED, converted with pymap3d's
geodetic2ned and averaged over the samples taken while the fleet waits on the ground (which
averages away the 1e-7 degree (~1 cm) quantisation of GLOBAL_POSITION_INT). From then on a
vehicle's common-frame position is its precise local position plus its offset.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pymap3d
from numpy.typing import NDArray

from gcs.station.vehicles import GlobalFix, LocalFix


@dataclass
class OriginEstimate:
    samples: list[tuple[float, float, float]] = field(default_factory=list)
    _mean: NDArray[np.float64] | None = field(default=None, repr=False, compare=False)
    _mean_floats: tuple[float, float, float] | None = field(default=None, repr=False,
                                                            compare=False)

    def add(self, offset_ned_m: tuple[float, float, float]) -> None:
        self.samples.append(offset_ned_m)
        self._mean = None
        self._mean_floats = None

    @property
    def offset_ned_m(self) -> NDArray[np.float64]:
        """The samples' mean (computed once per new sample: read at every guidance tick)."""
        if self._mean is None:
            mean: NDArray[np.float64] = np.mean(np.array(self.samples), axis=0)
            mean.setflags(write=False)  # shared by every reader
            self._mean = mean
        return self._mean

    @property
    def offset_ned_floats_m(self) -> tuple[float, float, float]:
        """The same mean as Python floats (for one vehicle's position, cheaper than numpy)."""
        if self._mean_floats is None:
            n, e, d = self.offset_ned_m.tolist()
            self._mean_floats = (n, e, d)
        return self._mean_floats


class CommonFrame:
    def __init__(self, reference: GlobalFix) -> None:
        self.reference = reference
        self.origins: dict[int, OriginEstimate] = {}

    def ned_of(self, fix: GlobalFix) -> tuple[float, float, float]:
        n, e, d = pymap3d.geodetic2ned(
            fix.lat_deg, fix.lon_deg, fix.alt_m,
            self.reference.lat_deg, self.reference.lon_deg, self.reference.alt_m,
        )
        return float(n), float(e), float(d)

    def add_sample(self, vehicle_id: int, global_fix: GlobalFix, local_fix: LocalFix) -> None:
        n, e, d = self.ned_of(global_fix)
        offset = (n - local_fix.north_m, e - local_fix.east_m, d - local_fix.down_m)
        self.origins.setdefault(vehicle_id, OriginEstimate()).add(offset)

    def to_common(self, vehicle_id: int, local_fix: LocalFix) -> NDArray[np.float64]:
        """(north, east, down) of the vehicle in the common frame."""
        n, e, d = self.origins[vehicle_id].offset_ned_floats_m
        return np.array([local_fix.north_m + n, local_fix.east_m + e, local_fix.down_m + d])

    def local_down_for(self, vehicle_id: int, common_down_m: float) -> float:
        """The vehicle's LOCAL_POSITION_NED z that puts it at a common-frame down."""
        return float(common_down_m - self.origins[vehicle_id].offset_ned_m[2])
