"""World NED (m) to geodetic (latitude, longitude deg; altitude m) for every vehicle at once:
pymap3d's `ned2geodetic`, with the fleet's fixed origin worked out once.

The world converts all vehicles' positions at every telemetry tick (GLOBAL_POSITION_INT at
10 Hz). pymap3d recomputes the origin's ECEF position and trigonometry on each call and, in
`ecef2geodetic`, handles points at the Earth's centre or on its axis through masks and fancy
indexing, which is most of its cost for 16 vehicles. `NedToGeodetic` performs the very same
numpy operations, in the same order on the same float64 values (so its results are the same
bits), with the origin's terms kept and without the masks when no point needs them; any
batch with such a point, or a pymap3d whose functions test_geodesy.py has not compared, goes to
pymap3d itself. tests/unit/vehicle_sim/test_geodesy.py compares the two bit for bit.
"""

from __future__ import annotations

from math import pi

import numpy as np
import pymap3d
from numpy.typing import NDArray
from pymap3d.ellipsoid import Ellipsoid

FloatArray = NDArray[np.float64]

#: The pymap3d release whose ned2geodetic this module repeats (another one: pymap3d's own).
PYMAP3D_VERSION = "3.2.0"
#: numpy.isclose(v, 0)'s tolerance (its default atol; rtol x 0 adds nothing).
_ISCLOSE_ZERO = 1e-8


class NedToGeodetic:
    """pymap3d.ned2geodetic(n, e, d, lat0, lon0, h0) (WGS-84, degrees) for (N, 3) arrays."""

    def __init__(self, lat0_deg: float, lon0_deg: float, h0_m: float) -> None:
        self.origin = (lat0_deg, lon0_deg, h0_m)
        self.exact = getattr(pymap3d, "__version__", "") == PYMAP3D_VERSION
        ell = Ellipsoid.from_name("wgs84")
        self._a: float = ell.semimajor_axis
        self._b: float = ell.semiminor_axis
        # enu2ecef's terms that depend on the origin only, computed as it computes them.
        self._x0, self._y0, self._z0 = pymap3d.geodetic2ecef(lat0_deg, lon0_deg, h0_m, ell)
        lat0, lon0 = np.radians(lat0_deg), np.radians(lon0_deg)
        self._cos_lat0, self._sin_lat0 = np.cos(lat0), np.sin(lat0)
        self._cos_lon0, self._sin_lon0 = np.cos(lon0), np.sin(lon0)
        self._e = np.sqrt(self._a**2 - self._b**2)  # ecef2geodetic's E

    def __call__(self, pos_ned_m: FloatArray) -> FloatArray:
        """(N, 3) latitude (deg), longitude (deg), altitude (m) of (N, 3) NED positions."""
        n, e, d = pos_ned_m[:, 0], pos_ned_m[:, 1], pos_ned_m[:, 2]
        if not self.exact:
            return np.column_stack(pymap3d.ned2geodetic(n, e, d, *self.origin))
        # enu2ecef(e, n, -d): enu2uvw about the origin, plus the origin's ECEF position.
        up = -d
        t = self._cos_lat0 * up - self._sin_lat0 * n
        w = self._sin_lat0 * up + self._cos_lat0 * n
        u = self._cos_lon0 * t - self._sin_lon0 * e
        v = self._sin_lon0 * t + self._cos_lon0 * e
        x, y, z = self._x0 + u, self._y0 + v, self._z0 + w
        return np.column_stack(self._ecef2geodetic(x, y, z))

    def _ecef2geodetic(self, x: FloatArray, y: FloatArray,
                       z: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """pymap3d.ecef2geodetic's operations (You, 2000) when every point is off the axis
        and away from the centre (its `ibad` mask all false); else pymap3d's own call."""
        a, b, big_e = self._a, self._b, self._e
        r = np.sqrt(x**2 + y**2 + z**2)
        u = np.sqrt(0.5 * (r**2 - big_e**2) + 0.5 * np.hypot(r**2 - big_e**2, 2 * big_e * z))
        hxy = np.hypot(x, y)
        if bool(((np.abs(u) <= _ISCLOSE_ZERO) | (np.abs(hxy) <= _ISCLOSE_ZERO)).any()):
            lat_deg, lon_deg, alt_m = pymap3d.ecef2geodetic(x, y, z)
            return lat_deg, lon_deg, alt_m
        hue = np.hypot(u, big_e)
        beta = np.arctan(hue / u * z / hxy)
        beta += ((b * u - a * hue + big_e**2) * np.sin(beta)) / (
            a * hue * 1 / np.cos(beta) - big_e**2 * np.cos(beta))
        lat = np.arctan(a / b * np.tan(beta))
        cos_beta = np.cos(beta)
        lim_pi2 = pi / 2 - np.finfo(beta.dtype).eps
        if bool(((beta >= lim_pi2) | (beta <= -lim_pi2)).any()):  # pymap3d's float32 patch
            lat = np.where(beta >= lim_pi2, pi / 2, lat)
            lat = np.where(beta <= -lim_pi2, -pi / 2, lat)
            cos_beta = np.where(beta >= lim_pi2, 0, cos_beta)
            cos_beta = np.where(beta <= -lim_pi2, 0, cos_beta)
        lon = np.arctan2(y, x)
        alt = np.hypot(z - b * np.sin(beta), hxy - a * cos_beta)
        inside = x**2 / a**2 + y**2 / a**2 + z**2 / b**2 < 1
        if inside.any():
            alt[inside] = -alt[inside]
        return np.degrees(lat), np.degrees(lon), alt
