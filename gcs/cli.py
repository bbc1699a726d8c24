"""`link-gcs`: the ground station's command line.

Subcommands:
- `simulate`: the paper's experiment in process (no network), writing a run directory;
- `run`: the mission over MAVLink with real or simulated vehicles (gcs.station), optionally
  publishing to an MQTT broker and taking operator commands from it (`--mqtt URL`);
- `serve`: as `run`, but once the vehicles are ready it waits for a start command over MQTT;
- `report DIR`: redraw a run directory's figures from its recorded data.

Every user error ends in one line on stderr and exit status 2; an interrupted run exits 130.
No traceback reaches the user unless LINK_DEBUG=1 is set.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gcs.guidance import GuidanceParams
from gcs.link.transport import LinkError
from gcs.link.urls import Endpoint, UrlError, parse_url
from gcs.mission import LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.mission.verdict import EXIT_STATUS, Outcome
from gcs.mqtt.bridge import MqttEdge, MqttRefusedError
from gcs.mqtt.config import DEFAULT_RATE_HZ, ENV_PASSWORD, ENV_USERNAME, MqttConfigError
from gcs.mqtt.config import config_from_options as mqtt_config_from_options
from gcs.report.console import progress_printer
from gcs.report.recorder import RunRecorder, in_progress_summary, recording_edge
from gcs.report.rundir import (
    RunData,
    RunDirError,
    build_failed_summary,
    build_summary,
    check_run_dir,
    clear_run_dir,
    load_run_dir,
)
from gcs.sim import InProcessConfig, PositionsError, load_positions, random_positions
from gcs.sim.inprocess import run_inprocess
from gcs.sim.positions import MAX_FILE_VEHICLES, MAX_SQUARE_COUNT
from gcs.station.runner import Edge, FailsafePolicy, RunConfig, run_mission
from linkwire.argtypes import OneLineParser, RangedFloat, RangedInt, range_help
from linkwire.signing import load_signing_key

PROG = "link-gcs"
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130
#: MAVLink system ids 1-254 tell the vehicles of one network (one --connect URL) apart.
MAX_SYSIDS_PER_NETWORK = 254
DEFAULT_CONNECT = "udpin://0.0.0.0:14550"


def _say(text: str) -> None:
    print(text, flush=True)


class UserError(Exception):
    """A problem the user can fix; printed as one line."""


#: The number options' ranges (docs/ground-station.md, "Bad input").
SIM_COUNT = RangedInt(1, MAX_FILE_VEHICLES)
RUN_COUNT = RangedInt(1, MAX_FILE_VEHICLES)  # and at most 254 per network: check_run_options
SEED = RangedInt(0, 2**32 - 1)
SPEED = RangedFloat(0.1, 100.0)
RATE_HZ = RangedFloat(1.0, 200.0, "Hz")
ALTITUDE_M = RangedFloat(1.0, 500.0, "m")
TIMEOUT_S = RangedFloat(0.1, 86_400.0, "s")
MQTT_RATE_HZ = RangedFloat(0.1, 50.0, "Hz")  # gcs.mqtt.config caps it at 50
PERCENT = RangedFloat(0.0, 100.0, "%")
K_GAIN = RangedFloat(0.0, 100.0, lo_open=True, name="K")
DELTA_M = RangedFloat(0.001, 10.0, "m", name="delta")
MAX_SPEED_M_S = RangedFloat(0.1, 50.0, "m/s")


def _add_guidance_options(
    p: argparse.ArgumentParser, max_speed_default: float | None = None
) -> None:
    d = GuidanceParams()
    g = p.add_argument_group("guidance (paper Table 1 defaults)")
    for flag, name, what in (("--wa", "Wa", "attraction weight W_a"),
                             ("--wr", "Wr", "repulsion weight W_r"),
                             ("--wf", "Wf", "flock-centring weight W_f")):
        weight = RangedFloat(0.0, 1e6, name=name)
        g.add_argument(flag, type=weight, default=getattr(d, name),
                       help=range_help(what, weight, getattr(d, name)))
    g.add_argument("--k-gain", type=K_GAIN, default=d.K,
                   help=range_help("descent gain K", K_GAIN, d.K))
    g.add_argument("--delta-m", type=DELTA_M, default=d.delta,
                   help=range_help("linking distance delta", DELTA_M, d.delta))
    g.add_argument("--max-speed-m-s", type=MAX_SPEED_M_S, default=max_speed_default,
                   help=range_help("clamp the commanded horizontal speed", MAX_SPEED_M_S,
                                   "off, as in the paper" if max_speed_default is None
                                   else f"{max_speed_default:g} m/s"))


def add_run_options(p: argparse.ArgumentParser, *, demo: bool = False) -> None:
    """The options of `link-gcs run` (and, where they apply, of `link-demo`)."""
    if not demo:
        p.add_argument("--count", type=RUN_COUNT, required=True,
                       help=f"number of vehicles to discover and fly ({RUN_COUNT}, at most "
                       f"{MAX_SYSIDS_PER_NETWORK} per --connect URL)")
        p.add_argument("--connect", action="append", metavar="URL", default=None,
                       help=f"MAVSDK-style URL, repeatable: {DEFAULT_CONNECT} (default), "
                       "udpout://HOST:PORT; each URL is one network")
        p.add_argument("--speed", type=SPEED, default=1.0,
                       help=range_help("simulated seconds per wall second of the fleet, 1 for "
                                       "real vehicles", SPEED, 1))
    p.add_argument("--out", type=Path, default=None, help="run directory (default runs/*)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier run in --out (only a run's own files are removed)")
    p.add_argument("--rate", type=RATE_HZ, default=20.0,
                   help=range_help("guidance rate", RATE_HZ, 20))
    p.add_argument("--altitude-m", type=ALTITUDE_M, default=10.0,
                   help=range_help("common flight altitude above the first vehicle's home",
                                   ALTITUDE_M, 10))
    p.add_argument("--land", action="store_true", help="land everyone at the end")
    p.add_argument("--signing-key", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing key file (64 hex digits, 32 bytes or a passphrase)")
    p.add_argument("--preflight-timeout-s", type=TIMEOUT_S, default=60.0,
                   help=range_help("how long the vehicles may take to be heard and pass the "
                                   "pre-arm checks", TIMEOUT_S, 60))
    p.add_argument("--phase-timeout-s", type=TIMEOUT_S, default=300.0,
                   help=range_help("simulated seconds a phase may take before the mission aborts",
                                   TIMEOUT_S, 300))
    p.add_argument("--lost-timeout-s", type=TIMEOUT_S, default=3.0,
                   help=range_help("a vehicle silent this long is dropped from the mission",
                                   TIMEOUT_S, 3))
    p.add_argument("--on-failsafe", choices=[x.value for x in FailsafePolicy],
                   default=FailsafePolicy.REENGAGE.value,
                   help="a vehicle that leaves OFFBOARD/GUIDED, disarms or reboots mid-mission: "
                   "reengage (default: stream setpoints and switch back, 3 tries, then drop it), "
                   "drop (out of the mission at once, its mate pairs again) or abort (HOLD for "
                   "everyone, the mission fails)")
    p.add_argument("--no-rejoin", action="store_true",
                   help="a lost vehicle that comes back stays out (default: it rejoins at the "
                   "next phase when armed and at the mission altitude)")
    p.add_argument("--fleet-silence-timeout-s", type=TIMEOUT_S, default=30.0,
                   help=range_help("no vehicle at all heard this long (wall seconds: the "
                                   "fleet's clock stops with it) fails the mission", TIMEOUT_S,
                                   30))
    p.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    p.add_argument("--quiet", action="store_true", help="print only the final lines")
    m = p.add_argument_group("MQTT (docs/mqtt.md)")
    m.add_argument("--mqtt", metavar="URL", default=None,
                   help="publish the fleet and take operator commands through a broker: "
                   "mqtt://[USER@]HOST[:PORT][/PREFIX] or mqtts:// (TLS); PREFIX names the "
                   f"fleet (default link/fleet); user and password also from {ENV_USERNAME} "
                   f"and {ENV_PASSWORD}")
    m.add_argument("--mqtt-rate-hz", type=MQTT_RATE_HZ, default=None,
                   help=range_help("fleet snapshots per wall second", MQTT_RATE_HZ,
                                   DEFAULT_RATE_HZ))
    m.add_argument("--mqtt-password-file", type=Path, default=None, metavar="FILE",
                   help=f"the broker password: the file's first line (instead of {ENV_PASSWORD})")
    m.add_argument("--mqtt-ca", type=Path, default=None, metavar="FILE",
                   help="CA certificate (PEM) that signed the broker's, for mqtts://")
    _add_guidance_options(p, max_speed_default=5.0)


def run_config_from(args: argparse.Namespace, endpoints: list[Endpoint], speed: float,
                    out: Path, *, wait_for_start: bool = False) -> RunConfig:
    key = None
    if args.signing_key is not None:
        try:
            key = load_signing_key(args.signing_key.read_bytes())
        except OSError as exc:
            raise UserError(f"cannot read signing key {args.signing_key}: "
                            f"{exc.strerror or exc}") from None
        except ValueError as exc:
            raise UserError(f"signing key {args.signing_key}: {exc}") from None
    mqtt_edge_from(args)  # a bad --mqtt option is an error before anything starts
    try:
        return RunConfig(
            count=args.count, endpoints=tuple(endpoints), out_dir=out, speed=speed,
            rate_hz=args.rate, altitude_m=args.altitude_m, land=args.land, signing_key=key,
            guidance=_guidance_from(args), preflight_timeout_s=args.preflight_timeout_s,
            phase_timeout_s=args.phase_timeout_s, lost_timeout_s=args.lost_timeout_s,
            wait_for_start=wait_for_start, on_failsafe=FailsafePolicy(args.on_failsafe),
            rejoin=not args.no_rejoin, fleet_silence_abort_wall_s=args.fleet_silence_timeout_s,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def _warn(text: str) -> None:
    print(f"{PROG}: {text}", file=sys.stderr, flush=True)


def mqtt_edge_from(args: argparse.Namespace) -> MqttEdge | None:
    """The MQTT edge of `--mqtt URL` (None without it); option errors are one line."""
    if getattr(args, "mqtt", None) is None:
        return None
    try:
        rate = DEFAULT_RATE_HZ if args.mqtt_rate_hz is None else args.mqtt_rate_hz
        cfg = mqtt_config_from_options(args.mqtt, rate_hz=rate,
                                       password_file=args.mqtt_password_file,
                                       ca_file=args.mqtt_ca)
    except MqttConfigError as exc:
        raise UserError(str(exc)) from None
    return MqttEdge(cfg, say=(lambda _t: None) if args.quiet else _say, warn=_warn)


def default_out(prefix: str) -> Path:
    """runs/PREFIX-YYYYmmdd-HHMMSS, with -2, -3 ... after it when that one exists (two runs
    started within one second)."""
    base = Path("runs") / time.strftime(f"{prefix}-%Y%m%d-%H%M%S")
    out, k = base, 2
    while out.exists():
        out, k = base.with_name(f"{base.name}-{k}"), k + 1
    return out


def check_out(out: Path, overwrite: bool) -> list[Path]:
    """Refuse an --out that would replace an earlier run (unless --overwrite) or that no run
    should write into (a file, under a file, /, the home directory), in one line; the old
    run's files to remove (`claim_out`) once the other options are checked."""
    try:
        return check_run_dir(out, overwrite=overwrite)
    except RunDirError as exc:
        raise UserError(str(exc)) from None


def claim_out(out: Path, old_files: list[Path]) -> None:
    try:
        clear_run_dir(out, old_files)
    except RunDirError as exc:
        raise UserError(str(exc)) from None


def fly_over_mavlink(cfg: RunConfig, args: argparse.Namespace,
                     extra_edges: Sequence[Edge] = ()) -> int:
    """Run the mission, recording the run directory as it flies (gcs.report.recorder), write
    the final summary, print the outcome; the exit status."""
    wall0 = time.perf_counter()
    mqtt = mqtt_edge_from(args)
    recorder = RunRecorder(cfg.out_dir)
    start_meta: dict[str, Any] = {"backend": "mavlink",
                                  "connections": [str(e) for e in cfg.endpoints]}
    try:
        recorder.open(in_progress_summary(meta=start_meta))
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    try:
        return _fly_and_record(cfg, args, extra_edges=extra_edges, mqtt=mqtt,
                               recorder=recorder, start_meta=start_meta, wall0=wall0)
    finally:
        with contextlib.suppress(RunDirError):
            recorder.close()


def _fly_and_record(cfg: RunConfig, args: argparse.Namespace, *, extra_edges: Sequence[Edge],
                    mqtt: MqttEdge | None, recorder: RunRecorder, start_meta: dict[str, Any],
                    wall0: float) -> int:
    if not args.quiet:
        verb = getattr(args, "command", None) or "run"
        print(f"{PROG} {verb}: waiting for {cfg.count} vehicles on "
              f"{', '.join(map(str, cfg.endpoints))}", flush=True)
    edges: list[Edge] = [recording_edge(recorder, warn=_warn), *extra_edges,
                         *([mqtt] if mqtt else [])]
    try:
        result = asyncio.run(run_mission(cfg, progress_printer(args.quiet, _say),
                                         None if args.quiet else _say, edges=edges))
    except (LinkError, MqttRefusedError) as exc:
        with contextlib.suppress(RunDirError):  # the record says why nothing flew
            recorder.summary(build_failed_summary([], [], str(exc),
                                                  {**start_meta, "error": str(exc)}))
        raise UserError(str(exc)) from None
    wall = time.perf_counter() - wall0
    meta = {**result.meta, "wall_time_s": round(wall, 3)}
    if mqtt is not None:
        meta["mqtt"] = mqtt.summary()
    if result.controller is None:  # over before the linking phases: say why, keep the record
        error = result.error or "interrupted"
        vehicles = [int(v) for v in result.meta.get("autopilots", {})]
        with contextlib.suppress(RunDirError):
            recorder.extend_events(result.events)
            recorder.summary(build_failed_summary(vehicles, result.events, error, meta))
            recorder.close()
            if not args.quiet:
                print(f"run directory: {cfg.out_dir} (summary.json, events.jsonl, "
                      "telemetry.tlog)", flush=True)
        print(f"{PROG}: {error}", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED if result.interrupted else EXIT_FAILED
    summary = write_outputs(cfg.out_dir, result.controller, result.events, result.samples,
                            result.total_time_s, meta=meta, figures=not args.no_figures,
                            recorder=recorder)
    status = report_outcome(summary, cfg.out_dir, wall)
    return EXIT_INTERRUPTED if result.interrupted else status


def cmd_run(args: argparse.Namespace) -> int:
    try:
        endpoints = [parse_url(u) for u in (args.connect or ["udpin://0.0.0.0:14550"])]
    except UrlError as exc:
        raise UserError(str(exc)) from None
    out = args.out or default_out("run")
    old_files = check_out(out, args.overwrite)
    cfg = run_config_from(args, endpoints, args.speed, out)
    claim_out(out, old_files)
    return fly_over_mavlink(cfg, args)


def cmd_serve(args: argparse.Namespace) -> int:
    """`run` that waits, ready, for a start command over MQTT (`--mqtt` is required)."""
    if args.mqtt is None:
        raise UserError("serve needs --mqtt URL: the start command comes from the broker")
    try:
        endpoints = [parse_url(u) for u in (args.connect or ["udpin://0.0.0.0:14550"])]
    except UrlError as exc:
        raise UserError(str(exc)) from None
    out = args.out or default_out("serve")
    old_files = check_out(out, args.overwrite)
    cfg = run_config_from(args, endpoints, args.speed, out, wait_for_start=True)
    claim_out(out, old_files)
    return fly_over_mavlink(cfg, args)


def _guidance_from(args: argparse.Namespace) -> GuidanceParams:
    try:
        return GuidanceParams(
            Wa=args.wa, Wr=args.wr, Wf=args.wf, K=args.k_gain, delta=args.delta_m,
            speed_limit_m_s=args.max_speed_m_s,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog=PROG, description="Link! fleet ground station: potential-field in-flight linking."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=OneLineParser)

    sim = sub.add_parser(
        "simulate",
        help="fly the linking mission in process (the paper's Section IV experiment)",
        description="Fly the whole linking mission on the in-process backend: every vehicle "
        "runs the paper's vehicle model, the guidance runs at --rate. Writes a run directory.",
    )
    sim.add_argument("--count", type=SIM_COUNT, default=None,
                     help=range_help(f"number of vehicles, at most {MAX_SQUARE_COUNT} without "
                                     "--positions", SIM_COUNT, "16, or the positions file's count"))
    sim.add_argument("--seed", type=SEED, default=1,
                     help=range_help("seed of the random start positions", SEED, 1))
    sim.add_argument("--positions", type=Path, default=None,
                     help="JSON array of [north_m, east_m] pairs; vehicle k is id k+1")
    sim.add_argument("--out", type=Path, default=None, help="run directory (default runs/sim-*)")
    sim.add_argument("--overwrite", action="store_true",
                     help="replace an earlier run in --out (only a run's own files are removed)")
    sim.add_argument("--rate", type=RATE_HZ, default=20.0,
                     help=range_help("guidance rate, a divisor of the 200 Hz physics rate", RATE_HZ,
                                     20))
    sim.add_argument("--altitude-m", type=ALTITUDE_M, default=10.0,
                     help=range_help("common altitude", ALTITUDE_M, 10))
    sim.add_argument("--phase-timeout-s", type=TIMEOUT_S, default=600.0,
                     help=range_help("simulated seconds a phase may take before the mission aborts",
                                     TIMEOUT_S, 600))
    sim.add_argument("--no-figures", action="store_true", help="skip drawing the figures")
    sim.add_argument("--quiet", action="store_true", help="print only the final line")
    _add_guidance_options(sim)

    run = sub.add_parser(
        "run",
        help="fly the linking mission with real or simulated vehicles over MAVLink",
        description="Connect (default: listen on udp 14550, where every PX4 SITL vehicle "
        "sends), discover --count vehicles by heartbeat, arm, take off, fly the linking "
        "phases in OFFBOARD (PX4) or GUIDED (ArduPilot), hold (or land). Writes a run "
        "directory with telemetry.tlog.",
    )
    add_run_options(run)

    serve = sub.add_parser(
        "serve",
        help="connect to the vehicles, then wait for a start command over MQTT and fly",
        description="As `run`, with --mqtt required: connect, discover and check the vehicles, "
        "publish the status `ready` and wait for a `start` command on PREFIX/commands "
        "(docs/mqtt.md); then fly the linking mission and write the run directory.",
    )
    add_run_options(serve)

    rep = sub.add_parser("report", help="redraw the figures of a run directory")
    rep.add_argument("run_dir", type=Path, help="a run directory written by simulate or run")
    return parser


def _draw(run: RunData) -> list[Path]:
    # Imported here so that matplotlib loads only when figures are drawn (fast CLI start).
    from gcs.report.figures import draw_all  # noqa: PLC0415

    return draw_all(run)


def cmd_simulate(args: argparse.Namespace) -> int:
    params = _guidance_from(args)
    try:
        if args.positions is not None:
            start = load_positions(args.positions, count=args.count)
        else:
            start = random_positions(16 if args.count is None else args.count, args.seed)
        config = InProcessConfig(
            guidance=params,
            altitude_m=args.altitude_m,
            rate_hz=args.rate,
            phase_timeout_s=args.phase_timeout_s,
        )
    except (PositionsError, ValueError) as exc:
        raise UserError(str(exc)) from None
    out = args.out or default_out("sim")
    claim_out(out, check_out(out, args.overwrite))
    n = start.shape[0]
    source = f"positions from {args.positions}" if args.positions else f"seed {args.seed}"
    if not args.quiet:
        print(f"{PROG} simulate: {n} vehicles ({source}), guidance {config.rate_hz:g} Hz, "
              f"physics {config.vehicle.physics_rate_hz:g} Hz, in process", flush=True)
    record = run_inprocess(start, config, on_event=progress_printer(args.quiet, _say),
                           seed=None if args.positions else args.seed)
    ctrl = record.controller
    assert ctrl is not None
    meta: dict[str, Any] = {
        "backend": record.backend,
        "seed": record.seed,
        "positions_file": str(args.positions) if args.positions else None,
        "start_positions_ne_m": start.round(4).tolist(),
        "altitude_m": config.altitude_m,
        "rate_hz": config.rate_hz,
        "wall_time_s": round(record.wall_time_s, 3),
        "vehicle": config.vehicle.as_dict(),
    }
    summary = write_outputs(out, ctrl, record.events, record.samples, record.sim_time_s,
                            meta=meta, figures=not args.no_figures)
    return report_outcome(summary, out, record.wall_time_s)


def write_outputs(
    out: Path,
    ctrl: LinkingController,
    events: list[MissionEvent],
    samples: list[TickSample],
    total_time_s: float,
    *,
    meta: dict[str, Any],
    figures: bool,
    recorder: RunRecorder | None = None,
) -> dict[str, Any]:
    """Write the run directory (the rest of the events and samples `recorder` has not seen,
    then the final summary; a new recorder when none) and (unless told not to) draw its
    figures; returns the summary."""
    summary = build_summary(ctrl, events, samples, total_time_s, meta)
    try:
        if recorder is None:
            recorder = RunRecorder(out).open()
        recorder.extend_events(events)
        recorder.extend_samples(samples)
        recorder.summary(summary)
        recorder.close()
        summary["figures"] = [p.name for p in _draw(load_run_dir(out))] if figures else []
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    return summary


def report_outcome(summary: dict[str, Any], out: Path, wall_time_s: float) -> int:
    """The last lines a user reads: what happened and where the files are. The exit status is
    the verdict's (gcs.mission.verdict): 0 linked, 3 partial (the lost vehicles named), 1
    failed; `linked` alone never decides it."""
    files = ["summary.json", "events.jsonl", "trace.jsonl"]
    if (out / "telemetry.tlog").exists():
        files.append("telemetry.tlog")
    drawn = f", {len(summary['figures'])} figures" if summary.get("figures") else ""
    n = len(summary["vehicles"])
    outcome = Outcome(summary.get("outcome", Outcome.FAILED.value))
    sep = summary["min_nonmate_separation_m"]
    sep_text = f", closest non-mates {sep:.2f} m" if sep is not None else ""
    if outcome is Outcome.LINKED and summary["linked"]:
        print(f"linked: {n} vehicles in {len(summary['phases'])} phase(s), "
              f"{summary['total_time_s']:.1f} s simulated in {wall_time_s:.1f} s wall"
              f"{sep_text}, {summary['collisions']} collision(s)")
        print(f"run directory: {out} ({', '.join(files)}{drawn})", flush=True)
        return EXIT_OK
    reasons = "; ".join(summary.get("reasons") or []) or summary.get("error") or summary[
        "abort_reason"] or "not linked"
    if outcome is Outcome.PARTIAL:
        print(f"{PROG}: PARTIAL, not linked: {reasons} ({len(summary['phases'])} phase(s), "
              f"{summary['collisions']} collision(s); run directory: {out})", file=sys.stderr,
              flush=True)
        return EXIT_STATUS[Outcome.PARTIAL]
    print(f"{PROG}: mission not linked: {reasons} (run directory: {out})", file=sys.stderr,
          flush=True)
    return EXIT_FAILED


def cmd_report(args: argparse.Namespace) -> int:
    try:
        run = load_run_dir(args.run_dir)
        figures = _draw(run)
    except RunDirError as exc:
        raise UserError(str(exc)) from None
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(f"{args.run_dir}: the recorded data is incomplete ({exc!r})") from None
    notes = list(run.notes)
    if run.summary.get("state") == "in_progress":
        notes.insert(0, "the run did not finish (summary state in_progress, the station "
                     "stopped mid-run?)")
    if not figures:
        notes.append("no phase was flown, nothing to draw" if not run.summary["phases"]
                     else "no guidance tick was recorded, nothing to draw")
    if notes:
        print(f"{args.run_dir}: {'; '.join(notes)}")
    for path in figures:
        print(path)
    return EXIT_OK


def guarded(prog: str, action: Callable[[], int]) -> int:
    """Run a command: a user error is one line and status 2, Ctrl-C status 130, anything
    unexpected one line and status 1; the traceback only with LINK_DEBUG=1."""
    try:
        return action()
    except UserError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:
        if os.environ.get("LINK_DEBUG") == "1":
            raise
        print(f"{prog}: internal error: {type(exc).__name__}: {exc} "
              "(set LINK_DEBUG=1 for the traceback)", file=sys.stderr)
        return EXIT_FAILED


def check_run_options(args: argparse.Namespace) -> str | None:
    """What is wrong across the options of run, serve and link-demo (one line), or None:
    MQTT options without --mqtt, more vehicles than the networks have sysids."""
    if args.mqtt is None:
        for flag in ("--mqtt-rate-hz", "--mqtt-password-file", "--mqtt-ca"):
            if getattr(args, flag[2:].replace("-", "_")) is not None:
                return f"{flag} needs --mqtt URL"
    networks = len(getattr(args, "connect", None) or [DEFAULT_CONNECT])
    most = MAX_SYSIDS_PER_NETWORK * networks
    if args.count is not None and args.count > most:
        these = "one network" if networks == 1 else f"{networks} networks"
        return (f"--count {args.count} is more than the {most} vehicles {these} can address "
                f"(MAVLink sysids 1-{MAX_SYSIDS_PER_NETWORK}): give one --connect URL per "
                "network")
    return None


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    problem = check_run_options(args) if args.command in ("run", "serve") else None
    if problem:
        parser.error(problem)
    handlers = {"simulate": cmd_simulate, "report": cmd_report, "run": cmd_run,
                "serve": cmd_serve}
    return guarded(PROG, lambda: handlers[args.command](args))


if __name__ == "__main__":
    sys.exit(main())
