"""`link-sim`: a fleet of simulated PX4-SITL-style (or ArduCopter-style) autopilots over UDP.

    link-sim fleet --count N [--seed S] [--positions FILE] [--speed X] ...
    link-sim vehicle --instance I [...]

Prints one line when every link is bound ("link-sim: 16 PX4 vehicles ready, ...") and one
line when stopped (Ctrl-C or SIGTERM). Errors are one line on stderr and a non-zero exit
(2 for a bad option or file: every number option has a range, shown in --help, and every
host name must resolve); no Python traceback reaches the user.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import dataclasses
import math
import os
import signal
import socket
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from linkwire.argtypes import (
    OneLineParser,
    RangedFloat,
    RangedInt,
    add_version_option,
    exit_status_epilog,
)
from linkwire.argtypes import range_help as _help
from linkwire.codec import DropReason
from linkwire.signing import load_signing_key
from vehicle_sim.autopilot.registry import PERSONALITIES
from vehicle_sim.dynamics import VehicleParams
from vehicle_sim.estimator import PRESETS, EstimatorNoise
from vehicle_sim.faults import FaultConfig
from vehicle_sim.positions import fleet_positions
from vehicle_sim.udp import ChannelPlan, FleetServer
from vehicle_sim.world import MAX_SYSID, PX4_SITL_HOME, CollisionAction, World, WorldConfig

PROG = "link-sim"
#: How often (wall s) --stop-with-parent looks whether the parent is still there.
PARENT_POLL_S = 0.5
EXIT_OK = 0
EXIT_USAGE = 2
EXIT_RUNTIME = 1
#: What each exit status means (--help's epilog).
EXIT_MEANINGS = {EXIT_OK: "stopped (SIGINT, SIGTERM or the end of --duration)",
                 EXIT_RUNTIME: "internal error", EXIT_USAGE: "bad option or file"}


class UsageError(Exception):
    """A bad option or file: reported in one line, exit status 2."""


COUNT = RangedInt(1, MAX_SYSID)
INSTANCE = RangedInt(0, MAX_SYSID - 1)
SEED = RangedInt(0, 2**32 - 1)
PORT = RangedInt(0, 65535)
BAUD = RangedInt(50, 4_000_000)
SPEED = RangedFloat(0.1, 100.0, infinite=("max", "inf"))
CAPTURE_DISTANCE_M = RangedFloat(0.0, 10.0, "m", lo_open=True)
COLLISION_RADIUS_M = RangedFloat(0.0, 10.0, "m")
PERCENT = RangedFloat(0.0, 100.0, "%")
LATENCY_MS = RangedFloat(0.0, 60_000.0, "ms")
DURATION_S = RangedFloat(0.1, 86_400.0, "s")
GNSS_NOISE_M = RangedFloat(0.0, 100.0, "m")
GNSS_DRIFT_TAU_S = RangedFloat(0.1, 3600.0, "s")
#: The --gnss-* options and the EstimatorNoise field each one sets.
GNSS_OPTIONS = (("--gnss-noise-m", "gnss_noise_m"), ("--gnss-drift-m", "gnss_drift_m"),
                ("--gnss-drift-tau-s", "gnss_drift_tau_s"))


def _check_host(flag: str, host: str) -> None:
    """Refuse, in one line, a host name that does not resolve (before anything binds)."""
    try:
        socket.getaddrinfo(host, None, type=socket.SOCK_DGRAM)
    except UnicodeError:
        raise UsageError(f"{flag} {host!r}: not a valid host name") from None
    except OSError as exc:
        raise UsageError(f"{flag} {host!r}: cannot resolve the address "
                         f"({exc.strerror or exc})") from None


def _home(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError("expected LAT,LON,ALT (degrees, degrees, metres AMSL)")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected three numbers, got {text!r}") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise argparse.ArgumentTypeError(f"not a latitude, longitude and altitude: {text!r}")
    return lat, lon, alt


def _serial_list(text: str) -> tuple[str, ...]:
    devices = tuple(p.strip() for p in text.split(",") if p.strip())
    if not devices:
        raise argparse.ArgumentTypeError("expected pty or DEVICE[,DEVICE...]")
    if "pty" in devices and devices != ("pty",):
        raise argparse.ArgumentTypeError("pty stands alone (one pty per vehicle)")
    return devices


def _sysid_list(text: str) -> frozenset[int]:
    try:
        ids = frozenset(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected sysids like 1,2,5, got {text!r}") from None
    if not ids or any(not 1 <= i <= MAX_SYSID for i in ids):
        raise argparse.ArgumentTypeError(f"sysids must be 1-{MAX_SYSID}")
    return ids


def build_parser() -> argparse.ArgumentParser:
    epilog = exit_status_epilog(EXIT_MEANINGS)
    parser = OneLineParser(prog=PROG,
                           description="Simulated PX4-SITL-style autopilots over MAVLink 2.",
                           epilog=epilog)
    add_version_option(parser, PROG)
    sub = parser.add_subparsers(dest="command", metavar="{fleet,vehicle}",
                                parser_class=OneLineParser)
    sub.required = True
    fleet = sub.add_parser("fleet", help="N vehicles in one world", epilog=epilog)
    fleet.add_argument("--count", type=COUNT, required=True,
                       help=_help("number of vehicles, at most 254 - K with --first-instance K",
                                  COUNT))
    vehicle = sub.add_parser("vehicle", help="a single vehicle", epilog=epilog)
    vehicle.add_argument("--instance", type=INSTANCE, required=True,
                         help=_help("instance number I (sysid I+1, API port base+I)", INSTANCE))
    for p in (fleet, vehicle):
        add_version_option(p, PROG)
        p.add_argument("--seed", type=SEED, default=1, help=_help("start-layout seed", SEED, 1))
        p.add_argument("--positions", type=Path, metavar="FILE",
                       help="JSON list of [north_m, east_m] start positions (row k = instance "
                       "k), no two closer than 0.5 m")
        p.add_argument("--speed", type=SPEED, default=1.0, metavar="X",
                       help=_help("simulated seconds per wall second; max = as fast as "
                                  "possible", SPEED, 1))
        p.add_argument("--autopilot", choices=list(PERSONALITIES), default="px4",
                       help="the firmware every vehicle behaves as (its modes, streams, "
                       "heartbeat and command answers): "
                       + ", ".join(f"{name} ({kind.label})" for name, kind in PERSONALITIES.items())
                       + "; default px4")
        p.add_argument("--bind", default="127.0.0.1", metavar="ADDR",
                       help="local address of the vehicle links (default 127.0.0.1)")
        p.add_argument("--gcs-host", default="127.0.0.1", metavar="ADDR",
                       help="where every GCS link sends (default 127.0.0.1)")
        p.add_argument("--gcs-port", type=PORT, default=14550, metavar="P",
                       help=_help("where every GCS link sends", PORT, 14550))
        p.add_argument("--gcs-local-base-port", type=PORT, default=18570, metavar="P",
                       help=_help("GCS link of instance i binds P+i; 0 = ephemeral", PORT, 18570))
        p.add_argument("--api-host", default="127.0.0.1", metavar="ADDR",
                       help="where every API link sends (default 127.0.0.1)")
        p.add_argument("--api-base-port", type=PORT, default=14540, metavar="P0",
                       help=_help("API link of instance i sends to P0+i", PORT, 14540))
        p.add_argument("--api-local-base-port", type=PORT, default=14580, metavar="P",
                       help=_help("API link of instance i binds P+i; 0 = ephemeral", PORT, 14580))
        p.add_argument("--no-api-links", action="store_true", help="GCS links only")
        gcs_link = p.add_mutually_exclusive_group()
        gcs_link.add_argument(
            "--tcp-base-port", type=PORT, default=None, metavar="P",
            help=_help("GCS link of instance i: a TCP server on --bind:P+10*i, as ArduPilot "
                       "SITL's (5760, 5770, ...; a ground station connects tcp://HOST:PORT); "
                       "0 = ports the OS chooses, printed per vehicle", PORT,
                       "UDP to --gcs-host:--gcs-port"))
        gcs_link.add_argument(
            "--serial", type=_serial_list, default=None, metavar="pty|DEVICE[,DEVICE...]",
            help="GCS links over serial lines: pty = a pseudo-terminal per vehicle, its path "
            "printed (a ground station opens it as serial:PATH:57600); or one device per "
            "vehicle")
        p.add_argument("--baud", type=BAUD, default=57600,
                       help=_help("the --serial devices' baud rate", BAUD, 57600))
        if p is fleet:
            p.add_argument("--first-instance", type=INSTANCE, default=0, metavar="K",
                           help=_help("number this fleet's vehicles from instance K (sysid K+1)",
                                      INSTANCE, 0))
        p.add_argument("--home", type=_home, default=PX4_SITL_HOME, metavar="LAT,LON,ALT",
                       help="the world's origin (default PX4 SITL's 47.397742,8.545594,488)")
        p.add_argument("--capture-distance", type=CAPTURE_DISTANCE_M, default=0.10, metavar="M",
                       help=_help("latch capture distance", CAPTURE_DISTANCE_M, 0.1))
        p.add_argument("--stop-with-parent", action="store_true",
                       help="stop when the process that started this one ends (link-demo "
                       "uses it: a killed demo leaves no fleet behind)")
        p.add_argument("--no-latch", action="store_true",
                       help="vehicles without the latch: its command answers UNSUPPORTED, as "
                       "on a stock PX4 (a ground station then flies virtual links)")
        p.add_argument("--collision-radius", type=COLLISION_RADIUS_M, default=0.3, metavar="M",
                       help=_help("collision radius", COLLISION_RADIUS_M, 0.3))
        p.add_argument("--on-collision", choices=[x.value for x in CollisionAction],
                       default="log", help="log (default) or stop (both vehicles' motors cut)")
        p.add_argument("--signing-key", type=Path, metavar="FILE",
                       help="MAVLink 2 signing key: 64 hex digits, 32 bytes, or a passphrase")
        p.add_argument("--loss", type=PERCENT, default=0.0, metavar="PCT",
                       help=_help("packet loss, both directions", PERCENT, 0))
        p.add_argument("--latency-ms", type=LATENCY_MS, default=0.0, metavar="MS",
                       help=_help("added latency, simulated", LATENCY_MS, 0))
        p.add_argument("--duplicate", type=PERCENT, default=0.0, metavar="PCT",
                       help=_help("duplicated datagrams", PERCENT, 0))
        p.add_argument("--fault-sysids", type=_sysid_list, metavar="LIST",
                       help="apply the faults to these sysids only (default all)")
        p.add_argument("--fault-seed", type=SEED, default=None,
                       help=_help("seed of the fault generators", SEED, "--seed"))
        p.add_argument("--estimator-noise", choices=list(PRESETS), default="off",
                       help="GNSS/EKF estimation errors: the autopilot flies on an estimate "
                       "that wanders from the truth; px4-sih = as PX4 SITL with SIH shows it, "
                       "custom = only the --gnss-* values given (default off)")
        p.add_argument("--gnss-noise-m", type=GNSS_NOISE_M, default=None, metavar="M",
                       help=_help("white GNSS position noise per fix and axis, 1-sigma; "
                                  "overrides the preset's", GNSS_NOISE_M, "the preset's"))
        p.add_argument("--gnss-drift-m", type=GNSS_NOISE_M, default=None, metavar="M",
                       help=_help("slow GNSS drift (Gauss-Markov) per axis, 1-sigma",
                                  GNSS_NOISE_M, "the preset's"))
        p.add_argument("--gnss-drift-tau-s", type=GNSS_DRIFT_TAU_S, default=None, metavar="S",
                       help=_help("the drift's correlation time", GNSS_DRIFT_TAU_S,
                                  "the preset's"))
        p.add_argument("--duration", type=DURATION_S, default=None, metavar="S",
                       help=_help("stop after S simulated seconds", DURATION_S, "until stopped"))
    return parser


def _estimator(args: argparse.Namespace) -> EstimatorNoise | None:
    """The estimator-noise model of the command line (None: off)."""
    given = {field: getattr(args, flag[2:].replace("-", "_"))
             for flag, field in GNSS_OPTIONS}
    given = {field: value for field, value in given.items() if value is not None}
    preset = PRESETS[args.estimator_noise]
    if preset is None:
        if given:
            flag = next(f for f, field in GNSS_OPTIONS if field in given)
            raise UsageError(f"{flag} needs --estimator-noise px4-sih or custom")
        return None
    return dataclasses.replace(preset, seed=args.seed, **given)


def _configure(args: argparse.Namespace) -> tuple[World, FleetServer, str]:
    if args.command == "vehicle":
        count, first = 1, args.instance
    else:
        count, first = args.count, args.first_instance
    if first + count > MAX_SYSID:
        raise UsageError(
            f"{count} vehicles from instance {first} need sysids {first + 1}-{first + count}, "
            f"but MAVLink sysids stop at {MAX_SYSID} on one network: run several fleets, each "
            "its own network (its own --gcs-port, sysids from 1 again) and give link-gcs one "
            "--connect per network"
        )
    for flag, host in (("--bind", args.bind), ("--gcs-host", args.gcs_host),
                       ("--api-host", args.api_host)):
        _check_host(flag, host)
    personality = PERSONALITIES[args.autopilot]
    try:
        start = fleet_positions(count, first, args.seed, args.positions)
        cfg = WorldConfig(
            personality=personality,
            first_instance=first,
            home=args.home,
            capture_distance_m=args.capture_distance,
            latches=not args.no_latch,
            collision_radius_m=args.collision_radius,
            on_collision=CollisionAction(args.on_collision),
            vehicle=VehicleParams(),
            unix_epoch_at_start_s=time.time(),
            estimator=_estimator(args),
        )
        faults = FaultConfig(
            loss_pct=args.loss,
            latency_ms=args.latency_ms,
            duplicate_pct=args.duplicate,
            sysids=args.fault_sysids,
            seed=args.seed if args.fault_seed is None else args.fault_seed,
        )
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    key = None
    if args.signing_key is not None:
        try:
            key = load_signing_key(args.signing_key.read_bytes())
        except OSError as exc:
            raise UsageError(
                f"cannot read signing key {args.signing_key}: {exc.strerror or exc}"
            ) from None
        except ValueError as exc:
            raise UsageError(str(exc)) from None
    plan = ChannelPlan(
        bind_host=args.bind,
        gcs_host=args.gcs_host,
        gcs_port=args.gcs_port,
        gcs_local_base_port=args.gcs_local_base_port,
        api_host=args.api_host,
        api_base_port=args.api_base_port,
        api_local_base_port=args.api_local_base_port,
        api_channels=not args.no_api_links,
        tcp_base_port=args.tcp_base_port,
        serial=args.serial,
        baud=args.baud,
    )
    problems = plan.check(first, count)
    if problems:
        raise UsageError(problems[0])
    world = World(start, cfg)
    server = FleetServer(world, plan, speed=args.speed, signing_key=key, faults=faults)
    label = personality.label
    first_sysid, last_sysid = first + 1, first + count
    sysids = f"sysid {first_sysid}" if count == 1 else f"sysids {first_sysid}-{last_sysid}"
    api = [plan.api_remote_port(i) for i in range(first, first + count)
           if plan.api_channel_enabled(i)]
    api_text = "no API links"
    if api:
        span = f"{api[0]}" if len(api) == 1 else f"{api[0]}..{api[-1]}"
        api_text = f"API links -> {span}"
    skipped = [i for i in range(first, first + count)
               if plan.api_channels and not plan.api_channel_enabled(i)]
    if skipped:
        world.log(
            f"instance {skipped[0]}'s API port {plan.api_remote_port(skipped[0])} is the GCS "
            "port: that vehicle has no API link (move the range with --api-base-port)"
        )
    gcs_text = f"GCS link -> {plan.gcs_host}:{plan.gcs_port}"
    if plan.tcp_base_port is not None:
        gcs_text = (f"GCS links: TCP servers on {plan.bind_host}:{plan.tcp_base_port}+10*i"
                    if plan.tcp_base_port else "GCS links: TCP servers (ports above)")
    elif plan.serial is not None:
        gcs_text = ("GCS links: serial ptys (paths above)" if plan.serial == ("pty",)
                    else f"GCS links: serial {','.join(plan.serial)} at {plan.baud} baud")
    ready = (
        f"{PROG}: {count} {label} vehicle{'s' if count != 1 else ''} ready, {sysids}, "
        f"{gcs_text}, {api_text}"
    )
    if args.speed != 1.0:
        ready += ", speed " + ("max" if math.isinf(args.speed) else f"{args.speed:g}x")
    if key is not None:
        ready += ", signing on"
    if cfg.estimator is not None:
        ready += f", estimator noise {args.estimator_noise}"
    return world, server, ready


async def _watch_parent(stop: asyncio.Event, received: list[str]) -> None:
    """Stop once the process that started us is gone (we are re-parented): a killed
    `link-demo` must not leave its fleet running."""
    parent = os.getppid()
    while not stop.is_set():
        await asyncio.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            received.append("the end of its parent process")
            stop.set()


async def _serve(world: World, server: FleetServer, ready: str, duration: float | None,
                 stop_with_parent: bool = False) -> str:
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    received: list[str] = []
    watch = (asyncio.create_task(_watch_parent(stop, received)) if stop_with_parent
             else None)

    def on_signal(name: str) -> None:
        received.append(name)
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        with contextlib.suppress(NotImplementedError, RuntimeError):
            loop.add_signal_handler(sig, on_signal, sig.name)
    try:
        await server.open()
    except OSError as exc:
        raise UsageError(str(exc)) from None
    for line in server.link_lines():
        print(f"{PROG}: {line}", flush=True)
    print(ready, flush=True)
    try:
        await server.run(stop, duration)
    finally:
        server.close()
        if watch is not None:
            watch.cancel()
    rx, stats = server.rx_totals(), server.stats
    drops = ", ".join(f"{reason} {rx.dropped_by_reason.get(reason, 0)}" for reason in DropReason)
    why = f"stopped by {received[0]}" if received else "finished"
    lost, duplicated = server.fault_totals()
    faults = (f"; injected faults: {lost} datagrams lost, {duplicated} duplicated"
              if server.faults.active else "")
    return (
        f"{PROG}: {why} at t={world.time_s:.1f} s simulated (x{server.realtime_factor():.1f} "
        f"real time); rx {rx.messages_in} messages, {rx.dropped} dropped ({drops}); "
        f"tx {stats.messages_sent} messages in {stats.datagrams_sent} datagrams, "
        f"{stats.send_errors} send errors; {world.collisions} collisions; {stats.stalls} "
        f"stalls{faults}"
    )


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        world, server, ready = _configure(args)
        summary = asyncio.run(_serve(world, server, ready, args.duration,
                                     args.stop_with_parent))
    except UsageError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr, flush=True)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{PROG}: stopped", flush=True)
        return EXIT_OK
    except Exception as exc:  # the last line of defence: one line, never a traceback
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr,
              flush=True)
        return EXIT_RUNTIME
    print(summary, flush=True)
    return EXIT_OK


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
