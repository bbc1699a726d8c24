"""The pytest plugin's way (docs/scenario-files.md, "Fixtures and markers"): the `mission` and
`sim_fleet` fixtures, entered by the plugin on linktest's loop, so the test is only what it
flies and what it asserts.

The same file runs against real PX4 SITL or vehicles instead of link-sim:
`pytest examples/test_with_fixtures.py --link-connect udpin://0.0.0.0:14550 --link-count 4`
(then `sim_fleet` is None: the fault test is skipped, the plain one flies the real fleet).
"""

from __future__ import annotations

import pytest

from linktest import Fault, Mission, SimFleet


@pytest.mark.link_fleet(count=4, seed=3)
async def test_four_vehicles_link_with_no_contact(mission: Mission) -> None:
    outcome = await mission.run_to_end(timeout_sim_s=600)
    assert outcome.linked and outcome.verdict == "linked"
    assert len(outcome.phases) == outcome.summary["phases_expected"]  # ceil(log2 n)
    assert outcome.collisions == 0 and outcome.true_collisions in (0, None)
    if len(outcome.summary["vehicles"]) > 2:  # two vehicles are each other's mates
        assert outcome.min_nonmate_separation_m is not None
        assert outcome.min_nonmate_separation_m > 1.0


@pytest.mark.link_fleet(count=4, seed=3)
@pytest.mark.link_mission(on_failsafe="drop")
async def test_with_drop_a_link_loss_mid_phase_costs_only_that_vehicle(
        mission: Mission, sim_fleet: SimFleet | None) -> None:
    if sim_fleet is None:
        pytest.skip("faults need link-sim")
    await mission.until("phase_started", phase=1)
    sim_fleet.vehicle(3).inject(Fault.LINK_DOWN)
    outcome = await mission.run_to_end(timeout_sim_s=600)
    assert outcome.verdict == "partial" and outcome.lost_vehicles == [3]
    assert outcome.summary["final_ensemble"] == [1, 2, 4]
