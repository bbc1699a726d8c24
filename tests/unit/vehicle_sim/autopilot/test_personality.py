"""The personality seam: the tables of every personality are complete and consistent, the
navigator walks its transition table, and a third personality is one subclass."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from linkwire.modes import AutopilotKind, CopterMode, PX4Mode
from vehicle_sim.autopilot.core import Autopilot
from vehicle_sim.autopilot.navigation import ENTRY, Nav, NavEvent, NavState
from vehicle_sim.autopilot.personality import Personality
from vehicle_sim.autopilot.px4 import PX4, OffboardLossAction
from vehicle_sim.autopilot.registry import DEFAULTS, PERSONALITIES, personality_of
from vehicle_sim.loopback import LoopbackGcs
from vehicle_sim.world import World, WorldConfig

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
ARM = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
VEL_YAW = 2503
OFFBOARD = PX4Mode.OFFBOARD.main


def make(personality: AutopilotKind | Personality = AutopilotKind.PX4) -> LoopbackGcs:
    cfg = WorldConfig(personality=personality, channel_count=1)
    return LoopbackGcs(World(np.array([[0.0, 0.0]]), cfg, log=lambda _t: None))


def set_int_param(g: LoopbackGcs, name: bytes, value: int) -> None:
    g.send(1, mavlink.MAVLink_param_set_message(
        1, 1, name, struct.unpack("<f", struct.pack("<i", value))[0],
        mavlink.MAV_PARAM_TYPE_INT32))


def px4_airborne(g: LoopbackGcs, arm: bool = True) -> Autopilot:
    if arm:
        assert g.command(1, ARM, 1) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == ACCEPTED
    g.run(5.0)
    ap: Autopilot = g.autopilot(1)
    return ap


# --- every personality's tables -------------------------------------------------------------
@pytest.mark.parametrize("personality", list(PERSONALITIES.values()), ids=lambda p: p.name)
def test_mode_tables_are_complete_and_round_trip(personality: Personality) -> None:
    modes = list(personality.navs)
    assert {personality.boot_mode, personality.land_mode, personality.rtl_mode} <= set(modes)
    assert personality.nav_of(personality.land_mode) is Nav.LAND
    assert personality.nav_of(personality.rtl_mode) is Nav.RTL
    for mode in modes:
        assert personality.nav_of(mode) in ENTRY
        assert personality.mode_from_custom(personality.custom_mode(mode)) == mode
    # Every personality says where a takeoff ends, and a mode it switches to flies that.
    assert (NavState.TAKEOFF, NavEvent.ALTITUDE_REACHED) in personality.transitions
    for nav, mode in personality.modes_after.items():
        assert personality.nav_of(mode) is nav
    names = [spec.name for spec in personality.param_specs(1)]
    assert len(names) == len(set(names))


def test_the_registry_names_each_kind_by_its_default() -> None:
    assert set(PERSONALITIES) == {kind.value for kind in AutopilotKind}
    for kind, personality in DEFAULTS.items():
        assert personality.kind is kind and personality.name == kind.value
        assert personality.label == kind.label
        assert personality_of(kind) is personality
    custom = PX4()
    assert personality_of(custom) is custom


def test_com_obl_rc_act_is_the_enum_and_its_range() -> None:
    spec = next(s for s in PX4().param_specs(1) if s.name == "COM_OBL_RC_ACT")
    assert [a.value for a in OffboardLossAction] == list(range(int(spec.maximum) + 1))


@pytest.mark.parametrize(
    ("action", "mode"),
    [
        (OffboardLossAction.POSITION, PX4Mode.HOLD),
        (OffboardLossAction.ALTITUDE, PX4Mode.HOLD),
        (OffboardLossAction.MANUAL, PX4Mode.HOLD),
        (OffboardLossAction.RETURN, PX4Mode.RTL),
        (OffboardLossAction.LAND, PX4Mode.LAND),
        (OffboardLossAction.HOLD, PX4Mode.HOLD),
        (OffboardLossAction.TERMINATE, None),
        (OffboardLossAction.DISARM, None),
    ],
)
def test_each_offboard_loss_action(action: OffboardLossAction, mode: PX4Mode | None) -> None:
    g = make()
    set_int_param(g, b"COM_OBL_RC_ACT", action)
    ap = px4_airborne(g)
    g.setpoint(1, VEL_YAW)
    assert g.set_mode_px4(1, OFFBOARD) == ACCEPTED
    g.run(1.2)  # COM_OF_LOSS_T = 1 s
    if mode is None:  # both disarm at once (docs/mavlink.md), neither terminates
        assert not ap.armed and not ap.terminated
    else:
        assert ap.mode is mode and ap.armed


# --- the navigator ----------------------------------------------------------------------------
def test_return_walks_its_phases_in_order() -> None:
    g = make()
    g.send(1, mavlink.MAVLink_param_set_message(1, 1, b"RTL_RETURN_ALT", 5.0,
                                                mavlink.MAV_PARAM_TYPE_REAL32))
    ap = px4_airborne(g)
    ap.home_ned_m = (6.0, 0.0, 0.0)
    assert g.command(1, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH) == ACCEPTED
    seen: list[NavState] = []
    landing: set[NavState] = set()

    def watch() -> None:
        if not seen or seen[-1] is not ap.nav_state:
            seen.append(ap.nav_state)
        if g.latest[(1, "EXTENDED_SYS_STATE")].landed_state == mavlink.MAV_LANDED_STATE_LANDING:
            landing.add(ap.nav_state)

    g.run(30.0, each_tick=watch)
    assert seen == [NavState.RTL_CLIMB, NavState.RTL_RETURN, NavState.RTL_LAND]
    assert landing == {NavState.RTL_LAND}
    assert not ap.armed


@pytest.mark.parametrize(
    ("kind", "state", "mode"),
    [(AutopilotKind.PX4, NavState.HOLD, PX4Mode.HOLD),
     (AutopilotKind.ARDUPILOT, NavState.GUIDED, CopterMode.GUIDED)],
)
def test_where_a_takeoff_ends_is_the_personality_s_row(
        kind: AutopilotKind, state: NavState, mode: PX4Mode | CopterMode) -> None:
    g = make(kind)
    ap = g.autopilot(1)
    if kind is AutopilotKind.ARDUPILOT:
        g.command(1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                  int(CopterMode.GUIDED))
    assert g.command(1, ARM, 1) == ACCEPTED
    assert g.command(1, mavlink.MAV_CMD_NAV_TAKEOFF, math.nan, 0, 0, math.nan, math.nan,
                     math.nan, 2.5 if kind is AutopilotKind.ARDUPILOT else math.nan) == ACCEPTED
    assert ap.nav_state is NavState.TAKEOFF
    g.run(5.0)
    assert ap.nav_state is state and ap.mode is mode and ap.armed


# --- a third personality is one subclass ------------------------------------------------------
class PX4NoPreflightDisarm(PX4):
    """A PX4 build with other rules: no auto-disarm before a takeoff, and its own version."""

    name = "px4-no-preflight-disarm"
    firmware_version = (1 << 24) | (14 << 16) | mavlink.FIRMWARE_VERSION_TYPE_DEV

    def auto_disarm(self, ap: Autopilot, on_ground_s: float) -> str | None:
        return super().auto_disarm(ap, on_ground_s) if ap.took_off_since_arming else None


def test_a_third_personality_changes_only_its_own_rules() -> None:
    stock, variant = make(), make(PX4NoPreflightDisarm())
    for g in (stock, variant):
        assert g.command(1, ARM, 1) == ACCEPTED
        g.run(11.0)  # COM_DISARM_PRFLT = 10 s
        assert g.command(1, mavlink.MAV_CMD_REQUEST_MESSAGE,
                         mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    assert not stock.autopilot(1).armed
    assert variant.autopilot(1).armed
    assert variant.latest[(1, "AUTOPILOT_VERSION")].flight_sw_version == (
        PX4NoPreflightDisarm.firmware_version)
    assert stock.latest[(1, "AUTOPILOT_VERSION")].flight_sw_version == PX4.firmware_version
    # The rest is PX4's: its HEARTBEAT, its takeoff ending in Hold, its disarm after landing.
    assert variant.latest[(1, "HEARTBEAT")].autopilot == mavlink.MAV_AUTOPILOT_PX4
    ap = px4_airborne(variant, arm=False)  # still armed
    assert ap.mode is PX4Mode.HOLD
    assert variant.command(1, mavlink.MAV_CMD_NAV_LAND) == ACCEPTED
    variant.run(10.0)
    assert not ap.armed
    assert any("Disarmed by landing" in t for t in variant.statustexts(1))

