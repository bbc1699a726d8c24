"""The paper's vehicle model (Section II, III.C-D, Table 1), vectorised over a fleet."""

from vehicle_sim.dynamics.model import (
    GRAVITY_M_S2,
    FleetCommand,
    QuadrotorFleet,
    attitude_thrust_command,
    euler_rates,
    rotation_body_to_ned,
)
from vehicle_sim.dynamics.params import VehicleParams

__all__ = [
    "GRAVITY_M_S2",
    "FleetCommand",
    "QuadrotorFleet",
    "VehicleParams",
    "attitude_thrust_command",
    "euler_rates",
    "rotation_body_to_ned",
]
