"""Example: a vehicle's link goes down in the middle of phase 1 and never comes back.

The station hears nothing from vehicle 2 for `lost_timeout_s` (3 s), drops it from the
mission and flies on: its mate pairs again and the three others link. The verdict is
"partial" (3 of 4 linked), not "failed".

Run it: `.venv/bin/pytest examples/test_lost_vehicle.py` or
`.venv/bin/python examples/test_lost_vehicle.py [RUN_DIR]` (prints the outcome).
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

import linktest
from gcs.mission.events import EventKind
from linktest import Fault, Mission, Outcome, SimFleet

LOST = 2  # the sysid whose link goes down
LOST_TIMEOUT_S = 3.0  # silent this long (simulated s) and the station drops a vehicle


async def scenario(out_dir: Path) -> tuple[Outcome, float]:
    """Fly 4 PX4 vehicles; cut vehicle 2's link 5 s into phase 1. Returns the outcome and
    the time of the cut on the station's clock (the one its events carry)."""
    async with SimFleet(count=4, seed=1) as fleet, \
            Mission(fleet, out_dir=out_dir, lost_timeout_s=LOST_TIMEOUT_S) as mission:
        await mission.until("phase_started", phase=1)  # takes off, enters offboard, links
        await asyncio.sleep(5.0)  # 5 simulated seconds (the virtual clock)
        cut_at_s = mission.time_s
        fleet.vehicle(LOST).inject(Fault.LINK_DOWN)  # both directions silent from now on
        return await mission.run_to_end(timeout_sim_s=600), cut_at_s


def check(outcome: Outcome, cut_at_s: float) -> None:
    """What must hold: the others link, only vehicle 2 is lost, it was dropped on time and
    nobody touched anybody."""
    assert outcome.error is None, outcome.error
    assert outcome.verdict == "partial", outcome.reasons
    assert outcome.lost_vehicles == [LOST]
    assert "silent" in outcome.left_mission[LOST]
    # Dropped after the lost timeout, not before and not much later.
    lost = next(e for e in outcome.events
                if e.kind is EventKind.VEHICLE_LOST and getattr(e, "vehicle", None) == LOST)
    assert LOST_TIMEOUT_S <= lost.t_s - cut_at_s <= LOST_TIMEOUT_S + 1.0
    # The three others end as one ensemble: both phases of the 4-vehicle plan were flown.
    assert [p.index for p in outcome.phases] == [1, 2]
    assert sorted(outcome.summary["final_ensemble"]) == [1, 3, 4]
    assert outcome.collisions == 0
    assert outcome.true_collisions == 0
    assert outcome.min_nonmate_separation_m is not None
    assert outcome.min_nonmate_separation_m > 1.0


def test_lost_vehicle(tmp_path: Path) -> None:
    check(*linktest.run(scenario(tmp_path)))


if __name__ == "__main__":
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    result, cut_at = linktest.run(scenario(run_dir))
    print(f"verdict {result.verdict}: {'; '.join(result.reasons) or 'all linked'}")
    print(f"lost {result.lost_vehicles}, {len(result.phases)} phases, "
          f"{result.total_time_s:.1f} simulated s, min separation "
          f"{result.min_nonmate_separation_m} m, run directory {result.run_dir}")
    check(result, cut_at)
    print("ok")
