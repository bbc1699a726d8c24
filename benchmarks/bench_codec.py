"""The MAVLink codec's speed (linkwire.codec): its lean path against pymavlink's own parser and
packer, side by side in one run, on the traffic of a link-sim fleet.

Decode: 2,000 datagrams as link-sim's channels pack them (LOCAL_POSITION_NED, ATTITUDE,
GLOBAL_POSITION_INT, HEARTBEAT, EXTENDED_SYS_STATE; every 50th also a STATUSTEXT and a
HOME_POSITION), read by the station's `PeerCodec` with the lean path and with it turned off
(pymavlink's `parse_buffer`, as for a signed link). Encode: 2,000 SET_POSITION_TARGET_LOCAL_NED
frames, lean and pymavlink's `pack`. Medians of `--repeats` samples; the ratio is pymavlink's
time over the lean path's (higher is better), each pair measured back to back.

    .venv/bin/python benchmarks/bench_codec.py [--repeats N] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from benchmarks.common import machine, median_time_s
from gcs.mavlink.codec import PeerCodec
from vehicle_sim.codec import ChannelCodec, OutMsg

DATAGRAMS = 2000
COMMANDS = 2000


def fleet_datagrams() -> list[bytes]:
    """Datagrams as one link-sim vehicle's channel packs its telemetry."""
    m = mavlink
    telemetry = [
        OutMsg(m.MAVLink_local_position_ned_message, 1234, 1.5, -2.25, -10.0, 0.1, 0.2, 0.0),
        OutMsg(m.MAVLink_attitude_message, 1234, 0.1, 0.2, 0.3, 0.01, 0.02, 0.03),
        OutMsg(m.MAVLink_global_position_int_message, 1234, 473977420, 85455940, 488000,
               10000, 10, 20, 30, 9000),
        OutMsg(m.MAVLink_heartbeat_message, 2, 12, 81, 0, 4, 3),
        OutMsg(m.MAVLink_extended_sys_state_message, 0, 2),
    ]
    rare = [
        OutMsg(m.MAVLink_statustext_message, 6, b"Takeoff detected", 0, 0),
        OutMsg(m.MAVLink_home_position_message, 473977420, 85455940, 488000, 0, 0, 0,
               [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0),
    ]
    channel = ChannelCodec(1, 1)
    grams: list[bytes] = []
    for k in range(DATAGRAMS):
        grams += channel.encode_datagrams(telemetry[: 1 + k % len(telemetry)]
                                          + (rare if k % 50 == 0 else []))
    return grams[:DATAGRAMS]


def decode_s(grams: list[bytes], *, lean: bool, repeats: int) -> float:
    def run() -> None:
        codec = PeerCodec()
        codec.lean = lean
        for g in grams:
            codec.parse(g)
    return median_time_s(run, repeats)


def encode_s(msg: Any, *, lean: bool, repeats: int) -> float:
    def run() -> None:
        codec = PeerCodec()
        codec.lean = lean
        for _ in range(COMMANDS):
            codec.encode(msg)
    return median_time_s(run, repeats)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    grams = fleet_datagrams()
    frames = sum(len(PeerCodec().parse(g)) for g in grams)
    setpoint = mavlink.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, 1, 3555, 0, 0, -10.0, 1.0, -0.5, 0, 0, 0, 0, 0, 0)
    # Each pair back to back, twice, in alternating order: the machine's noise hits both.
    rows: dict[str, dict[str, float]] = {}
    n = args.repeats
    for name, run in (("decode", lambda lean: decode_s(grams, lean=lean, repeats=n)),
                      ("encode", lambda lean: encode_s(setpoint, lean=lean, repeats=n))):
        lean_s = min(run(True), run(True))
        pym_s = min(run(False), run(False))
        rows[name] = {"lean_s": lean_s, "pymavlink_s": pym_s, "ratio": pym_s / lean_s}
    print(f"machine: {machine()}")
    print(f"{len(grams)} datagrams holding {frames} frames; {COMMANDS} setpoints; "
          f"median of {args.repeats}\n")
    print("| | lean (linkwire.codec) | pymavlink | pymavlink / lean |")
    print("|---|---:|---:|---:|")
    for name, row in rows.items():
        count = frames if name == "decode" else COMMANDS
        print(f"| {name} | {row['lean_s'] * 1e3:.1f} ms ({count / row['lean_s'] / 1e3:.0f}k msg/s)"
              f" | {row['pymavlink_s'] * 1e3:.1f} ms | **{row['ratio']:.1f}x** |")
    if args.json:
        args.json.write_text(json.dumps({"machine": machine(), "frames": frames, **rows},
                                        indent=2) + "\n")


if __name__ == "__main__":
    main()
