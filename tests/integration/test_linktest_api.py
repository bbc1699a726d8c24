"""The scripted-test API (linktest) over its real parts: link-sim's autopilots and the station
in one event loop on the virtual clock, real UDP on loopback; and the same Mission against a
`link-sim` subprocess on the wall clock."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest

import linktest
from gcs.mission.events import EventKind
from linktest import CommandRefusedError, Fault, Mission, MissionError, SimFleet
from tests.integration.sim_fixtures import SimProcess

pytestmark = pytest.mark.integration


def test_a_fleet_binds_ports_the_os_chose_and_is_quiet_until_attached() -> None:
    async def main() -> tuple[list[int], int, float]:
        async with SimFleet(count=3, seed=2) as fleet:
            ports = [v.gcs_port for v in fleet.vehicles]
            await asyncio.sleep(5.0)
            return ports, fleet.server.stats.datagrams_sent, fleet.time_s

    ports, sent, t = linktest.run(main())
    assert len(set(ports)) == 3 and all(p > 0 for p in ports)
    assert sent == 0 and t == 0.0  # no ground station yet: no world clock, nothing sent


def test_bad_fault_requests_are_refused_in_one_line() -> None:
    async def main() -> list[str]:
        errors: list[str] = []
        async with SimFleet(count=2) as fleet:
            for action in (lambda: fleet.vehicle(9),
                           lambda: fleet.vehicle(1).inject(Fault.PACKET_LOSS, 150.0),
                           lambda: fleet.vehicle(1).inject(Fault.MOTOR_FAILURE, 1.5),
                           lambda: fleet.vehicle(1).clear(Fault.KILL),
                           lambda: fleet.vehicle(2).set_param("NO_SUCH_PARAM", 1.0)):
                try:
                    action()
                except ValueError as exc:
                    errors.append(str(exc))
            fleet.vehicle(2).inject(Fault.KILL)
            try:
                fleet.vehicle(2).inject(Fault.GPS_LOSS)
            except ValueError as exc:
                errors.append(str(exc))
        return errors

    errors = linktest.run(main())
    assert len(errors) == 6 and all("\n" not in e for e in errors)
    assert "no vehicle with sysid 9" in errors[0]
    assert "packet_loss needs a value in [0, 100]" in errors[1]
    assert "whole number" in errors[2] and "cannot be undone" in errors[3]
    assert "unknown parameter NO_SUCH_PARAM" in errors[4] and "was killed" in errors[5]


def test_step_by_step_the_station_waits_at_ready_and_refuses_what_its_state_refuses(
        tmp_path: Path) -> None:
    async def main() -> tuple[list[str], linktest.Outcome, float]:
        refusals: list[str] = []
        async with SimFleet(count=2, seed=1) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run") as mission:
            await mission.preflight()
            ready_at = mission.runner.now_s() if mission.runner else 0.0
            await asyncio.sleep(30.0)  # held at ready: nobody takes off
            assert not any(e.kind is EventKind.TAKEOFF_COMPLETE for e in mission.events)
            for command in (mission.pause, mission.resume):
                try:
                    command()
                except CommandRefusedError as exc:
                    refusals.append(str(exc))
            await mission.take_off()
            await mission.until("phase_started", phase=1)
            await asyncio.sleep(3.0)
            mission.pause()
            await asyncio.sleep(8.0)
            mission.resume()
            outcome = await mission.run_to_end(timeout_sim_s=600)
        return refusals, outcome, ready_at

    refusals, outcome, _ = linktest.run(main())
    assert len(refusals) == 2 and all(r for r in refusals)
    assert outcome.linked and outcome.verdict == "linked"
    assert outcome.summary["phases"][0]["paused_s"] == pytest.approx(8.0, abs=0.2)
    kinds = [e.kind for e in outcome.events]
    assert kinds.index(EventKind.READY) < kinds.index(EventKind.TAKEOFF_COMPLETE)
    assert EventKind.MISSION_PAUSED in kinds and EventKind.MISSION_RESUMED in kinds
    run_dir = outcome.run_dir
    assert json.loads((run_dir / "summary.json").read_text())["linked"] is True
    assert (run_dir / "telemetry.tlog").stat().st_size > 0
    assert "latch" in (run_dir / "link-sim.log").read_text()


def test_a_killed_vehicle_leaves_and_the_rest_link_partial_not_linked(tmp_path: Path) -> None:
    async def main() -> linktest.Outcome:
        async with SimFleet(count=4, seed=1) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run") as mission:
            await mission.until("phase_started", phase=1)
            await asyncio.sleep(5.0)
            fleet.vehicle(4).inject(Fault.KILL)
            return await mission.run_to_end(timeout_sim_s=600)

    outcome = linktest.run(main())
    assert not outcome.linked and outcome.verdict == "partial"
    assert outcome.lost_vehicles == [4] and "silent" in outcome.left_mission[4]
    assert outcome.collisions == 0 and outcome.true_collisions == 0


def test_a_refused_latch_fails_the_mission_and_names_the_refusals(tmp_path: Path) -> None:
    async def main() -> linktest.Outcome:
        async with SimFleet(count=2, seed=1) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run") as mission:
            fleet.inject(Fault.REFUSE_LATCH)
            return await mission.run_to_end(timeout_sim_s=600)

    outcome = linktest.run(main())
    assert not outcome.linked and outcome.verdict == "failed"
    assert any("refused" in r for r in outcome.reasons)
    assert {c["result"] for c in outcome.commands_refused} == {"DENIED"}


# 40,000 s in: the clock's float spacing is 16x coarser than at 0 (a deadline's float rest
# below it once made `until` spin forever, from machine uptime 2^14 s on).
@pytest.mark.parametrize("start_sim_s", [0.0, 40_000.0])
def test_until_a_mission_that_ended_says_why_and_a_deadline_is_in_simulated_seconds(
        tmp_path: Path, start_sim_s: float) -> None:
    async def main() -> list[str]:
        said: list[str] = []
        await asyncio.sleep(start_sim_s)
        async with SimFleet(count=2, seed=1) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run") as mission:
            try:
                await mission.until("phase_started", phase=1, timeout_sim_s=2.0)
            except MissionError as exc:
                said.append(str(exc))
            outcome = await mission.run_to_end(timeout_sim_s=600)
            assert outcome.linked
            try:
                await mission.until("phase_started", phase=7)
            except MissionError as exc:
                said.append(str(exc))
        return said

    said = linktest.run(main())
    assert said[0] == "no phase_started {'phase': 1} within 2 simulated s"
    assert said[1].startswith("the mission ended before phase_started")


def test_a_mission_against_a_link_sim_process_on_the_wall_clock(tmp_path: Path) -> None:
    speed = 5.0

    async def main() -> linktest.Outcome:
        async with Mission(connect=["udpin://127.0.0.1:0"], count=2, speed=speed,
                           out_dir=tmp_path / "run") as mission:
            sim = await asyncio.to_thread(SimProcess, "--speed", str(speed), count=2,
                                          gcs_port=mission.listen_port)
            try:
                return await mission.run_to_end(timeout_sim_s=600)
            finally:
                await asyncio.to_thread(sim.stop)

    outcome = linktest.run(main(), "wall")
    assert outcome.linked and outcome.true_collisions is None
    assert outcome.summary["connections"] == ["udpin://127.0.0.1:0"]


def test_a_rebooted_vehicle_goes_silent_boots_again_and_stays_out(tmp_path: Path) -> None:
    async def main() -> tuple[linktest.Outcome, bool]:
        async with SimFleet(count=4, seed=1) as fleet, \
                Mission(fleet, out_dir=tmp_path / "run") as mission:
            await mission.until("phase_started", phase=1)
            await asyncio.sleep(5.0)
            fleet.vehicle(2).inject(Fault.REBOOT, 3.0)
            outcome = await mission.run_to_end(timeout_sim_s=600)
            return outcome, fleet.vehicle(2).autopilot.t_s < fleet.time_s - 5.0

    outcome, clock_restarted = linktest.run(main())
    assert clock_restarted  # its time_boot_ms counts from the reboot
    assert outcome.verdict == "partial" and outcome.lost_vehicles == [2]
    back = [e for e in outcome.events if e.kind is EventKind.VEHICLE_BACK]
    assert back and "rebooted" in getattr(back[0], "note", "")


def test_mavsdk_connects_to_a_sim_fleets_api_channel_and_injects_a_failure() -> None:
    # MAVSDK (its own threads) on the wall clock: udpout to the vehicle's API port, which the
    # OS chose; the channel answers whoever talks to it first, as PX4 SITL's does.
    from mavsdk.asyncio.plugins.failure import FailureAsync  # noqa: PLC0415
    from mavsdk.asyncio.plugins.failure import FailureType as Type  # noqa: PLC0415
    from mavsdk.asyncio.plugins.failure import FailureUnit as Unit  # noqa: PLC0415
    from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: PLC0415

    from tests.integration.test_sim_mavsdk import mavsdk  # noqa: PLC0415

    async def main() -> tuple[bool, bool]:
        async with SimFleet(count=1, api_channels=True) as fleet, mavsdk() as m:
            vehicle = fleet.vehicle(1)
            fleet.attach(None)  # no ground station: the world's clock runs
            port = vehicle.api_port
            assert port is not None
            await m.add_any_connection(f"udpout://127.0.0.1:{port}")
            system = await m.first_autopilot(timeout_s=10)
            assert system is not None
            await ParamAsync(system).set_param_int("SYS_FAILURE_EN", 1)
            before = vehicle.autopilot.failures.gps_off
            await FailureAsync(system).inject(Unit.SENSOR_GPS, Type.OFF, 0)
            return before, vehicle.autopilot.failures.gps_off

    before, after = linktest.run(main(), "wall")
    assert before is False and after is True


def test_faults_link_sims_ardupilot_cannot_answer_are_refused_not_ignored() -> None:
    async def main() -> str:
        async with SimFleet(count=1, autopilot="ardupilot") as fleet:
            try:
                fleet.vehicle(1).inject(Fault.GPS_LOSS)
            except ValueError as exc:
                return str(exc)
        return ""

    assert "ArduCopter has no EKF or battery failsafe" in linktest.run(main())
