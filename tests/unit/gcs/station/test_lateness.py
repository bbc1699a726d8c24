"""The station's lateness guard (gcs.station.lateness): the speed bound keeps the distance flown
on a stale setpoint under the margin, and a station whose freshest telemetry is too old holds
the fleet, then gives up after its wall-time limit."""

from __future__ import annotations

import math

import numpy as np

from gcs.station.lateness import (
    STALE_SETPOINT_MARGIN_M,
    LateAction,
    LatenessGuard,
    bound_speeds,
    speed_bound_m_s,
)


def test_the_bound_keeps_the_distance_flown_on_stale_knowledge_under_the_margin() -> None:
    for age_s, life_s in ((0.04, 0.05), (0.3, 0.05), (0.45, 0.2), (2.0, 1.0)):
        v = speed_bound_m_s(age_s, life_s)
        assert math.isclose(v * (age_s + life_s), STALE_SETPOINT_MARGIN_M)
    assert speed_bound_m_s(0.0, 0.0) == math.inf


def test_bounding_keeps_direction_and_leaves_slow_vehicles_alone() -> None:
    vel = np.array([[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]])
    out = bound_speeds(vel, 1.0)
    assert np.allclose(out[0], [0.6, 0.8])
    assert np.array_equal(out[1:], vel[1:])


def test_a_station_in_step_steers_and_a_late_one_holds_then_aborts() -> None:
    guard = LatenessGuard(stale_s=0.5, period_s=0.05, speed=10.0, abort_after_wall_s=1.0)
    steered = np.array([True, True])
    a = guard.assess(100.0, np.array([0.04, 0.08]), steered)
    assert a.action is LateAction.STEER and math.isclose(a.input_age_s, 0.08)
    # 60 ms of wall time between ticks at 10x: the last setpoint lasted 0.6 s simulated.
    a = guard.assess(100.06, np.array([0.04, 0.08]), steered)
    assert a.action is LateAction.HOLD and a.episode_started
    a = guard.assess(100.065, np.array([0.6, 0.7]), steered)
    assert a.action is LateAction.HOLD and not a.episode_started
    a = guard.assess(100.07, np.array([0.01, 0.02]), steered)
    assert a.action is LateAction.STEER and a.episode_ended
    assert guard.episodes == 1 and guard.late_ticks == 2
    # Late for more than a second of wall time without a break: the mission ends.
    for k in range(30):
        a = guard.assess(101.0 + 0.05 * k, np.array([0.9, 1.0]), steered)
    assert a.action is LateAction.ABORT and a.late_for_wall_s > 1.0


def test_one_vehicle_still_fresh_means_the_station_is_in_step() -> None:
    """Old telemetry of one vehicle is that vehicle's staleness (its own hold), not the
    station's lateness."""
    guard = LatenessGuard(stale_s=0.5, period_s=0.05, speed=1.0)
    a = guard.assess(0.0, np.array([0.05, math.inf, 3.0]), np.array([True, False, False]))
    assert a.action is LateAction.STEER and math.isclose(a.freshest_age_s, 0.05)
    assert math.isclose(a.input_age_s, 0.05)
