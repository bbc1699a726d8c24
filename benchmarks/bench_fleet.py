"""Fleet benchmarks (not timed tests): real-time factor of a 16-vehicle fleet at full
telemetry, and the largest fleet that keeps up at 1x with its resident memory per vehicle.

Runs link-sim's own server in process (real UDP sockets on loopback, default stream rates on
both links of every vehicle, nobody listening) and prints a Markdown table.

    .venv/bin/python benchmarks/bench_fleet.py [--quick]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import platform
import statistics
import subprocess
import sys
import time

from vehicle_sim.positions import square_positions
from vehicle_sim.udp import ChannelPlan, FleetServer
from vehicle_sim.world import World, WorldConfig


def _plan() -> ChannelPlan:
    return ChannelPlan(gcs_port=9, gcs_local_base_port=0, api_base_port=10, api_local_base_port=0)


async def _run(count: int, speed: float, sim_s: float) -> tuple[float, float, int]:
    world = World(square_positions(count, 1), WorldConfig(), log=lambda _t: None)
    server = FleetServer(world, _plan(), speed=speed)
    await server.open()
    stop = asyncio.Event()
    t0 = time.perf_counter()
    await server.run(stop, duration_sim_s=sim_s)
    wall = time.perf_counter() - t0
    msgs = server.stats.messages_sent
    server.close()
    return world.time_s / wall, server.stats.max_lag_s, msgs


def rtf(count: int, sim_s: float, repeats: int) -> tuple[float, float]:
    values, rates = [], []
    for _ in range(repeats):
        f, _lag, msgs = asyncio.run(_run(count, float("inf"), sim_s))
        values.append(f)
        rates.append(msgs / (sim_s / f))
    return statistics.median(values), statistics.median(rates)


def keeps_up(count: int, sim_s: float) -> tuple[bool, float, float, float]:
    """(keeps up, max lag s, RSS MB, CPU fraction) of a fleet at 1x, in a fresh process."""
    code = (
        "import asyncio,resource,sys;sys.path.insert(0,'benchmarks');import bench_fleet as b;"
        "import time;c0=time.process_time();w0=time.perf_counter();"
        f"f,lag,_m=asyncio.run(b._run({count},1.0,{sim_s}));"
        "cpu=(time.process_time()-c0)/(time.perf_counter()-w0);"
        "print(f,lag,resource.getrusage(resource.RUSAGE_SELF).ru_maxrss/1024,cpu)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    factor, lag, rss, cpu = (float(x) for x in out)
    return factor > 0.98 and lag < 0.1, lag, rss, cpu


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    with open("/proc/cpuinfo", encoding="utf-8") as f:
        cpu = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                   platform.processor())
    print(f"machine: {os.cpu_count()} CPUs (nproc), {cpu}, Python {platform.python_version()}")
    sim_s = 10.0 if args.quick else 30.0
    f16, rate = rtf(16, sim_s, 3)
    print(f"| 16 vehicles, full telemetry, as fast as possible | {f16:.1f}x real time "
          f"(median of 3, {sim_s:g} s simulated) | {rate:,.0f} messages/s sent |")
    base = keeps_up(1, 10.0)[2]
    for count in ([50, 250] if args.quick else [50, 100, 150, 200, 250]):
        ok, lag, rss, cpu = keeps_up(count, 20.0)
        per = (rss - base) / max(count - 1, 1)
        print(f"| {count} vehicles at 1x | keeps up: {ok} (max lag {lag * 1000:.0f} ms), "
              f"{cpu * 100:.0f} % of one core | RSS {rss:.0f} MB, {per:.3f} MB per vehicle "
              f"above a 1-vehicle fleet ({base:.0f} MB) |")


if __name__ == "__main__":
    main()
