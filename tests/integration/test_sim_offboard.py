"""PX4 offboard rules over real UDP: refused without a setpoint stream, accepted with one,
and the offboard-loss failsafe (COM_OF_LOSS_T) switches to Hold and says so."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import px4_airborne, sim_and_gcs

pytestmark = pytest.mark.integration
OFFBOARD = 6
HOLD_CUSTOM = (4 << 16) | (3 << 24)
OFFBOARD_CUSTOM = 6 << 16


def test_offboard_refused_then_accepted_then_loss_failsafe() -> None:
    with sim_and_gcs("--speed", "10") as (sim, g):
        px4_airborne(g, 1)
        assert g.set_mode_px4(1, OFFBOARD) == mavlink.MAV_RESULT_DENIED
        g.wait(lambda: any("Offboard" in t for _s, t in g.statustexts), 5, "refusal text")
        vel = (1.0, 0.0, 0.0)
        g.setpoint(1, 2503, vel=vel)
        assert g.set_mode_px4(1, OFFBOARD) == mavlink.MAV_RESULT_ACCEPTED
        g.fly_until([1], lambda s: g.setpoint(s, 2503, vel=vel),
                    lambda: abs(g.local(1).vx - 1.0) < 0.1, 20, "1 m/s")
        assert g.latest[(1, "HEARTBEAT")].custom_mode == OFFBOARD_CUSTOM
        t_last = g.sim_time_s(1)
        # Stop streaming: within COM_OF_LOSS_T (+ a tick) it must be in Hold.
        hb = g.wait_msg(1, "HEARTBEAT", lambda m: m.custom_mode == HOLD_CUSTOM, 20)
        assert hb is not None
        t_hold = g.sim_time_s(1)
        assert 0.9 <= t_hold - t_last <= 2.5
        assert any("offboard signal lost" in t for _s, t in g.statustexts)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and abs(g.local(1).vx) > 0.05:
            g.pump()
        assert abs(g.local(1).vx) <= 0.05  # Hold stops the vehicle
        sim.stop()
