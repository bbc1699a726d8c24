"""The preflight's account of the accuracy the vehicles report: nothing at sigma 0, the
distance rule at RTK grade, the standoff of pairs without a latch at GNSS grade."""

from __future__ import annotations

from gcs.guidance import GuidanceParams
from gcs.mavlink.transport import VehicleKey
from gcs.station.preflight import accuracy_line
from gcs.station.vehicles import AccuracySource, PositionAccuracy, VehicleTrack


def fleet(*sigmas_m: float, fix_type: int = 3) -> list[VehicleTrack]:
    tracks = []
    for k, sigma in enumerate(sigmas_m, start=1):
        t = VehicleTrack(VehicleKey(0, k), k)
        t.accuracy = PositionAccuracy(sigma, AccuracySource.H_ACC, fix_type, 0.0)
        tracks.append(t)
    return tracks


def test_nothing_is_said_at_sigma_0_or_without_a_report() -> None:
    assert accuracy_line(fleet(0.0, 0.0), GuidanceParams()) is None
    assert accuracy_line([VehicleTrack(VehicleKey(0, 1), 1)], GuidanceParams()) is None


def test_gnss_grade_names_the_standoff() -> None:
    line = accuracy_line(fleet(0.59, 0.3), GuidanceParams())
    assert line == ("position accuracy: sigma 0.59 m (GPS_RAW_INT h_acc, the largest of 2 "
                    "vehicles, fix type 3), too coarse to confirm 0.05 m: pairs with a latch "
                    "link on its capture, pairs without a latch link at a 1.67 m standoff")


def test_rtk_grade_links_by_distance() -> None:
    line = accuracy_line(fleet(0.02, fix_type=6), GuidanceParams(proximity_sigmas=1.0))
    assert line == ("position accuracy: sigma 0.02 m (GPS_RAW_INT h_acc, fix type 6): pairs "
                    "link by distance within delta 0.05 m")
