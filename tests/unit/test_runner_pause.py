"""Pause and resume through the runner's operator commands: the summary reports each phase's
true start and its paused time, and the phase timeout leaves the pause out."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

from gcs.guidance import GuidanceParams
from gcs.mavlink.urls import Endpoint, EndpointMode
from gcs.mission import LinkingController
from gcs.report.rundir import build_summary
from gcs.station.runner import MissionRunner, RunConfig, StationState


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now_s(self) -> float:
        return self.t


def linking_runner(tmp_path: Path, phase_timeout_s: float = 300.0) -> tuple[
        MissionRunner, FakeClock]:
    """A runner in LINKING over a fake station (no sockets): phase 1 started at t = 1 s."""
    clock = FakeClock()
    station: Any = SimpleNamespace(clock=clock, table=SimpleNamespace(),
                                   transport=SimpleNamespace())
    cfg = RunConfig(count=2, endpoints=(Endpoint(EndpointMode.LISTEN, "127.0.0.1", 0),),
                    out_dir=tmp_path, phase_timeout_s=phase_timeout_s)
    runner = MissionRunner(cfg, station)
    runner.controller = LinkingController([1, 2], GuidanceParams(), phase_timeout_s)
    runner.state = StationState.LINKING
    clock.t = 1.0
    for event in runner.controller.tick(1.0, np.array([[0.0, 0.0], [10.0, 0.0]])).events:
        runner.record(event)
    return runner, clock


def test_the_summary_reports_the_true_phase_start_and_the_pause(tmp_path: Path) -> None:
    runner, clock = linking_runner(tmp_path)
    clock.t = 3.0
    assert runner.command_pause() is None and runner.state is StationState.PAUSED
    clock.t = 50.0
    assert runner.command_resume() is None and runner.state is StationState.LINKING
    assert runner.events[-1].kind.value == "mission_resumed"
    assert runner.events[-1].to_json()["paused_s"] == 47.0
    ctrl = runner.controller
    assert ctrl is not None
    phase = build_summary(ctrl, runner.events, [], 0.0, {})["phases"][-1]
    # The phase started at 1 s (its phase_started event says so too), not at 1 + 47 s.
    assert phase["start_t_s"] == 1.0 and phase["paused_s"] == 47.0
    assert phase["duration_s"] is None


def test_the_phase_timeout_leaves_the_pause_out(tmp_path: Path) -> None:
    runner, clock = linking_runner(tmp_path, phase_timeout_s=10.0)
    clock.t = 2.0
    runner.command_pause()
    clock.t = 100.0
    runner.command_resume()
    ctrl = runner.controller
    assert ctrl is not None
    far = np.array([[0.0, 0.0], [10.0, 0.0]])
    assert not ctrl.tick(108.5, far).events  # 1 s before the pause, 7.5 s after
    assert [e.kind.value for e in ctrl.tick(109.5, far).events] == ["mission_aborted"]
