"""`link-gcs run` and `link-gcs serve`: the mission over MAVLink (gcs.station.runner) with
real or simulated vehicles, optionally with an MQTT edge (`--mqtt URL`); `serve` waits, ready,
for a start command from the broker. The run directory is recorded as the mission flies
(gcs.report.recorder) and finished by gcs.cli_outdir. `link-demo` (gcs.demo) flies with
`run_config_from` and `fly_over_mavlink` too.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.cli_base import EXIT_FAILED, EXIT_INTERRUPTED, PROG, UserError, say, warn
from gcs.cli_options import DEFAULT_CONNECT, guidance_from
from gcs.cli_outdir import check_out, claim_out, default_out, report_outcome, write_outputs
from gcs.mavlink.forward import parse_forward_url
from gcs.mavlink.transport import EndpointError
from gcs.mavlink.urls import Endpoint, UrlError, parse_url
from gcs.mqtt.bridge import MqttEdge, MqttRefusedError
from gcs.mqtt.config import DEFAULT_RATE_HZ, MqttConfigError
from gcs.mqtt.config import config_from_options as mqtt_config_from_options
from gcs.report.console import progress_printer
from gcs.report.recorder import RunRecorder, in_progress_summary, recording_edge
from gcs.report.rundir import RunDirError, build_failed_summary
from gcs.station.runner import Edge, FailsafePolicy, RunConfig, run_mission
from linkwire.signing import load_signing_key


def run_config_from(args: argparse.Namespace, endpoints: list[Endpoint], speed: float,
                    out: Path, *, wait_for_start: bool = False) -> RunConfig:
    """The mission's configuration from the options (the signing key read, the MQTT options
    checked); every problem is a UserError, before anything binds."""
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
            guidance=guidance_from(args), preflight_timeout_s=args.preflight_timeout_s,
            phase_timeout_s=args.phase_timeout_s, lost_timeout_s=args.lost_timeout_s,
            wait_for_start=wait_for_start, on_failsafe=FailsafePolicy(args.on_failsafe),
            rejoin=not args.no_rejoin, fleet_silence_abort_wall_s=args.fleet_silence_timeout_s,
            forward=tuple(forward_endpoints_from(args)), forward_commands=args.forward_commands,
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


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
    return MqttEdge(cfg, say=(lambda _t: None) if args.quiet else say, warn=warn)


def fly_over_mavlink(cfg: RunConfig, args: argparse.Namespace,
                     extra_edges: Sequence[Edge] = ()) -> int:
    """Run the mission, recording the run directory as it flies (gcs.report.recorder), write
    the final summary, print the outcome; the exit status."""
    wall0 = time.perf_counter()
    mqtt = mqtt_edge_from(args)
    recorder = RunRecorder(cfg.out_dir, warn=warn)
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
        recorder.close()


def _fly_and_record(cfg: RunConfig, args: argparse.Namespace, *, extra_edges: Sequence[Edge],
                    mqtt: MqttEdge | None, recorder: RunRecorder, start_meta: dict[str, Any],
                    wall0: float) -> int:
    if not args.quiet:
        verb = getattr(args, "command", None) or "run"
        print(f"{PROG} {verb}: waiting for {cfg.count} vehicles on "
              f"{', '.join(map(str, cfg.endpoints))}", flush=True)
    edges: list[Edge] = [recording_edge(recorder, warn=warn), *extra_edges,
                         *([mqtt] if mqtt else [])]
    try:
        result = asyncio.run(run_mission(cfg, progress_printer(args.quiet, say),
                                         None if args.quiet else say, edges=edges))
    except (EndpointError, MqttRefusedError) as exc:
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
        recorder.extend_events(result.events)
        recorder.close()
        failed = build_failed_summary(vehicles, result.events, error,
                                      {**meta, "incomplete": recorder.incomplete,
                                       "recording_errors": dict(recorder.failures)})
        with contextlib.suppress(RunDirError):  # the recorder warned and keeps it
            recorder.summary(failed)
        if recorder.failures:
            print(f"recording incomplete in {cfg.out_dir}: {', '.join(recorder.incomplete)}",
                  flush=True)
        elif not args.quiet:
            print(f"run directory: {cfg.out_dir} (summary.json, events.jsonl, "
                  "telemetry.tlog)", flush=True)
        print(f"{PROG}: {error}", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED if result.interrupted else EXIT_FAILED
    summary = write_outputs(cfg.out_dir, result.controller, result.events, result.samples,
                            result.total_time_s, meta=meta, figures=not args.no_figures,
                            recorder=recorder)
    status = report_outcome(summary, cfg.out_dir, wall)
    return EXIT_INTERRUPTED if result.interrupted else status


def endpoints_from(args: argparse.Namespace) -> list[Endpoint]:
    """One endpoint per --connect URL (DEFAULT_CONNECT without any); a bad URL is a
    UserError."""
    try:
        return [parse_url(u) for u in (args.connect or [DEFAULT_CONNECT])]
    except UrlError as exc:
        raise UserError(str(exc)) from None


def forward_endpoints_from(args: argparse.Namespace) -> list[Endpoint]:
    """One endpoint per --forward URL (none without); a bad URL is a UserError."""
    try:
        return [parse_forward_url(u) for u in (getattr(args, "forward", None) or [])]
    except UrlError as exc:
        raise UserError(f"--forward: {exc}") from None


def cmd_run(args: argparse.Namespace) -> int:
    """`run`: check the options and --out, then fly."""
    endpoints = endpoints_from(args)
    out = args.out or default_out("run")
    old_files = check_out(out, args.overwrite)
    cfg = run_config_from(args, endpoints, args.speed, out)
    claim_out(out, old_files)
    return fly_over_mavlink(cfg, args)


def cmd_serve(args: argparse.Namespace) -> int:
    """`run` that waits, ready, for a start command over MQTT (`--mqtt` is required)."""
    if args.mqtt is None:
        raise UserError("serve needs --mqtt URL: the start command comes from the broker")
    endpoints = endpoints_from(args)
    out = args.out or default_out("serve")
    old_files = check_out(out, args.overwrite)
    cfg = run_config_from(args, endpoints, args.speed, out, wait_for_start=True)
    claim_out(out, old_files)
    return fly_over_mavlink(cfg, args)
