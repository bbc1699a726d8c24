"""Flying a checked scenario (linktest.scenario): `fly_scenario` in the running loop,
`run_scenario` on a loop of its own (the virtual clock by default). The faults are injected
from a background task at their times (simulated seconds after the start of their phase, on
the station's clock); the result holds the `Outcome` and each missed expectation in one line.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable, Sequence
from pathlib import Path

from linktest.fleet import SimFleet
from linktest.mission import Mission, MissionError
from linktest.runner import Clock, run
from linktest.scenario_spec import (
    FaultSpec,
    Scenario,
    ScenarioResult,
)


# --- flying ---------------------------------------------------------------------------------
async def fly_scenario(scenario: Scenario, out_dir: Path, *, speed: float = 1.0,
                       connect: Sequence[str] = (), count: int | None = None,
                       say: Callable[[str], None] | None = None) -> ScenarioResult:
    """Fly a scenario in the running loop and check its expectations.

    `speed` is the simulated fleet's pace against the loop's clock (1 on the virtual clock;
    X on the wall clock at X times real time). With `connect` URLs the station flies those
    vehicles (`count` of them, default the scenario's fleet count) and a scenario with
    faults is skipped: only link-sim can inject them."""
    if connect and scenario.faults:
        return ScenarioResult(scenario, None, skipped="faults need link-sim")
    s, m = scenario.fleet, scenario.mission
    fleet = None if connect else SimFleet(
        s.count, autopilot=s.autopilot, seed=s.seed, positions=s.positions, speed=speed,
        latches=s.latches, capture_distance_m=s.capture_distance_m,
        estimator_noise=s.estimator_noise, loss_pct=s.loss_pct, latency_ms=s.latency_ms)
    mission = Mission(
        fleet, out_dir=out_dir, connect=connect,
        count=(count or s.count) if connect else None, guidance=scenario.guidance,
        altitude_m=m.altitude_m, land=m.land, phase_timeout_s=m.phase_timeout_s,
        preflight_timeout_s=m.preflight_timeout_s, lost_timeout_s=m.lost_timeout_s,
        on_failsafe=m.on_failsafe, rejoin=m.rejoin, say=say)
    result = ScenarioResult(scenario, None)
    async with contextlib.AsyncExitStack() as stack:
        if fleet is not None:
            await stack.enter_async_context(fleet)
        try:
            await stack.enter_async_context(mission)
        except MissionError:
            pass  # the station could not start: the outcome (written on the way out) says why
        else:
            pending = [asyncio.ensure_future(_inject(
                f, fleet, mission, result=result, speed=speed, deadline_s=m.timeout_s))
                       for f in scenario.faults if fleet is not None]
            try:
                outcome = await mission.run_to_end(timeout_sim_s=m.timeout_s)
            finally:
                for task in pending:
                    task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await asyncio.gather(*pending, return_exceptions=True)
            result.outcome = outcome
    if result.outcome is None:
        result.outcome = mission.outcome
    if result.outcome is None:  # pragma: no cover - Mission always writes an outcome
        result.failures.append("the mission wrote no outcome")
        return result
    result.failures[:0] = scenario.expect.failures(result.outcome)
    error = result.outcome.error
    if error and scenario.expect.verdict != "failed" and not result.failures:
        # Expectations on what did not happen (no collisions, nobody lost) hold for a
        # mission that never flew: that is no pass.
        result.failures.append(f"mission: did not fly to its end: {error}")
    return result


async def _inject(spec: FaultSpec, fleet: SimFleet | None, mission: Mission, *,
                  result: ScenarioResult, speed: float, deadline_s: float) -> None:
    """Inject one fault at its time (and clear it at its clear time); what could not be done
    is a failure line in `result`."""
    assert fleet is not None
    step = "not injected"
    try:
        started = await mission.until("phase_started", phase=spec.phase,
                                      timeout_sim_s=deadline_s)
        await _sleep_until(mission, started.t_s + spec.at_s, speed)
        _apply(spec, fleet, clear=False)
        result.injected.append(f"t={_now(mission):.2f} s: {spec.key}: {spec.describe()}")
        if spec.clear_at_s is not None:
            step = "not cleared"
            await _sleep_until(mission, started.t_s + spec.clear_at_s, speed)
            _apply(spec, fleet, clear=True)
            result.injected.append(f"t={_now(mission):.2f} s: {spec.key}: cleared")
        step = ""
    except MissionError:
        why = (f"phase {spec.phase} never started" if step == "not injected"
               else "the mission ended first")
        result.failures.append(f"{spec.key}: {step}: {why}")
    except ValueError as exc:
        result.failures.append(f"{spec.key}: {step}: {exc}")
    except asyncio.CancelledError:
        if step:
            result.failures.append(f"{spec.key}: {step}: the mission ended first")
        raise


def _now(mission: Mission) -> float:
    return mission.runner.now_s() if mission.runner is not None else math.nan


async def _sleep_until(mission: Mission, t_s: float, speed: float) -> None:
    """Until the station's clock reads t_s (simulated s)."""
    runner = mission.runner
    assert runner is not None
    while (left := t_s - runner.now_s()) > 1e-6:
        await asyncio.sleep(left / speed)


def _apply(spec: FaultSpec, fleet: SimFleet, *, clear: bool) -> None:
    vehicles = fleet.vehicles if spec.vehicle is None else [fleet.vehicle(spec.vehicle)]
    for v in vehicles:
        if v.killed:
            if spec.vehicle is None:
                continue
            raise ValueError(f"vehicle {v.sysid} was killed before")
        if clear:
            v.clear(spec.kind)
        else:
            v.inject(spec.kind, spec.value, from_deg=spec.from_deg)


def run_scenario(scenario: Scenario, out_dir: Path, *, clock: Clock | str | None = None,
                 speed: float | None = None, connect: Sequence[str] = (),
                 count: int | None = None, say: Callable[[str], None] | None = None
                 ) -> ScenarioResult:
    """Fly a scenario on a loop of its own: the virtual clock unless a speed (the wall clock
    at that pace) or connection URLs (the wall clock, real time) are given."""
    chosen = Clock(clock) if clock is not None else (
        Clock.WALL if speed is not None or connect else Clock.VIRTUAL)
    pace = 1.0 if chosen is Clock.VIRTUAL or speed is None else speed
    return run(fly_scenario(scenario, out_dir, speed=pace, connect=connect, count=count,
                            say=say), chosen)
