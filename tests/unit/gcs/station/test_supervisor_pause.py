"""Pause and resume through the supervisor's operator commands: the summary reports each
phase's true start and its paused time, and the phase timeout leaves the pause out."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.mission import LinkingController, MissionEvent
from gcs.report.rundir import build_summary
from gcs.station.config import RunConfig
from gcs.station.operator import OperatorCommand, StationState
from gcs.station.others import OtherStations
from gcs.station.supervisor import FleetSupervisor


class Linking:
    """A supervisor in LINKING (no sockets, no clock): phase 1 started at t = 1 s."""

    def __init__(self, tmp_path: Path, phase_timeout_s: float = 300.0) -> None:
        cfg = RunConfig(count=2, endpoints=(Endpoint(EndpointMode.LISTEN, "127.0.0.1", 0),),
                        out_dir=tmp_path, phase_timeout_s=phase_timeout_s)
        self.events: list[MissionEvent] = []
        self.supervisor = FleetSupervisor(cfg, self.events.append, str, OtherStations(255, 190))
        self.controller = LinkingController([1, 2], GuidanceParams(), phase_timeout_s)
        self.supervisor.controller = self.controller
        self.supervisor.state = StationState.LINKING
        self.events += self.controller.tick(1.0, np.array([[0.0, 0.0], [10.0, 0.0]])).events

    def command(self, command: OperatorCommand, now_s: float) -> str | None:
        return self.supervisor.command(command, now_s)


def test_the_summary_reports_the_true_phase_start_and_the_pause(tmp_path: Path) -> None:
    run = Linking(tmp_path)
    assert run.command(OperatorCommand.PAUSE, 3.0) is None
    assert run.supervisor.state is StationState.PAUSED
    assert run.command(OperatorCommand.RESUME, 50.0) is None
    assert run.supervisor.state.value == "linking"
    assert run.events[-1].kind.value == "mission_resumed"
    assert run.events[-1].to_json()["paused_s"] == 47.0
    phase = build_summary(run.controller, run.events, [], 0.0, {})["phases"][-1]
    # The phase started at 1 s (its phase_started event says so too), not at 1 + 47 s.
    assert phase["start_t_s"] == 1.0 and phase["paused_s"] == 47.0
    assert phase["duration_s"] is None


def test_the_phase_timeout_leaves_the_pause_out(tmp_path: Path) -> None:
    run = Linking(tmp_path, phase_timeout_s=10.0)
    run.command(OperatorCommand.PAUSE, 2.0)
    run.command(OperatorCommand.RESUME, 100.0)
    ctrl = run.controller
    far = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert not ctrl.tick(108.5, far).events  # 1 s before the pause, 7.5 s after
    assert [e.kind.value for e in ctrl.tick(109.5, far).events] == ["mission_aborted"]
