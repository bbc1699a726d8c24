"""Flying the mission list: PX4's Mission mode, ArduCopter's AUTO (Nav.MISSION).

The mission protocol (mission.py) keeps the items and where the mission stands (current item,
last item reached, finished); the `MissionNavigator` walks the items in the mission mode, one step
per autopilot step, and leaves a target for the position controller in one of the mission's
navigation states (navigation.py): MISSION_TAKEOFF (a takeoff item, or the climb a vehicle on
the ground makes before its first item), MISSION_FLY (to an item's position at the cruise
speed, and hold there), MISSION_LAND (a land item's descent).

Items, as PX4's navigator flies a multicopter:
- NAV_WAYPOINT: reached within the acceptance radius (param2 if > 0, else the personality's
  default: NAV_ACC_RAD, WPNAV_RADIUS) and the altitude acceptance, then held param1 seconds;
- NAV_LOITER_TIME (param1 s), NAV_LOITER_UNLIM (never done), NAV_LOITER_TO_ALT: waypoints;
- NAV_TAKEOFF: climb at the takeoff speed to its altitude (on the ground; in the air it is a
  climb where the vehicle is); NAV_LAND: fly to its position (or land where the vehicle is),
  descend, done at touchdown (the vehicle then auto-disarms as after any landing);
- NAV_RETURN_TO_LAUNCH: the personality's return (PX4 switches to Return, ArduCopter returns in
  AUTO); the mission ends there;
- DO_CHANGE_SPEED: param2 m/s (> 0) for the rest of the mission, -2 back to the cruise speed;
- DO_JUMP: to item param1, param2 times (-1: for ever); NAV_DELAY, CONDITION_DELAY: wait
  param1 seconds; every other accepted item is done at once.
A vehicle on the ground whose current item has a position first climbs to the personality's
takeoff altitude for it (PX4: that item's altitude, at least MIS_TAKEOFF_ALT). After the last
item the vehicle holds where it is, still in the mission mode (MISSION_CURRENT says COMPLETE);
entering the mission mode again on the ground starts the mission over.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.autopilot.mission import Progress
from vehicle_sim.autopilot.mission_items import Item, MissionType
from vehicle_sim.autopilot.navigation import NavState

if TYPE_CHECKING:
    from vehicle_sim.autopilot.personality import Vehicle

M = mavlink
WAYPOINTS = frozenset({M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME,
                       M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TO_ALT})
DELAYS = frozenset({M.MAV_CMD_NAV_DELAY, M.MAV_CMD_CONDITION_DELAY})
#: Items a step may finish at most (DO_ items take no time; a DO_JUMP loop must not hang).
MAX_ITEMS_PER_STEP = 16


def valid_position(item: Item) -> bool:
    return (item.is_global and math.isfinite(item.x) and math.isfinite(item.y)
            and abs(item.x) <= 90.0 and abs(item.y) <= 180.0)


class MissionNavigator:
    """The mission mode's navigator of one vehicle."""

    def __init__(self, ap: Vehicle) -> None:
        self.ap = ap
        self.started = False  # the current item has begun
        self.climb_first = False  # a climb before an item with a position
        self.descending = False  # a land item's descent has begun
        self.arrived_s: float | None = None
        self.speed_m_s: float | None = None  # DO_CHANGE_SPEED
        self.jumps: dict[int, int] = {}  # DO_JUMP item -> jumps made
        self.target: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def items(self) -> list[Item]:
        return self.ap.mission.lists[MissionType.MISSION]

    # --- what the autopilot tells it ---------------------------------------------------------
    def changed(self) -> None:
        """A new mission list (the protocol has reset where it stands)."""
        self.speed_m_s = None
        self.jumps = {}
        self.started = False

    def jumped(self) -> None:
        """MISSION_SET_CURRENT: begin the new current item."""
        self.started = False

    def enter(self) -> None:
        """The mission mode is entered (or armed in): go on with the current item; a mission
        that was finished starts over when the vehicle is on the ground."""
        proto = self.ap.mission
        if proto.progress.finished and self.ap.landed:
            proto.progress = Progress(proto.rules.hidden_items)
            proto.send_current()
            self.changed()
        self.started = False

    # --- the step ----------------------------------------------------------------------------
    def step(self, t_s: float) -> None:
        """Fly the current item; go on to the next ones when it is done."""
        for _ in range(MAX_ITEMS_PER_STEP):
            p = self.ap.mission.progress
            if p.finished or p.current_seq >= len(self.items):
                return  # hold where the last item left the vehicle
            item = self.items[p.current_seq]
            if not self.started:
                self.started = True
                self._begin(item, t_s)
            if not self._done(item, t_s) or not self._next(p.current_seq, item):
                return

    def _position(self, item: Item) -> tuple[float, float, float]:
        """World NED of an item's position (no position: where the vehicle can stop)."""
        ap = self.ap
        if valid_position(item):
            alt = item.z + (ap.home_geodetic[2] if item.relative_alt else 0.0)
            n, e, d = ap.world.ned_of(item.x, item.y, alt)
            return n, e, d if math.isfinite(item.z) else ap.state.pos_ned_m[2]
        n, e = ap.controller.stopping_point(ap.state)
        return n, e, ap.state.pos_ned_m[2]

    def _begin(self, item: Item, t_s: float) -> None:
        ap, c = self.ap, self.ap.controller
        self.arrived_s, self.descending, self.climb_first = None, False, False
        cmd = item.command
        if cmd in DELAYS:
            self.arrived_s = t_s
            return
        if cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            speed = item.params[1]
            if speed > 0:
                self.speed_m_s = speed
            elif speed == -2:  # MAVLink's "back to the default"
                self.speed_m_s = None
            return
        if cmd not in WAYPOINTS and cmd not in (M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND):
            return
        n, e, d = self._position(item)
        s = ap.state
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            n, e = c.stopping_point(s)  # a multicopter climbs where it is
        elif cmd == M.MAV_CMD_NAV_LAND:
            if not valid_position(item):
                self.descending = True  # land here
            d = s.pos_ned_m[2]  # fly there at this altitude, then descend
        self.target = (n, e, d)
        if self.descending:
            c.hold_ne_m = (n, e)
            ap.enter_phase(NavState.MISSION_LAND)
        elif ap.landed and cmd != M.MAV_CMD_NAV_LAND:
            c.capture(s)
            c.takeoff_down_m = d if cmd == M.MAV_CMD_NAV_TAKEOFF else (
                ap.personality.mission_climb_down(ap, d))
            self.climb_first = cmd != M.MAV_CMD_NAV_TAKEOFF
            ap.enter_phase(NavState.MISSION_TAKEOFF)
        else:
            self._fly()

    def _fly(self) -> None:
        n, e, d = self.target
        self.ap.controller.fly_to((n, e), d, self.speed_m_s or self.ap.limits.cruise_m_s)
        self.ap.enter_phase(NavState.MISSION_FLY)

    def _done(self, item: Item, t_s: float) -> bool:  # noqa: PLR0911 - one per kind of item
        """Whether the current item is done (and, on the way, its next phase)."""
        ap, cmd = self.ap, item.command
        pos = ap.state.pos_ned_m
        horizontal, vertical = ap.personality.mission_acceptance(ap)
        if cmd in WAYPOINTS and item.params[1] > 0:
            horizontal = item.params[1]
        if ap.nav_state is NavState.MISSION_TAKEOFF:
            if abs(pos[2] - ap.controller.takeoff_down_m) > vertical:
                return False
            if not self.climb_first:
                return True
            self.climb_first = False
            self._fly()  # at the takeoff altitude: on to the item
            return False
        n, e, d = self.target
        near = math.hypot(n - pos[0], e - pos[1]) <= horizontal
        if cmd == M.MAV_CMD_NAV_LAND:
            if not self.descending and near:
                self.descending = True
                ap.enter_phase(NavState.MISSION_LAND)
            return self.descending and ap.landed
        if cmd == M.MAV_CMD_NAV_TAKEOFF:
            return abs(pos[2] - d) <= vertical
        if cmd in WAYPOINTS:
            if self.arrived_s is None and near and abs(pos[2] - d) <= vertical:
                self.arrived_s = t_s
            return self.arrived_s is not None and t_s - self.arrived_s >= _hold_s(item)
        if cmd in DELAYS:
            return self.arrived_s is not None and t_s - self.arrived_s >= max(item.params[0], 0)
        return True

    def _next(self, seq: int, item: Item) -> bool:
        """Item `seq` is done: say so, go on; False when the mission stops here."""
        ap, proto = self.ap, self.ap.mission
        proto.reached(seq)
        text = ap.personality.mission_reached_text(seq)
        if text:
            ap.statustext(M.MAV_SEVERITY_INFO, text)
        following = seq + 1
        if item.command == M.MAV_CMD_DO_JUMP:
            target, repeat = round(item.params[0]), round(item.params[1])
            done = self.jumps.get(seq, 0)
            if 0 <= target < len(self.items) and (repeat < 0 or done < repeat):
                self.jumps[seq] = done + 1
                following = target
        last = following >= len(self.items)
        if last:
            proto.finish(True)
        else:
            proto.set_current(following)
            self.started = False
        if item.command == M.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            ap.personality.mission_return(ap)
            return False
        if last:
            text = ap.personality.mission_finished_text(ap)
            if text:
                ap.statustext(M.MAV_SEVERITY_INFO, text)
        return not last


def _hold_s(item: Item) -> float:
    if item.command == M.MAV_CMD_NAV_LOITER_UNLIM:
        return math.inf
    if item.command in (M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_TIME):
        return max(item.params[0], 0.0) if math.isfinite(item.params[0]) else 0.0
    return 0.0
