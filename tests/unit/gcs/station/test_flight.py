"""The landing deadline is seconds: the descent from the mission's altitude, then a margin
(it used to add the altitude in metres to the take-off timeout in seconds)."""

from __future__ import annotations

import pytest

from gcs.station.flight import LAND_DESCENT_M_S, LAND_MARGIN_S, landing_timeout_s


def test_the_landing_timeout_is_the_descent_and_a_margin() -> None:
    assert landing_timeout_s(10.0) == pytest.approx(70.0)  # the default altitude
    assert landing_timeout_s(40.0) == pytest.approx(40.0 / LAND_DESCENT_M_S + LAND_MARGIN_S)
    # Each metre more is 2 s more of descent at 0.5 m/s, not 1 "s" a metre.
    assert landing_timeout_s(11.0) - landing_timeout_s(10.0) == pytest.approx(2.0)
