"""vehicle_sim.geodesy.NedToGeodetic gives pymap3d.ned2geodetic's results bit for bit: over
random fleets near and far from several origins, with NaN positions, and on the fallback
(points on the Earth's axis or at its centre)."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from vehicle_sim.geodesy import NedToGeodetic
from vehicle_sim.world import PX4_SITL_HOME

ORIGINS = [PX4_SITL_HOME, (0.0, 0.0, 0.0), (-33.9, 151.2, 40.0), (89.99, -179.9, 3000.0),
           (-89.5, 45.0, -100.0), (64.1, -21.9, 10.0)]


def reference(pos: np.ndarray, origin: tuple[float, float, float]) -> np.ndarray:
    lat, lon, alt = pymap3d.ned2geodetic(pos[:, 0], pos[:, 1], pos[:, 2], *origin)
    return np.column_stack([lat, lon, alt])


def assert_bits_equal(ours: np.ndarray, want: np.ndarray) -> None:
    assert ours.dtype == want.dtype and ours.shape == want.shape
    assert ours.tobytes() == want.tobytes()


@pytest.mark.parametrize("origin", ORIGINS)
def test_same_bits_as_pymap3d(origin: tuple[float, float, float]) -> None:
    convert = NedToGeodetic(*origin)
    assert convert.exact  # the replica runs (pymap3d is the version it repeats)
    rng = np.random.default_rng(abs(hash(origin)) % 2**32)
    for scale_m in (0.5, 50.0, 5e3, 5e5):
        for n in (1, 2, 7, 16, 33):
            pos = rng.normal(0.0, scale_m, (n, 3))
            if n > 2:
                pos[rng.integers(n)] = np.nan
            assert_bits_equal(convert(pos), reference(pos, origin))


def test_the_fallback_on_the_axis_and_at_the_centre_is_pymap3d() -> None:
    convert = NedToGeodetic(89.999999, 0.0, 0.0)
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, -3.0], [0.0, 0.0, 6356752.31424518]])
    assert_bits_equal(convert(pos), reference(pos, convert.origin))


def test_a_thousand_fleets_at_the_px4_home() -> None:
    convert = NedToGeodetic(*PX4_SITL_HOME)
    rng = np.random.default_rng(7)
    for _ in range(1000):
        pos = rng.uniform(-200.0, 200.0, (16, 3))
        pos[:, 2] = -np.abs(pos[:, 2])
        assert_bits_equal(convert(pos), reference(pos, PX4_SITL_HOME))
