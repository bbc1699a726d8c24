"""Faults injected from outside the programs, shared by the reliability tests
(tests/integration/test_gcs_reliability.py) and the fault campaign (benchmarks/bench_faults.py).
"""

from __future__ import annotations

import random
import socket

from pymavlink.dialects.v10 import ardupilotmega as mavlink1
from pymavlink.dialects.v20 import ardupilotmega as mavlink


def flood_from_new_ports(port: int, seed: int, count: int = 2000,
                         keep_every: int = 40) -> list[socket.socket]:
    """`count` datagrams to 127.0.0.1:port, each from a new source port, in turn random bytes,
    a MAVLink 1 heartbeat (sysid 77) and a MAVLink 2 ATTITUDE of an unknown sysid (201, no
    heartbeat). Every `keep_every`-th socket stays open and is returned, to see what the
    station sends to strangers (the caller closes them)."""
    rng = random.Random(seed)
    v1 = mavlink1.MAVLink(None, srcSystem=77, srcComponent=1)
    v1_heartbeat = mavlink1.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3).pack(v1)
    v2 = mavlink.MAVLink(None, srcSystem=201, srcComponent=1)
    kept: list[socket.socket] = []
    for k in range(count):
        payload = [bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 80))),
                   v1_heartbeat,
                   mavlink.MAVLink_attitude_message(k, 0, 0, 0, 0, 0, 0).pack(v2)][k % 3]
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.sendto(payload, ("127.0.0.1", port))
        if k % keep_every == 0:
            kept.append(s)
        else:
            s.close()
    return kept
