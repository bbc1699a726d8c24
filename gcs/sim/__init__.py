"""The in-process backend: the linking mission over vehicle_sim physics, no network."""

from gcs.sim.inprocess import InProcessConfig, run_inprocess, start_positions

__all__ = ["InProcessConfig", "run_inprocess", "start_positions"]
