"""What a scripted test can break in a vehicle at run time: the `Fault`s and their names.

Which faults only link-sim's PX4 answers (`PX4_ONLY`) and which `clear` undoes (`CLEARABLE`).
Plain data: `SimFleet` (fleet.py) injects them, a scenario file (scenario.py) names them, and
neither needs the other to read them.
"""

from __future__ import annotations

import enum


class Fault(enum.Enum):
    """What a test can break in a vehicle at run time (`value`: the fault's amount)."""

    LINK_DOWN = "link_down"  # both directions silent (PX4's MAVLink-signal failure)
    PACKET_LOSS = "packet_loss"  # value: percent of datagrams lost, each direction
    LATENCY = "latency"  # value: milliseconds added, each direction
    GPS_LOSS = "gps_loss"  # no GNSS data: no fix; PX4 dead-reckons, then fails over
    MOTOR_FAILURE = "motor_failure"  # value: the motor, 1-8 (default 1): no thrust left
    LOW_BATTERY = "low_battery"  # the battery reads empty: PX4's low-battery failsafe
    WIND = "wind"  # value: m/s, blowing from `from_deg` (0: from the north); linear drag
    REFUSE_LATCH = "refuse_latch"  # MAV_CMD_LATCH answered DENIED
    REBOOT = "reboot"  # value: seconds silent (default 3) with the motors off, then it boots
    KILL = "kill"  # the autopilot is gone: its channels close for good


#: The names a fault is also known by (`inject("kill")`): its value.
FAULT_NAMES = ", ".join(f.value for f in Fault)


def as_fault(fault: object) -> Fault:
    """The `Fault` a test named: a `Fault`, or its name (`"kill"`, `"KILL"`, `"link-down"`);
    ValueError for an unknown name, TypeError for anything else, each listing the faults."""
    if isinstance(fault, Fault):
        return fault
    if isinstance(fault, str):
        key = fault.strip().lower().replace("-", "_")
        for known in Fault:
            if known.value == key:
                return known
        raise ValueError(f"unknown fault {fault!r}: one of {FAULT_NAMES}")
    raise TypeError(f"a fault is a linktest.Fault or its name ({FAULT_NAMES}), "
                    f"got {type(fault).__name__} {fault!r}")


#: Faults only link-sim's PX4 answers (its position and battery failsafes; link-sim's
#: ArduCopter models GUID_TIMEOUT only, so these would change nothing there).
PX4_ONLY = frozenset({Fault.GPS_LOSS, Fault.LOW_BATTERY})
#: Faults that `clear` undoes (a reboot and a kill cannot be undone).
CLEARABLE = frozenset(set(Fault) - {Fault.KILL, Fault.REBOOT})
