"""The station's decisions without sockets or a clock: ticks of `FleetSupervisor` over two
PX4 vehicles whose tracks the test writes as the telemetry would."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.guidance import GuidanceParams
from gcs.mavlink.transport import VehicleKey
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.events import PairLinked
from gcs.station.config import RunConfig
from gcs.station.operator import OperatorCommand, StationState
from gcs.station.others import OtherStations
from gcs.station.policy import FailsafePolicy
from gcs.station.supervisor import REENGAGE_WAIT_S, FleetSupervisor, TickActions, TickInput
from gcs.station.vehicles import AccuracySource, LocalFix, PositionAccuracy, VehicleTrack
from linkwire.latch import LatchAction
from linkwire.modes import AutopilotKind, PX4Mode

ALTITUDE_M = 10.0
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
PERIOD_S = 0.05  # 20 Hz


class Latches:
    """The latch port: what the supervisor asked of the latches."""

    def __init__(self) -> None:
        self.started: list[tuple[Any, Any, LatchAction]] = []

    def confirm(self) -> None: ...
    def expire(self, now: float) -> None: ...

    def start(self, a: Any, b: Any, positions_ne_m: Any, action: LatchAction) -> None:
        self.started.append((a, b, action))


class Run:
    """Two PX4 vehicles 10 m apart flying offboard, the supervisor at its first linking tick;
    `tick` advances the time by one period and writes fresh telemetry for the vehicles
    that are `heard`."""

    def __init__(self, tmp_path: Path, **cfg: Any) -> None:
        self.cfg = RunConfig(count=2, endpoints=(Endpoint(EndpointMode.LISTEN, "h", 0),),
                             out_dir=tmp_path, **cfg)
        self.events: list[MissionEvent] = []
        self.sup = FleetSupervisor(self.cfg, self.events.append, lambda k: f"sysid {k.sysid}",
                                   OtherStations(255, 190))
        self.fleet = [VehicleTrack(VehicleKey(0, s), s, AutopilotKind.PX4) for s in (1, 2)]
        self.positions = np.array([[0.0, 0.0], [10.0, 0.0]])
        self.now_s, self.wall_s = 0.0, 100.0
        self.heard_wall_s = self.wall_s
        self.heard = {1, 2}
        for t in self.fleet:
            self.fly(t, PX4Mode.OFFBOARD)
        self.latches = Latches()
        self.sup.state = StationState.LINKING
        self.sup.begin(self.fleet, LinkingController([1, 2], GuidanceParams(), 300.0),
                       self.latches, lambda _t: ALTITUDE_M, 0.0)

    def fly(self, t: VehicleTrack, mode: PX4Mode, *, armed: bool = True) -> None:
        t.base_mode = ARMED if armed else 0
        t.custom_mode = mode.custom_mode

    def tick(self, *, wall_step_s: float = PERIOD_S) -> TickActions:
        self.now_s += PERIOD_S
        self.wall_s += wall_step_s
        for k, t in enumerate(self.fleet):
            if t.vehicle_id in self.heard:
                t.last_message_s = t.heartbeat_s = self.now_s
                n, e = self.positions[k]
                t.local_fix = LocalFix(n, e, -ALTITUDE_M, 0.0, 0.0, 0.0, self.now_s)
        fresh = np.array([t.local_fix is not None
                          and self.now_s - t.local_fix.received_s <= self.cfg.stale_s
                          for t in self.fleet])
        ages = np.array([self.now_s - t.local_fix.received_s if t.local_fix else np.inf
                         for t in self.fleet])
        if self.heard:
            self.heard_wall_s = self.wall_s
        return self.sup.tick(TickInput(
            now_s=self.now_s, wall_s=self.wall_s, reached=True,
            last_fleet_message_wall_s=self.heard_wall_s, longest_fleet_gap_wall_s=0.0,
            positions_ne_m=self.positions.copy(), fresh=fresh, ages_s=ages))

    def kinds(self) -> list[str]:
        return [e.kind.value for e in self.events]


def test_a_fresh_fleet_gets_the_guidance_velocity_and_its_pair_an_approach(
        tmp_path: Path) -> None:
    run = Run(tmp_path)
    out = run.tick()
    assert [t.sysid for t, _ in out.setpoints] == [1, 2]
    (_, v1), (_, v2) = out.setpoints
    assert v1 is not None and v2 is not None
    assert v1[0] > 0 > v2[0]  # mates attract along north
    assert out.sample is not None and out.progress is not None
    assert "phase_started" in run.kinds()
    assert [a for _, _, a in run.latches.started] == [LatchAction.APPROACH]


def test_the_reported_accuracy_reaches_the_controller_and_decides_the_link(
        tmp_path: Path) -> None:
    """The vehicles' GPS_RAW_INT sigma decides the link: at 0.6 m and no latch the pair links
    by standoff within 1.70 m."""
    run = Run(tmp_path)
    for t in run.fleet:
        t.accuracy = PositionAccuracy(0.6, AccuracySource.H_ACC, 3, 0.0)
    run.tick()
    ctrl = run.sup.controller
    assert ctrl is not None and ctrl.position_sigmas_m == {1: 0.6, 2: 0.6}
    ctrl.latch_settled((1,), (2,))  # no latch (UNSUPPORTED)
    run.positions = np.array([[0.0, 0.0], [1.0, 0.0]])  # within the standoff on estimates
    run.tick()
    (linked,) = [e for e in run.events if isinstance(e, PairLinked)]
    assert linked.by == "standoff" and linked.separation_m == pytest.approx(1.697, abs=1e-3)
    assert ctrl.finished


def test_stale_telemetry_holds_that_vehicle_and_says_so_once(tmp_path: Path) -> None:
    run = Run(tmp_path)
    run.tick()
    run.heard = {1}
    for _ in range(20):  # 1 s: over stale_s (0.5 s), under lost_timeout_s (3 s)
        out = run.tick()
    assert out.setpoints[1] == (run.fleet[1], None)
    assert out.setpoints[0][1] is not None
    assert run.kinds().count("vehicle_held") == 1
    assert run.sup.held == {2}


def test_a_silent_vehicle_leaves_and_rejoins_when_heard_again_healthy(tmp_path: Path) -> None:
    run = Run(tmp_path)
    run.tick()
    run.heard = {1}
    while not run.fleet[1].lost:
        run.tick()
        assert run.now_s < 4.0
    assert run.sup.left_mission[2].startswith("silent for 3.")
    # Held for stale telemetry first, then lost (and alone, vehicle 1 is the whole fleet).
    assert run.kinds()[2:4] == ["vehicle_held", "vehicle_lost"]
    run.heard = {1, 2}
    run.tick()
    assert not run.fleet[1].lost and "vehicle_rejoined" in run.kinds()
    assert run.sup.take_rejoined() == []  # taken back into the plan at that tick


def test_a_failsafe_is_reengaged_as_a_state_machine(tmp_path: Path) -> None:
    run = Run(tmp_path)
    run.tick()
    run.fly(run.fleet[0], PX4Mode.HOLD)
    out = run.tick()
    assert run.kinds()[-1] == "failsafe" and run.events[-1].to_json()["action"] == "reengage"
    assert out.mode_switches == [run.fleet[0]]
    assert run.sup.reengaging(run.fleet[0])
    assert run.tick().mode_switches == []  # one switch on its way at a time
    run.sup.mode_switch_done(1, run.now_s)
    run.fly(run.fleet[0], PX4Mode.OFFBOARD)
    run.tick()
    assert run.kinds()[-1] == "failsafe_recovered"
    assert not run.sup.reengaging(run.fleet[0]) and not run.fleet[0].lost


def test_a_vehicle_never_reengaged_leaves_after_its_tries(tmp_path: Path) -> None:
    run = Run(tmp_path, failsafe_tries=2)
    run.tick()
    run.fly(run.fleet[0], PX4Mode.HOLD)
    switches = 0
    while not run.fleet[0].lost:
        out = run.tick()
        switches += len(out.mode_switches)
        for t in out.mode_switches:
            run.sup.mode_switch_done(t.vehicle_id, run.now_s)
        assert run.now_s < 2 * REENGAGE_WAIT_S + 1.0
    assert switches == 2
    assert run.sup.left_mission[1] == "failsafe: not re-engaged after 2 tries (mode HOLD)"


@pytest.mark.parametrize("policy", [FailsafePolicy.DROP, FailsafePolicy.ABORT])
def test_the_failsafe_policy_drops_or_aborts(tmp_path: Path, policy: FailsafePolicy) -> None:
    run = Run(tmp_path, on_failsafe=policy)
    run.tick()
    run.fly(run.fleet[1], PX4Mode.POSCTL)
    out = run.tick()
    assert out.mode_switches == []
    if policy is FailsafePolicy.DROP:
        assert run.fleet[1].lost and run.sup.left_mission[2].startswith("failsafe: left")
    else:
        assert run.sup.abort_requested is not None
        assert "vehicle sysid 2 left offboard control (mode POSCTL)" in run.sup.abort_requested
        run.tick()
        assert run.kinds()[-1] == "mission_aborted" and run.sup.finished


def test_a_silent_fleet_is_no_loss_and_too_long_ends_the_mission(tmp_path: Path) -> None:
    run = Run(tmp_path, fleet_silence_abort_wall_s=2.0)
    run.tick()
    run.heard = set()
    for _ in range(25):  # 1.25 s, each tick on time
        run.tick()
    assert "fleet_silent" in run.kinds() and "mission_aborted" not in run.kinds()
    for _ in range(20):  # 2.25 s: past the 2 s allowed
        run.tick()
    assert not any(t.lost for t in run.fleet)  # nobody is lost for the fleet's silence
    assert run.kinds()[-1] == "mission_aborted"
    assert run.sup.controller is not None
    assert str(run.sup.controller.abort_reason).startswith("no vehicle heard for 2 s (wall)")


def test_a_late_tick_is_a_station_stall(tmp_path: Path) -> None:
    run = Run(tmp_path)
    run.tick()
    run.tick(wall_step_s=2.0)
    assert "station_stalled" in run.kinds() and run.sup.stalls[0]["wall_s"] == 2.0


def test_paused_every_vehicle_holds(tmp_path: Path) -> None:
    run = Run(tmp_path)
    run.tick()
    assert run.sup.command(OperatorCommand.PAUSE, run.now_s) is None
    out = run.tick()
    assert out.setpoints == [(t, None) for t in run.fleet] and out.sample is None
    assert run.sup.command(OperatorCommand.PAUSE, run.now_s) == \
        "only a linking mission can pause (state paused)"
