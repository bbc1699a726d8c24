"""The paper's Section IV experiment in process: vehicle_sim physics stepped directly.

This is the one place where gcs imports vehicle_sim. The guidance runs at a fixed rate
(default 20 Hz) on the same simulated clock as the physics (default 200 Hz); between ticks the
vehicles fly the last velocity command with their own velocity loop (eq. 16), attitude loop
and altitude hold. A latch request joins the pair's vehicles into one rigid body at once.
Deterministic: the same start positions give the same run, bit for bit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from gcs.guidance import GuidanceParams
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.sim.positions import check_separation
from vehicle_sim.dynamics import FleetCommand, QuadrotorFleet, VehicleParams

FloatArray = NDArray[np.float64]

@dataclass(frozen=True)
class InProcessConfig:
    guidance: GuidanceParams = field(default_factory=GuidanceParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    altitude_m: float = 10.0
    rate_hz: float = 20.0
    phase_timeout_s: float = 600.0
    collision_radius_m: float = 0.3

    def __post_init__(self) -> None:
        if not self.altitude_m > 0:
            raise ValueError(f"altitude must be positive, got {self.altitude_m}")
        if not self.rate_hz > 0:
            raise ValueError(f"guidance rate must be positive, got {self.rate_hz}")
        ratio = self.vehicle.physics_rate_hz / self.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(
                f"the guidance rate ({self.rate_hz:g} Hz) must divide the physics rate "
                f"({self.vehicle.physics_rate_hz:g} Hz)"
            )

    @property
    def steps_per_tick(self) -> int:
        return round(self.vehicle.physics_rate_hz / self.rate_hz)


@dataclass
class RunRecord:
    """Everything a run directory is made of."""

    vehicle_ids: list[int]
    start_ne_m: FloatArray
    config: InProcessConfig
    backend: str
    events: list[MissionEvent] = field(default_factory=list)
    samples: list[TickSample] = field(default_factory=list)
    controller: LinkingController | None = None
    wall_time_s: float = 0.0
    sim_time_s: float = 0.0
    seed: int | None = None


def run_inprocess(
    start_ne_m: FloatArray,
    config: InProcessConfig | None = None,
    on_event: Callable[[MissionEvent], None] | None = None,
    seed: int | None = None,
) -> RunRecord:
    """Fly the whole linking mission from the given start positions; vehicle k has id k+1."""
    cfg = config or InProcessConfig()
    start = np.asarray(start_ne_m, dtype=np.float64)
    if start.ndim != 2 or start.shape[1] != 2 or start.shape[0] < 1:
        raise ValueError(f"start positions must have shape (n, 2) with n >= 1, got {start.shape}")
    check_separation(start, "start positions")
    n = start.shape[0]
    ids = list(range(1, n + 1))
    pos0 = np.column_stack([start, np.full(n, -cfg.altitude_m)])
    fleet = QuadrotorFleet(cfg.vehicle, pos0)
    ctrl = LinkingController(ids, cfg.guidance, cfg.phase_timeout_s, cfg.collision_radius_m)
    cmd = FleetCommand.hold(n, pos0[:, 2])
    row_of = {vid: k for k, vid in enumerate(ids)}
    record = RunRecord(ids, start, cfg, backend="in-process", controller=ctrl, seed=seed)
    wall0 = time.perf_counter()
    while not ctrl.finished:
        out = ctrl.tick(fleet.time_s, fleet.pos_ned_m[:, :2])
        for event in out.events:
            record.events.append(event)
            if on_event is not None:
                on_event(event)
        if out.sample is not None:
            record.samples.append(out.sample)
        for a, b in out.latch_requests:
            fleet.latch(row_of[a[0]], row_of[b[0]])
        if ctrl.finished:
            break
        cmd.vel_ne_cmd_m_s = out.vel_cmd_ne_m_s
        fleet.advance(cmd, cfg.steps_per_tick)
    record.wall_time_s = time.perf_counter() - wall0
    record.sim_time_s = fleet.time_s
    return record
