"""The navigator's states and their transitions.

A flight mode flies one behaviour (`Nav`; each personality maps its modes onto these), and the
navigator is in one state (`NavState`) of that behaviour: Return has three phases, a mission
three (takeoff, fly, land: mission_flight.py walks them item by item), the others one.
Entering a behaviour (a mode change, arming) starts it in its `ENTRY` state; the position
controller reports a `NavEvent` when a phase is done, and the personality's transition table
(`TRANSITIONS` plus its own rows, e.g. what follows a takeoff) says which state comes next.
"""

from __future__ import annotations

from collections.abc import Mapping
from enum import Enum


class Nav(Enum):
    """What a flight mode does with the vehicle."""

    HOLD = "hold"  # hold the position captured at entry (on the ground: stay landed)
    TAKEOFF = "takeoff"  # climb to the takeoff altitude, then hold
    LAND = "land"  # descend at the landing speed, disarm after touchdown
    RTL = "rtl"  # climb to the return altitude, fly home, land
    OFFBOARD = "offboard"  # follow SET_POSITION_TARGET_LOCAL_NED (PX4 offboard)
    GUIDED = "guided"  # follow setpoints the ArduPilot way (GUIDED)
    MANUAL = "manual"  # a stick mode with no sticks: hold altitude, zero horizontal speed
    MISSION = "mission"  # fly the mission list (PX4 Mission, ArduCopter AUTO): mission_flight.py
    ORBIT = "orbit"  # circle a centre (PX4 Orbit): orbit.py


class NavState(Enum):
    """The navigator's state: a behaviour and its phase."""

    HOLD = (Nav.HOLD, "hold")
    TAKEOFF = (Nav.TAKEOFF, "climb")
    LAND = (Nav.LAND, "descend")
    RTL_CLIMB = (Nav.RTL, "climb")  # to the return altitude (never down to it)
    RTL_RETURN = (Nav.RTL, "return")  # home at the cruise speed, at that altitude
    RTL_LAND = (Nav.RTL, "land")  # descend over home
    OFFBOARD = (Nav.OFFBOARD, "follow")
    GUIDED = (Nav.GUIDED, "follow")  # or hold, without a setpoint
    MANUAL = (Nav.MANUAL, "hold")
    MISSION_TAKEOFF = (Nav.MISSION, "takeoff")  # a takeoff item, or the climb before the first
    MISSION_FLY = (Nav.MISSION, "fly")  # to the item's position (and hold there)
    MISSION_LAND = (Nav.MISSION, "land")  # a land item's descent
    ORBIT = (Nav.ORBIT, "circle")  # (the approach to the circle included)

    def __init__(self, nav: Nav, phase: str) -> None:
        self.nav = nav
        self.phase = phase


class NavEvent(Enum):
    """What the position controller reports when a phase is done."""

    ALTITUDE_REACHED = "altitude reached"  # the takeoff or the return altitude
    HOME_REACHED = "home reached"  # over home (horizontally)


#: The state a behaviour starts in.
ENTRY: Mapping[Nav, NavState] = {
    Nav.HOLD: NavState.HOLD,
    Nav.TAKEOFF: NavState.TAKEOFF,
    Nav.LAND: NavState.LAND,
    Nav.RTL: NavState.RTL_CLIMB,
    Nav.OFFBOARD: NavState.OFFBOARD,
    Nav.GUIDED: NavState.GUIDED,
    Nav.MANUAL: NavState.MANUAL,
    Nav.MISSION: NavState.MISSION_FLY,
    Nav.ORBIT: NavState.ORBIT,
}

#: (state, event) -> next state, for every personality. A personality adds its own rows (where
#: a takeoff ends); an event without a row changes nothing.
TRANSITIONS: Mapping[tuple[NavState, NavEvent], NavState] = {
    (NavState.RTL_CLIMB, NavEvent.ALTITUDE_REACHED): NavState.RTL_RETURN,
    (NavState.RTL_RETURN, NavEvent.HOME_REACHED): NavState.RTL_LAND,
}

#: Behaviours whose HEARTBEAT base_mode says GUIDED (the others say MANUAL_INPUT).
GUIDED_NAVS = frozenset({Nav.HOLD, Nav.TAKEOFF, Nav.LAND, Nav.RTL, Nav.OFFBOARD, Nav.GUIDED,
                         Nav.MISSION})
#: Behaviours whose base_mode says both MANUAL_INPUT and GUIDED (PX4's Orbit).
MANUAL_GUIDED_NAVS = frozenset({Nav.ORBIT})
#: States that EXTENDED_SYS_STATE reports as TAKEOFF and LANDING.
TAKEOFF_STATES = frozenset({NavState.TAKEOFF, NavState.MISSION_TAKEOFF})
LANDING_STATES = frozenset({NavState.LAND, NavState.RTL_LAND, NavState.MISSION_LAND})
