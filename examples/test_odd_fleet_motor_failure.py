"""Example: an odd fleet of 7, and one vehicle loses a motor in the middle of phase 1.

With 7 vehicles phase 1 flies three pairs and leaves one vehicle without a mate. Motor 1
of vehicle 3 stops 5 s into phase 1 (PX4 applies the stop: CA_FAILURE_MODE 1): a quadrotor
cannot fly on three motors, so it falls. The station sees it below the mission altitude for
a second and drops it from the mission; its mate (vehicle 2) waits out phase 1 and pairs
again in phase 2, and the six link over three phases (6 agents, 4, then 2) without anyone
touching the falling vehicle or each other.

Run it: `.venv/bin/pytest examples/test_odd_fleet_motor_failure.py` or
`.venv/bin/python examples/test_odd_fleet_motor_failure.py [RUN_DIR]` (prints the outcome).
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

import linktest
from gcs.mission.events import EventKind
from linktest import Fault, Mission, Outcome, SimFleet

FAILED = 3  # the sysid that loses a motor


async def scenario(out_dir: Path) -> tuple[Outcome, float, NDArray[np.float64]]:
    """Fly 7 PX4 vehicles; stop motor 1 of vehicle 3 5 s into phase 1. Returns the outcome,
    the simulated time of the failure and vehicle 3's true position at the end."""
    async with SimFleet(count=7, seed=1) as fleet, Mission(fleet, out_dir=out_dir) as mission:
        await mission.until("phase_started", phase=1)
        await asyncio.sleep(5.0)
        failed_at_s = fleet.time_s
        fleet.vehicle(FAILED).inject(Fault.MOTOR_FAILURE, 1)
        outcome = await mission.run_to_end(timeout_sim_s=900)
        return outcome, failed_at_s, fleet.vehicle(FAILED).position_ned_m


def check(outcome: Outcome, failed_at_s: float, final_ned_m: NDArray[np.float64]) -> None:
    """What must hold: vehicle 3 came down and was dropped within seconds, and the six
    others linked in three phases with no contact."""
    assert outcome.error is None, outcome.error
    assert outcome.verdict == "partial", outcome.reasons
    assert outcome.lost_vehicles == [FAILED]
    assert outcome.left_mission[FAILED].startswith("fell")
    assert final_ned_m[2] > -0.5  # on the ground (down is positive: altitude ~0)
    lost = next(e for e in outcome.events
                if e.kind is EventKind.VEHICLE_LOST and getattr(e, "vehicle", 0) == FAILED)
    assert 0.0 < lost.t_s - failed_at_s < 3.0
    # Three phases; vehicle 2, left without its mate, is paired again in phase 2.
    assert [p.index for p in outcome.phases] == [1, 2, 3]
    assert any([2] in pair for pair in outcome.phases[1].pairs)
    assert sorted(outcome.summary["final_ensemble"]) == [1, 2, 4, 5, 6, 7]
    assert outcome.collisions == 0
    assert outcome.true_collisions == 0
    assert outcome.min_nonmate_separation_m is not None
    assert outcome.min_nonmate_separation_m > 1.0


def test_odd_fleet_motor_failure(tmp_path: Path) -> None:
    check(*linktest.run(scenario(tmp_path)))


if __name__ == "__main__":
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    result, failed_at, final_ned = linktest.run(scenario(run_dir))
    print(f"verdict {result.verdict}: {'; '.join(result.reasons) or 'all linked'}")
    print(f"{len(result.phases)} phases, {result.total_time_s:.1f} simulated s, vehicle "
          f"{FAILED} ends at {final_ned.round(2).tolist()} m (NED), min separation "
          f"{result.min_nonmate_separation_m} m, run directory {result.run_dir}")
    check(result, failed_at, final_ned)
    print("ok")
