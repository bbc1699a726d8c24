"""Example: the operator pauses the mission 5 s into phase 1 and resumes it 10 s later.

While paused the station sends no guidance: every vehicle hovers where it is and the phase's
clock stops. After the resume the mission goes on and links. summary.json counts the pause in
the phase's `paused_s`, and leaves it out of the phase's `duration_s` (the linking time); the
mission's total time includes it. A second pause while paused is refused.

Run it: `.venv/bin/pytest examples/test_pause_resume.py` or
`.venv/bin/python examples/test_pause_resume.py [RUN_DIR]` (prints the outcome).
"""

from __future__ import annotations

import asyncio
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest

import linktest
from gcs.mission.events import EventKind
from linktest import CommandRefusedError, Mission, Outcome, SimFleet

PAUSE_S = 10.0  # simulated seconds


async def scenario(out_dir: Path) -> tuple[Outcome, float]:
    """Fly 4 PX4 vehicles; pause 5 s into phase 1, resume 10 s later. Returns the outcome and
    how far (m) the vehicles moved at most during the last 8 s of the pause."""
    async with SimFleet(count=4, seed=1) as fleet, Mission(fleet, out_dir=out_dir) as mission:
        await mission.until("phase_started", phase=1)
        await asyncio.sleep(5.0)
        mission.pause()
        with pytest.raises(CommandRefusedError):
            mission.pause()  # already paused: the station says no (and why)
        await asyncio.sleep(2.0)  # time to brake from up to 5 m/s
        before = np.array([v.position_ned_m for v in fleet.vehicles])
        await asyncio.sleep(PAUSE_S - 2.0)
        after = np.array([v.position_ned_m for v in fleet.vehicles])
        mission.resume()
        drift_m = float(np.linalg.norm(after - before, axis=1).max())
        return await mission.run_to_end(timeout_sim_s=600), drift_m


def check(outcome: Outcome, drift_m: float) -> None:
    """What must hold: the pause held the fleet, was counted in phase 1 only, and the
    mission still linked."""
    assert outcome.error is None, outcome.error
    assert outcome.verdict == "linked", outcome.reasons
    assert outcome.lost_vehicles == []
    assert drift_m < 0.5, f"a vehicle moved {drift_m:.2f} m while paused"
    phase1, phase2 = outcome.summary["phases"]
    assert phase1["paused_s"] == pytest.approx(PAUSE_S, abs=0.1)
    assert phase2["paused_s"] == 0.0
    paused = next(e for e in outcome.events if e.kind is EventKind.MISSION_PAUSED)
    resumed = next(e for e in outcome.events if e.kind is EventKind.MISSION_RESUMED)
    assert resumed.t_s - paused.t_s == pytest.approx(PAUSE_S, abs=0.1)
    # The phase's linking time leaves the pause out; from its start to its end, it is in.
    done1 = next(e for e in outcome.events
                 if e.kind is EventKind.PHASE_COMPLETED and getattr(e, "phase", 0) == 1)
    span_s = done1.t_s - phase1["start_t_s"]
    assert phase1["duration_s"] == pytest.approx(span_s - PAUSE_S, abs=0.1)
    assert outcome.collisions == 0
    assert outcome.true_collisions == 0


def test_pause_resume(tmp_path: Path) -> None:
    check(*linktest.run(scenario(tmp_path)))


if __name__ == "__main__":
    run_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp())
    result, drift = linktest.run(scenario(run_dir))
    print(f"verdict {result.verdict}, total {result.total_time_s:.1f} simulated s, phases "
          f"{[(p['index'], p['duration_s'], p['paused_s']) for p in result.summary['phases']]} "
          f"(index, duration_s, paused_s), drift while paused {drift:.3f} m, "
          f"run directory {result.run_dir}")
    check(result, drift)
    print("ok")
