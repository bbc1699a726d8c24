"""Hostile input: >= 10,000 malformed datagrams (random bytes, truncated frames, bad CRC,
wrong lengths, MAVLink 1 frames, unknown ids, NaN/1e30 setpoints and commands) at a live
fleet on both its links; it neither crashes nor stalls, counts the drops, and then flies."""

from __future__ import annotations

import math
import random
import re
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import Gcs, SimProcess, px4_airborne

pytestmark = pytest.mark.integration
N_PER_LINK = 5200


def malformed(  # noqa: PLR0911 - one return per kind of hostile datagram
    rng: random.Random, client: mavlink.MAVLink
) -> tuple[bytes, bool]:
    """One hostile datagram, and whether it is valid MAVLink 2 (absurd values only)."""
    good = bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(client))
    kind = rng.randrange(9)
    if kind == 0:
        return bytes(rng.getrandbits(8) for _ in range(rng.randrange(1, 280))), False
    if kind == 1:
        return good[: rng.randrange(1, len(good))], False
    if kind == 2:
        b = bytearray(good)
        b[-1] ^= 0x5A
        return bytes(b), False
    if kind == 3:
        b = bytearray(good)
        b[1] = rng.randrange(256)
        return bytes(b), False
    if kind == 4:
        return bytes(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(
            client, force_mavlink1=True)), False
    if kind == 5:
        b = bytearray(good)
        b[7], b[8], b[9] = 0x39, 0x30, 0x0F  # message id 995385: nobody's
        return bytes(b), False
    if kind == 6:
        b = bytearray(good)
        b[0] = 0xFD
        b[2] = 0x80  # unknown incompat flag
        return bytes(b), False
    absurd = rng.choice([math.nan, 1e30, -1e30, math.inf])
    if kind == 7:
        return bytes(mavlink.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, rng.choice([1, 8, 99]), rng.randrange(4096), absurd, absurd, absurd,
            absurd, absurd, absurd, absurd, absurd, absurd, absurd, absurd).pack(client)), True
    cmd = rng.choice([400, 22, 21, 176, 511, 512, 31010, 20, 12345])
    return bytes(mavlink.MAVLink_command_long_message(
        1, 1, cmd, 0, absurd, absurd, absurd, absurd, absurd, absurd, absurd).pack(client)), True


def test_ten_thousand_malformed_datagrams_then_normal_flight() -> None:
    with Gcs() as g, SimProcess("--speed", "10", count=2, api=True, gcs_port=g.port) as sim:
        g.wait(lambda: 1 in g.addr and 2 in g.addr, 10, "vehicles")
        api = sim.api_socks[0]  # vehicle 1's API link sends here (bound before it started)
        api.settimeout(5)
        _data, api_addr = api.recvfrom(65535)
        rng = random.Random(11)
        client = mavlink.MAVLink(None, 255, 190)
        sent_bad = 0
        attack_from_s = g.wait_msg(1, "LOCAL_POSITION_NED").time_boot_ms / 1000.0
        for k in range(2 * N_PER_LINK):
            data, valid = malformed(rng, client)
            sent_bad += not valid
            if k % 2:
                api.sendto(data, api_addr)
            else:
                g.send_raw(1 + (k // 2) % 2, data)
            if k % 50 == 49:
                # Pace the attack so the kernel's receive buffers do not drop it uncounted
                # (a wall-clock pause for the sockets, not for the physics).
                g.pump()
                time.sleep(0.004)
        api.close()
        # Still alive and on time: heartbeats keep coming with simulated time advancing.
        t_before = g.sim_time_s(1)
        g.wait_msg(1, "HEARTBEAT", timeout=10)
        g.wait(lambda: g.sim_time_s(1) > t_before + 1.0, 10, "simulated time advancing")
        assert sim.proc.poll() is None
        # The world's clock ran on through the attack (simulated time, however slow the
        # machine: no wall-clock bound).
        assert g.sim_time_s(1) > attack_from_s + 1.0
        # The absurd commands did not fly anything anywhere.
        for s in (1, 2):
            lp = g.wait_msg(s, "LOCAL_POSITION_NED")
            assert all(math.isfinite(v) and abs(v) < 1.0 for v in (lp.x, lp.y, lp.z))
        # And now it flies normally.
        px4_airborne(g, 2)
        g.setpoint(2, 3555, pos=(0, 0, -2.5), vel=(1.0, 0, 0))
        assert g.set_mode_px4(2, 6) == 0
        g.fly_until([2], lambda s: g.setpoint(s, 3555, pos=(0, 0, -2.5), vel=(1.0, 0, 0)),
                    lambda: abs(g.local(2).vx - 1.0) < 0.1, 30, "1 m/s after the attack")
        st = g.wait_msg(1, "SYS_STATUS")
        assert st.errors_comm > 1000
        line = sim.stop()
        dropped = int(re.search(r"(\d+) dropped", line).group(1))  # type: ignore[union-attr]
        assert dropped >= 0.9 * sent_bad  # the kernel may drop a few datagrams itself
        assert "internal error" not in line
        assert not any("Traceback" in e for e in sim.stderr_lines)
