"""MAVLink 2 signing: with --signing-key every vehicle obeys only correctly signed commands;
unsigned and wrongly signed ones are dropped and counted (SYS_STATUS.errors_comm, the exit
summary)."""

from __future__ import annotations

import re
import socket
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from tests.integration.sim_fixtures import Gcs, SimProcess

pytestmark = pytest.mark.integration
KEY = bytes(range(100, 132))


def test_signing_drops_unsigned_and_wrongly_signed(tmp_path: Path) -> None:
    key_file = tmp_path / "key.hex"
    key_file.write_text(KEY.hex() + "\n")
    # One port for three ground stations in turn (unsigned, wrong key, right key), bound
    # before the fleet starts and all along: each reads the socket while it is the station.
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    with sock, SimProcess("--speed", "10", "--signing-key", str(key_file), count=2,
                          gcs_port=sock.getsockname()[1]) as sim:
        assert "signing on" in sim.ready_line
        with Gcs(sock=sock) as plain:
            plain.wait(lambda: 1 in plain.addr and 2 in plain.addr, 10, "vehicles")
            hb = plain.latest[(1, "HEARTBEAT")]
            assert hb.get_msgbuf()[2] & mavlink.MAVLINK_IFLAG_SIGNED  # vehicles sign
            assert plain.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=1.0,
                                 retries=2) is None
            addr = dict(plain.addr)
        with Gcs(sock=sock, signing_key=bytes(32)) as wrong:
            wrong.addr.update(addr)
            assert wrong.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=1.0,
                                 retries=2) is None
        with Gcs(sock=sock, signing_key=KEY) as good:
            good.addr.update(addr)
            assert good.command(1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
            st = good.wait_msg(1, "SYS_STATUS", lambda m: m.errors_comm >= 4, 10)
            assert st.errors_comm >= 4
            hb = good.wait_msg(1, "HEARTBEAT")
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            hb2 = good.wait_msg(2, "HEARTBEAT")
            assert not hb2.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        line = sim.stop()
        unsigned = int(re.search(r"unsigned (\d+)", line).group(1))  # type: ignore[union-attr]
        bad = int(re.search(r"\bsignature (\d+)", line).group(1))  # type: ignore[union-attr]
        assert unsigned >= 2 and bad >= 2
