"""`CommonFrame`: each vehicle's local origin placed in one frame about the reference home,
from GLOBAL_POSITION_INT and LOCAL_POSITION_NED samples (no assumption that the local frames
coincide)."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from gcs.station.frame import CommonFrame, OriginEstimate
from gcs.station.vehicles import GlobalFix, LocalFix

HOME = GlobalFix(47.397742, 8.545594, 488.0, 0.0)  # PX4 SITL's default home


def global_at(north_m: float, east_m: float, down_m: float) -> GlobalFix:
    """The GLOBAL_POSITION_INT of a point given in NED about HOME."""
    lat, lon, alt = pymap3d.ned2geodetic(north_m, east_m, down_m,
                                         HOME.lat_deg, HOME.lon_deg, HOME.alt_m)
    return GlobalFix(float(lat), float(lon), float(alt), 0.0)


def local(north_m: float, east_m: float, down_m: float) -> LocalFix:
    return LocalFix(north_m, east_m, down_m, 0.0, 0.0, 0.0, 0.0)


def test_a_vehicle_booted_elsewhere_has_its_origin_where_it_booted() -> None:
    frame = CommonFrame(HOME)
    # Booted 10 m north, 5 m east and 1 m above the home; now at local (1, 2, -3).
    frame.add_sample(2, global_at(11.0, 7.0, -4.0), local(1.0, 2.0, -3.0))
    np.testing.assert_allclose(frame.origins[2].offset_ned_m, [10.0, 5.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(frame.to_common(2, local(-4.0, 0.5, -10.0)),
                               [6.0, 5.5, -11.0], atol=1e-6)


def test_two_vehicles_at_one_point_share_it_in_the_common_frame_whatever_their_locals() -> None:
    frame = CommonFrame(HOME)
    frame.add_sample(1, global_at(0.0, 0.0, 0.0), local(0.0, 0.0, 0.0))
    frame.add_sample(2, global_at(20.0, -8.0, 0.0), local(0.0, 0.0, 0.0))
    # Later both at the common point (5, 5, -10): their local positions differ.
    np.testing.assert_allclose(frame.to_common(1, local(5.0, 5.0, -10.0)),
                               frame.to_common(2, local(-15.0, 13.0, -10.0)), atol=1e-6)


def test_the_origin_is_the_mean_of_its_samples_and_a_new_sample_moves_it() -> None:
    estimate = OriginEstimate()
    estimate.add((1.0, 2.0, 3.0))
    assert estimate.offset_ned_floats_m == (1.0, 2.0, 3.0)
    estimate.add((1.02, 1.98, 3.0))  # quantisation noise averages away
    estimate.add((0.98, 2.02, 3.0))
    assert estimate.offset_ned_floats_m == pytest.approx((1.0, 2.0, 3.0))
    estimate.add((5.0, 2.0, 3.0))  # read before: the cached mean must not stay
    np.testing.assert_allclose(estimate.offset_ned_m, [2.0, 2.0, 3.0])
    assert estimate.offset_ned_floats_m == pytest.approx((2.0, 2.0, 3.0))


def test_the_shared_mean_is_read_only() -> None:
    estimate = OriginEstimate()
    estimate.add((1.0, 2.0, 3.0))
    with pytest.raises(ValueError):
        estimate.offset_ned_m[0] = 0.0
    assert estimate.offset_ned_floats_m == (1.0, 2.0, 3.0)


def test_the_local_down_for_a_common_down_undoes_the_origin() -> None:
    frame = CommonFrame(HOME)
    frame.add_sample(3, global_at(0.0, 0.0, -2.0), local(0.0, 0.0, 0.0))  # booted 2 m higher
    z_m = frame.local_down_for(3, -10.0)
    assert z_m == pytest.approx(-8.0, abs=1e-6)
    assert frame.to_common(3, local(0.0, 0.0, z_m))[2] == pytest.approx(-10.0, abs=1e-9)


def test_a_vehicle_without_samples_has_no_position_rather_than_the_reference() -> None:
    frame = CommonFrame(HOME)
    with pytest.raises(KeyError):
        frame.to_common(4, local(0.0, 0.0, 0.0))
