"""MQTT benchmark (not a timed test): guidance-loop tick lateness with and without the MQTT
bridge, at 16 and 250 vehicles, in one run.

A 20 Hz asyncio loop stands for the station's guidance loop (it sleeps until each tick as
`MissionRunner.fly_phases` does and records how late it wakes). Beside it, in the same event
loop, the real `gcs.mqtt.bridge.MqttBridge` publishes to a private mosquitto on loopback:
snapshots of a synthetic runner at 5 Hz (the same JSON shape and rounding as
`gcs.mqtt.payloads.fleet_snapshot(runner)`: every vehicle, the phase and its N/2 pairs) and
one mission event a second (QoS 1). A subscriber in another process reads everything, so the
broker really delivers. Prints a Markdown table.

    .venv/bin/python benchmarks/bench_mqtt.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import math
import shutil
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import machine
from gcs.mission import MissionEvent
from gcs.mission.events import PairLinked
from gcs.mqtt.bridge import MqttBridge
from gcs.mqtt.config import MqttConfig
from gcs.mqtt.payloads import encode_lenient, snapshot_payload
from gcs.mqtt.urls import parse_broker_url
from gcs.station.runner import StationState

TICK_HZ = 20.0
SUBSCRIBER = """
import sys, paho.mqtt.client as paho
n = 0
def on_message(c, u, m):
    global n
    n += 1
c = paho.Client(paho.CallbackAPIVersion.VERSION2)
c.on_message = on_message
c.connect("127.0.0.1", int(sys.argv[1]))
c.subscribe("bench/#", qos=1)
c.loop_start()
sys.stdin.read()
c.loop_stop()
print(n)
"""


class SyntheticRunner:
    """What the bridge reads of a MissionRunner, for N vehicles flying a phase."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.state = StationState.LINKING
        self.listeners: list[Callable[[MissionEvent], None]] = []
        self.t0 = time.monotonic()

    def snapshot(self) -> dict[str, Any]:
        t = time.monotonic() - self.t0
        vehicles = []
        for i in range(self.n):
            a = t * 0.1 + i
            pos = [round(30 * math.cos(a), 3), round(30 * math.sin(a), 3), -10.0]
            vel = [round(-3 * math.sin(a), 3), round(3 * math.cos(a), 3), 0.0]
            vehicles.append({"id": i + 1, "sysid": i + 1, "network": 0, "autopilot": "px4",
                             "pos_ned_m": pos, "vel_ned_m_s": vel, "mode": "OFFBOARD",
                             "armed": True, "link": "ok", "latch_group": None})
        pairs = [{"agents": [[2 * k + 1], [2 * k + 2]], "distance_m": round(1.0 + k * 1e-3, 4),
                  "linked": False} for k in range(self.n // 2)]
        return {"t_s": round(t, 3), "state": self.state.value,
                "phase": {"index": 1, "of": max(1, math.ceil(math.log2(self.n))),
                          "pairs": pairs}, "vehicles": vehicles}

    def command_start(self) -> str | None:
        return "benchmark"

    def command_pause(self) -> str | None:
        return "benchmark"

    def command_resume(self) -> str | None:
        return "benchmark"

    def command_abort(self, reason: str = "") -> str | None:
        return "benchmark"

    def command_land(self) -> str | None:
        return "benchmark"


async def tick_lateness_ms(seconds: float, emit: Callable[[int], None] | None) -> list[float]:
    loop = asyncio.get_running_loop()
    period = 1.0 / TICK_HZ
    late: list[float] = []
    next_tick = loop.time() + period
    for k in range(int(seconds * TICK_HZ)):
        while (remaining := next_tick - loop.time()) > 0:
            await asyncio.sleep(max(remaining, 0.0005))
        late.append((loop.time() - next_tick) * 1000.0)
        next_tick += period
        if emit is not None and k % int(TICK_HZ) == 0:
            emit(k)
    return late


async def scenario(n: int, seconds: float, port: int | None) -> dict[str, Any]:
    if port is None:
        late = await tick_lateness_ms(seconds, None)
        return {"late": late}
    runner = SyntheticRunner(n)
    cfg = MqttConfig(parse_broker_url(f"mqtt://127.0.0.1:{port}/bench/n{n}"))
    bridge = MqttBridge(cfg, runner, n)
    async with bridge:
        def emit(k: int) -> None:
            event: MissionEvent = PairLinked(k / TICK_HZ, phase=1, pair=[[1], [2]],
                                             distance_m=0.05, by="distance")
            for listener in runner.listeners:
                listener(event)

        late = await tick_lateness_ms(seconds, emit)
    return {"late": late, "stats": bridge.stats}


def snapshot_cost_ms(n: int) -> tuple[float, int]:
    runner = SyntheticRunner(n)
    samples = []
    size = 0
    for _ in range(50):
        t0 = time.perf_counter()
        payload = encode_lenient(snapshot_payload(1, runner.snapshot()))
        samples.append((time.perf_counter() - t0) * 1000.0)
        size = len(payload)
    return statistics.median(samples), size


def pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def start_broker(tmp: Path) -> tuple[subprocess.Popen[bytes], int]:
    binary = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = int(s.getsockname()[1])
    conf = tmp / "mosquitto.conf"
    import os  # noqa: PLC0415
    import pwd  # noqa: PLC0415

    conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n"
                    f"user {pwd.getpwuid(os.geteuid()).pw_name}\n")
    proc = subprocess.Popen([binary, "-c", str(conf)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    for _ in range(200):
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return proc, port
        except OSError:
            time.sleep(0.02)
    raise SystemExit("mosquitto did not start")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="wall seconds per scenario")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        broker, port = start_broker(Path(tmp))
        sub = subprocess.Popen([sys.executable, "-c", SUBSCRIBER, str(port)],
                               stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        try:
            rows = []
            for n in (16, 250):
                base = asyncio.run(scenario(n, args.seconds, None))
                with_mqtt = asyncio.run(scenario(n, args.seconds, port))
                cost, size = snapshot_cost_ms(n)
                rows.append((n, base, with_mqtt, cost, size))
            out, _ = sub.communicate("", timeout=30)
        finally:
            if sub.poll() is None:
                sub.kill()
            broker.terminate()
            broker.wait(timeout=10)
    print(f"Machine: {machine()}")
    print(f"{args.seconds:g} s of a {TICK_HZ:g} Hz loop per scenario; snapshots at 5 Hz, one "
          f"QoS 1 event a second; the subscriber received {out.strip()} messages.\n")
    print("| vehicles | MQTT | tick lateness median | p99 | max | snapshot build+JSON | "
          "snapshot size | published / dropped |")
    print("|---|---|---|---|---|---|---|---|")
    for n, base, with_mqtt, cost, size in rows:
        for label, res in (("off", base), ("on", with_mqtt)):
            late = res["late"]
            stats = res.get("stats")
            pub = (f"{stats.snapshots_published} / {stats.snapshots_dropped}" if stats
                   else "-")
            print(f"| {n} | {label} | {statistics.median(late):.2f} ms | "
                  f"{pct(late, 0.99):.2f} ms | {max(late):.2f} ms | "
                  + (f"{cost:.2f} ms | {size / 1024:.1f} KiB" if stats else "- | -")
                  + f" | {pub} |")
    print("\n" + json.dumps({str(n): {"off_p99_ms": round(pct(b["late"], 0.99), 3),
                                      "on_p99_ms": round(pct(m["late"], 0.99), 3)}
                             for n, b, m, _c, _s in rows}))


if __name__ == "__main__":
    main()
