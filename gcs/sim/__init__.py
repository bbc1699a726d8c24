"""The in-process backend: the linking mission over vehicle_sim physics, no network."""

from gcs.sim.inprocess import InProcessConfig, RunRecord, run_inprocess
from gcs.sim.positions import PositionsError, load_positions, random_positions

__all__ = [
    "InProcessConfig",
    "PositionsError",
    "RunRecord",
    "load_positions",
    "random_positions",
    "run_inprocess",
]
