"""Mission items as a vehicle stores them, and their MISSION_ITEM(_INT) encodings.

MAV_MISSION_TYPE names the three lists (mission, fence, rally). An `Item` keeps latitude and
longitude in degrees (as PX4 keeps them, in doubles), whichever message brought it; a download
writes them back as MISSION_ITEM_INT (1e-7 degrees) or as the legacy MISSION_ITEM (float
degrees), as the channel asks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from vehicle_sim.codec import OutMsg

M = mavlink
#: Frames of items with a position; the _INT ones only in MISSION_ITEM_INT.
GLOBAL_FRAMES = frozenset({M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
INT_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})
RELATIVE_FRAMES = frozenset({M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                             M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT})


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: the three lists a vehicle keeps."""

    MISSION = M.MAV_MISSION_TYPE_MISSION
    FENCE = M.MAV_MISSION_TYPE_FENCE
    RALLY = M.MAV_MISSION_TYPE_RALLY

    @classmethod
    def of(cls, value: int) -> MissionType | None:
        try:
            return cls(value)
        except ValueError:
            return None


@dataclass(frozen=True)
class Item:
    """One stored item. In a global frame x and y are latitude and longitude (degrees) and z
    the altitude (AMSL, or above home in a RELATIVE frame); otherwise param5-7 as sent."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    current: int = 0
    autocontinue: int = 1

    @property
    def is_global(self) -> bool:
        return self.frame in GLOBAL_FRAMES

    @property
    def relative_alt(self) -> bool:
        return self.frame in RELATIVE_FRAMES


def item_of(msg: Any, int_message: bool) -> Item:
    """The item a MISSION_ITEM(_INT) carries (latitude/longitude of _INT in degrees)."""
    x, y = float(msg.x), float(msg.y)
    if int_message and msg.frame in GLOBAL_FRAMES:
        x, y = x * 1e-7, y * 1e-7
    return Item(int(msg.command), int(msg.frame),
                (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
                x, y, float(msg.z), int(msg.current), int(msg.autocontinue))


def item_message(item: Item, seq: int, mission_type: int, target: tuple[int, int], *,
                 int_mode: bool, current: bool) -> OutMsg:
    """MISSION_ITEM_INT (or the legacy MISSION_ITEM) for a download. A global item's frame says
    the message kind, as PX4 writes it: GLOBAL(_RELATIVE_ALT)_INT or GLOBAL(_RELATIVE_ALT)."""
    frame = item.frame
    x: float | int = item.x
    y: float | int = item.y
    if item.is_global:
        rel = item.relative_alt
        if int_mode:
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT if rel else M.MAV_FRAME_GLOBAL_INT
            x, y = _e7(item.x), _e7(item.y)
        else:
            frame = M.MAV_FRAME_GLOBAL_RELATIVE_ALT if rel else M.MAV_FRAME_GLOBAL
    elif int_mode:
        x, y = _int32(item.x), _int32(item.y)
    cls = M.MAVLink_mission_item_int_message if int_mode else M.MAVLink_mission_item_message
    return OutMsg(cls, target[0], target[1], seq, frame, item.command, int(current),
                  item.autocontinue, *item.params, x, y, item.z, mission_type)


def _e7(deg: float) -> int:
    return _int32(deg * 1e7)


def _int32(v: float) -> int:
    if not math.isfinite(v):
        return 0x7FFFFFFF
    return max(min(round(v), 2**31 - 1), -(2**31))




def _cmds(*names: str) -> frozenset[int]:
    return frozenset(int(getattr(M, "MAV_CMD_" + n)) for n in names)


#: Commands taken in a global frame (PX4's parse_mavlink_mission_item).
POSITION_COMMANDS = _cmds(
    "NAV_WAYPOINT", "NAV_LOITER_UNLIM", "NAV_LOITER_TIME", "NAV_LAND", "NAV_TAKEOFF",
    "NAV_LOITER_TO_ALT", "NAV_ROI", "DO_SET_ROI", "DO_SET_ROI_LOCATION", "NAV_VTOL_TAKEOFF",
    "NAV_VTOL_LAND", "CONDITION_GATE", "NAV_FENCE_RETURN_POINT",
    "NAV_FENCE_POLYGON_VERTEX_INCLUSION", "NAV_FENCE_POLYGON_VERTEX_EXCLUSION",
    "NAV_FENCE_CIRCLE_INCLUSION", "NAV_FENCE_CIRCLE_EXCLUSION", "NAV_RALLY_POINT",
)
#: Commands taken in MAV_FRAME_MISSION (no position), PX4's list.
MISSION_FRAME_COMMANDS = _cmds(
    "DO_JUMP", "NAV_ROI", "DO_SET_ROI", "DO_WINCH", "DO_GRIPPER", "DO_CHANGE_SPEED",
    "DO_SET_HOME", "DO_LAND_START", "DO_TRIGGER_CONTROL", "DO_DIGICAM_CONTROL",
    "DO_MOUNT_CONFIGURE", "DO_MOUNT_CONTROL", "DO_GIMBAL_MANAGER_PITCHYAW",
    "SET_CAMERA_FOCUS", "DO_GIMBAL_MANAGER_CONFIGURE", "IMAGE_START_CAPTURE",
    "IMAGE_STOP_CAPTURE", "VIDEO_START_CAPTURE", "VIDEO_STOP_CAPTURE", "DO_CONTROL_VIDEO",
    "DO_SET_CAM_TRIGG_DIST", "OBLIQUE_SURVEY", "DO_SET_CAM_TRIGG_INTERVAL", "SET_CAMERA_MODE",
    "SET_CAMERA_SOURCE", "DO_VTOL_TRANSITION", "NAV_DELAY", "NAV_RETURN_TO_LAUNCH",
    "DO_SET_ROI_WPNEXT_OFFSET", "DO_SET_ROI_NONE", "CONDITION_DELAY", "CONDITION_DISTANCE",
    "DO_SET_ACTUATOR",
)
POLYGON_COMMANDS = _cmds("NAV_FENCE_POLYGON_VERTEX_INCLUSION",
                         "NAV_FENCE_POLYGON_VERTEX_EXCLUSION")
CIRCLE_COMMANDS = _cmds("NAV_FENCE_CIRCLE_INCLUSION", "NAV_FENCE_CIRCLE_EXCLUSION")
FENCE_COMMANDS = POLYGON_COMMANDS | CIRCLE_COMMANDS | _cmds("NAV_FENCE_RETURN_POINT")
RALLY_COMMANDS = _cmds("NAV_RALLY_POINT")
#: Which commands each list takes (an item of another list's kind: MAV_MISSION_ERROR).
LIST_COMMANDS = {
    MissionType.FENCE: FENCE_COMMANDS,
    MissionType.RALLY: RALLY_COMMANDS,
}
ROI_COMMANDS = _cmds("NAV_ROI", "DO_SET_ROI")


def check_item(kind: MissionType, item: Item, position_frames: frozenset[int]) -> int:
    """PX4's item checks (parse_mavlink_mission_item, then the per-list hardening): the frame,
    the command for that frame, and that the item belongs in this list."""
    result = _check_frame(item, position_frames)
    return result if result != M.MAV_MISSION_ACCEPTED else _check_list(kind, item)


def _check_frame(item: Item, position_frames: frozenset[int]) -> int:
    roi_mode = item.params[0] if math.isfinite(item.params[0]) else -1
    roi_modes: tuple[int, ...]
    if item.frame in position_frames:
        commands, roi_modes = POSITION_COMMANDS, (M.MAV_ROI_LOCATION, M.MAV_ROI_NONE)
    elif item.frame == M.MAV_FRAME_MISSION:
        commands, roi_modes = MISSION_FRAME_COMMANDS, (M.MAV_ROI_NONE, M.MAV_ROI_WPNEXT,
                                                       M.MAV_ROI_WPINDEX)
    else:
        return int(M.MAV_MISSION_UNSUPPORTED_FRAME)
    if item.command not in commands:
        return int(M.MAV_MISSION_UNSUPPORTED)
    if item.command in ROI_COMMANDS and roi_mode not in roi_modes:
        return int(M.MAV_MISSION_INVALID_PARAM1)
    return int(M.MAV_MISSION_ACCEPTED)


def _check_list(kind: MissionType, item: Item) -> int:
    allowed = LIST_COMMANDS.get(kind)
    if allowed is None:  # the mission list: no fence vertices or rally points
        wrong = item.command in FENCE_COMMANDS or item.command in RALLY_COMMANDS
    else:
        wrong = item.command not in allowed
    # PX4 refuses a polygon of fewer than 3 vertices ("Fence: too few vertices").
    if wrong or (item.command in POLYGON_COMMANDS and not item.params[0] + 0.5 >= 3):
        return int(M.MAV_MISSION_ERROR)
    return int(M.MAV_MISSION_ACCEPTED)
