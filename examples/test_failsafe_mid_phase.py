"""Example: a low-battery failsafe in the middle of phase 1, under two station policies.

PX4 warns about a low battery and does nothing more by default (COM_LOW_BAT_ACT 0); the
test sets COM_LOW_BAT_ACT to 2 (land) on vehicle 2 first, so an empty battery makes PX4 leave
offboard and land. What the station does then is its `on_failsafe` policy:

- "drop": vehicle 2 leaves the mission at once, its mate pairs again, three vehicles link
  (verdict "partial");
- "reengage" (the default): the station switches vehicle 2 back to offboard (the pilot may
  override a battery failsafe in PX4) and all four link.

(A GPS loss instead cannot be re-engaged: PX4 refuses offboard without a position, the
station tries 3 times and drops the vehicle.)

Run it: `.venv/bin/pytest examples/test_failsafe_mid_phase.py` or
`.venv/bin/python examples/test_failsafe_mid_phase.py [RUN_DIR]` (prints both outcomes).
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

import linktest
from gcs.mission.events import EventKind
from linktest import Fault, Mission, Outcome, SimFleet

VEHICLE = 2  # the sysid whose battery empties


async def scenario(out_dir: Path, policy: str) -> tuple[Outcome, float, float]:
    """Fly 4 PX4 vehicles; empty vehicle 2's battery 5 s into phase 1. Returns the outcome,
    the simulated time of the fault and when phase 1 started."""
    async with SimFleet(count=4, seed=1) as fleet, \
            Mission(fleet, out_dir=out_dir, on_failsafe=policy) as mission:
        fleet.vehicle(VEHICLE).set_param("COM_LOW_BAT_ACT", 2)  # 2: land at critical
        phase1 = await mission.until("phase_started", phase=1)
        await asyncio.sleep(5.0)
        fault_at_s = fleet.time_s
        fleet.vehicle(VEHICLE).inject(Fault.LOW_BATTERY)
        return await mission.run_to_end(timeout_sim_s=600), fault_at_s, phase1.t_s


def check_failsafe(outcome: Outcome, fault_at_s: float, phase1_at_s: float,
                   policy: str) -> None:
    """The failsafe came from vehicle 2, landing, within a second of the fault and during
    phase 1 (before it completed), and the station applied `policy` to it."""
    assert outcome.error is None, outcome.error
    assert [(f.vehicle, f.mode, f.action) for f in outcome.failsafes] == \
        [(VEHICLE, "LAND", policy)]
    failsafe = outcome.failsafes[0]
    assert "battery" in failsafe.reason.lower()
    assert 0.0 <= failsafe.t_s - fault_at_s < 1.0
    phase1_done = next(e for e in outcome.events
                       if e.kind is EventKind.PHASE_COMPLETED and getattr(e, "phase", 0) == 1)
    assert phase1_at_s < failsafe.t_s < phase1_done.t_s
    assert outcome.collisions == 0
    assert outcome.true_collisions == 0


def test_failsafe_dropped(tmp_path: Path) -> None:
    outcome, fault_at_s, phase1_at_s = linktest.run(scenario(tmp_path, "drop"))
    check_failsafe(outcome, fault_at_s, phase1_at_s, "drop")
    assert outcome.verdict == "partial", outcome.reasons
    assert outcome.lost_vehicles == [VEHICLE]
    assert "failsafe" in outcome.left_mission[VEHICLE]
    assert sorted(outcome.summary["final_ensemble"]) == [1, 3, 4]


def test_failsafe_reengaged(tmp_path: Path) -> None:
    outcome, fault_at_s, phase1_at_s = linktest.run(scenario(tmp_path, "reengage"))
    check_failsafe(outcome, fault_at_s, phase1_at_s, "reengage")
    assert any(e.kind is EventKind.FAILSAFE_RECOVERED and getattr(e, "vehicle", 0) == VEHICLE
               for e in outcome.events)
    assert outcome.verdict == "linked", outcome.reasons
    assert outcome.lost_vehicles == []
    assert outcome.summary["final_ensemble"] == [1, 2, 3, 4]


if __name__ == "__main__":
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    for name in ("drop", "reengage"):
        o, fault_at, phase1_at = linktest.run(scenario(run_dir / name, name))
        print(f"on_failsafe={name}: verdict {o.verdict} "
              f"({'; '.join(o.reasons) or 'all linked'}), failsafes "
              f"{[(f.vehicle, f.mode, f.action, round(f.t_s, 2)) for f in o.failsafes]}, "
              f"lost {o.lost_vehicles}, run directory {o.run_dir}")
        check_failsafe(o, fault_at, phase1_at, name)
    print("ok")
