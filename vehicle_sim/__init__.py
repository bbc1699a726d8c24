"""Simulated multirotor autopilots: the paper's vehicle model and (later) a PX4-SITL-style fleet."""
