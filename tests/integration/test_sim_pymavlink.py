"""A pymavlink mavutil client flies a link-sim vehicle by hand, the way a script would: wait
for the heartbeat, read and set parameters (PX4 bytewise ints), arm, take off, offboard with
"velocity xy + position z" (mask 3555), Hold, land."""

from __future__ import annotations

import math
import os
import struct
import time
from typing import Any

import pytest
from pymavlink import mavutil

from tests.integration.sim_fixtures import SimProcess

pytestmark = pytest.mark.integration
OFFBOARD = mavutil.PX4_CUSTOM_MAIN_MODE_OFFBOARD


def recv(conn: Any, kind: str, cond: Any = lambda _m: True, timeout: float = 20.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = conn.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and cond(m):
            return m
    raise AssertionError(f"no {kind} within {timeout} s")


def command(conn: Any, cmd: int, *params: float) -> int:
    p = [float(x) for x in params] + [0.0] * (7 - len(params))
    conn.mav.command_long_send(1, 1, cmd, 0, *p)
    ack = recv(conn, "COMMAND_ACK", lambda m: m.command == cmd, 5.0)
    return int(ack.result)


def test_mavutil_by_hand_with_parameters() -> None:
    os.environ["MAVLINK20"] = "1"
    # The client listens first, on a port the OS chose; the vehicle's API link sends there.
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                      source_component=190, dialect="common")
    try:
        with SimProcess("--speed", "10", count=1, api_base=conn.port.getsockname()[1]) as sim:
            hb = conn.wait_heartbeat(timeout=10)
            assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
            assert conn.target_system == 1
            # The whole parameter list.
            conn.mav.param_request_list_send(1, 1)
            first = recv(conn, "PARAM_VALUE")
            names = {first.param_id}
            while len(names) < first.param_count:
                names.add(recv(conn, "PARAM_VALUE", timeout=5).param_id)
            assert {"MIS_TAKEOFF_ALT", "COM_OF_LOSS_T", "MAV_SYS_ID", "LNK_KV"} <= names
            # An int read (bytewise) and a float set that changes the takeoff.
            conn.mav.param_request_read_send(1, 1, b"MAV_SYS_ID", -1)
            pv = recv(conn, "PARAM_VALUE", lambda m: m.param_id == "MAV_SYS_ID")
            assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 1
            conn.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.0,
                                    mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
            pv = recv(conn, "PARAM_VALUE", lambda m: m.param_id == "MIS_TAKEOFF_ALT")
            assert pv.param_value == pytest.approx(4.0)
            assert command(conn, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            recv(conn, "HEARTBEAT",
                 lambda m: m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            assert command(conn, mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, *([math.nan] * 7)) == 0
            recv(conn, "LOCAL_POSITION_NED", lambda m: m.z < -3.9, 20)
            # Offboard: velocity xy + position z, streamed in step with simulated time.
            def stream() -> None:
                conn.mav.set_position_target_local_ned_send(
                    0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED, 3555, 0, 0, -6.0, 2.0, 0, 0,
                    0, 0, 0, 0, 0)

            stream()
            assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, OFFBOARD, 0) == 0
            deadline = time.monotonic() + 20
            lp = None
            while time.monotonic() < deadline:
                lp = recv(conn, "LOCAL_POSITION_NED")
                stream()
                if abs(lp.vx - 2.0) < 0.1 and abs(lp.z + 6.0) < 0.2:
                    break
            assert lp is not None and abs(lp.vx - 2.0) < 0.1 and abs(lp.z + 6.0) < 0.2
            assert command(conn, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1,
                           mavutil.PX4_CUSTOM_MAIN_MODE_AUTO,
                           mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER) == 0
            hb = recv(conn, "HEARTBEAT")
            assert (hb.custom_mode >> 24) & 0xFF == mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
            assert command(conn, mavutil.mavlink.MAV_CMD_NAV_LAND) == 0
            recv(conn, "HEARTBEAT",
                 lambda m: not m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 30)
            gp = recv(conn, "GLOBAL_POSITION_INT")
            assert abs(gp.relative_alt) < 100  # on the ground (mm)
            sim.stop()
    finally:
        conn.close()
