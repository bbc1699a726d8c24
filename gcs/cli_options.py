"""The command line of `link-gcs` as argparse sees it: the number options (their ranges,
each shown in --help and refused in one line outside it, are gcs/option_ranges.py's), the
options of `simulate`, `run`, `serve` and `test` (`add_run_options` also builds most of
`link-demo`'s), `build_parser`, and the checks across options that argparse cannot make
(`check_run_options`). Nothing here opens a file or socket.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs.cli_base import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE, PROG, UserError
from gcs.cli_config import add_config_options
from gcs.guidance import GuidanceParams
from gcs.mission.verdict import EXIT_STATUS, RunOutcome
from gcs.mqtt.config import DEFAULT_RATE_HZ, ENV_PASSWORD, ENV_USERNAME
from gcs.option_ranges import (
    ALTITUDE_M,
    APPROACH_FLOOR_M_S,
    DELTA_M,
    K_GAIN,
    MAX_SPEED_M_S,
    MAX_SYSIDS_PER_NETWORK,
    MQTT_RATE_HZ,
    POSITION_SIGMA_M,
    PROXIMITY_SIGMAS,
    RATE_HZ,
    RUN_COUNT,
    SEED,
    SIM_COUNT,
    SPEED,
    SWEEP_M_S,
    TIMEOUT_S,
    WEIGHTS,
)
from gcs.sim.positions import MAX_SQUARE_COUNT
from gcs.station.policy import FailsafePolicy
from linkwire.argtypes import (
    OneLineParser,
    add_version_option,
    exit_status_epilog,
    range_help,
)

DEFAULT_CONNECT = "udpin://0.0.0.0:14550"
#: What the exit status of a mission (simulate, run, serve, link-demo) means: the verdict's
#: (gcs.mission.verdict), a bad input's and an interruption's (gcs.cli_base).
MISSION_EXIT_MEANINGS = {**{EXIT_STATUS[outcome]: outcome.value for outcome in RunOutcome},
                         EXIT_USAGE: "bad input (usage)", EXIT_INTERRUPTED: "interrupted"}
#: ... of `test` (linktest.cli_test) and of `report`.
TEST_EXIT_MEANINGS = {EXIT_OK: "all passed", EXIT_FAILED: "an expectation missed",
                      EXIT_USAGE: "a bad file or option (nothing flies)",
                      EXIT_INTERRUPTED: "interrupted"}
REPORT_EXIT_MEANINGS = {EXIT_OK: "drawn", EXIT_USAGE: "bad input (not a readable run directory)",
                        EXIT_INTERRUPTED: "interrupted"}


def _add_guidance_options(
    p: argparse.ArgumentParser, max_speed_default: float | None = None
) -> argparse._ArgumentGroup:
    """The guidance options; returns the group of the estimate options (for --link-on)."""
    d = GuidanceParams()
    g = p.add_argument_group("guidance (paper Table 1 defaults)")
    for flag, name, what in (("--wa", "Wa", "attraction weight W_a"),
                             ("--wr", "Wr", "repulsion weight W_r"),
                             ("--wf", "Wf", "flock-centring weight W_f")):
        weight = WEIGHTS[name]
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
    e = p.add_argument_group("linking on estimated positions (docs/estimators.md; off by "
                             "default: the paper's law)")
    e.add_argument("--approach-floor-m-s", type=APPROACH_FLOOR_M_S, default=None,
                   help=range_help("command at least this speed to an agent farther than delta "
                                   "from its mate", APPROACH_FLOOR_M_S, "off"))
    e.add_argument("--delta-from-noise", type=POSITION_SIGMA_M, default=None, metavar="SIGMA_M",
                   help=range_help("each vehicle's position-estimate error, 1-sigma per axis: "
                                   "a pair is declared close at max(delta, "
                                   "--proximity-sigmas x sqrt(2) x SIGMA_M)", POSITION_SIGMA_M,
                                   "off"))
    e.add_argument("--proximity-sigmas", type=PROXIMITY_SIGMAS, default=None,
                   help=range_help("sigmas of the pair's relative error for --delta-from-noise",
                                   PROXIMITY_SIGMAS, 2))
    return e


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
    f = p.add_argument_group("a second ground station (docs/ground-station.md)")
    f.add_argument("--forward", action="append", metavar="URL", default=None,
                   help="send every vehicle's telemetry on to another ground station, "
                   "repeatable: udpout://HOST:PORT (QGC listening there, say "
                   "udpout://127.0.0.1:14551) or udpin://HOST:PORT (answer whoever speaks)")
    f.add_argument("--forward-commands", action="store_true",
                   help="also send what that ground station sends on to the vehicles "
                   "(default: telemetry only, its commands are dropped and counted)")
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
    e = _add_guidance_options(p, max_speed_default=5.0)
    e.add_argument("--link-on", choices=["distance", "latch"], default="distance",
                   help="what declares a pair linked: distance (default, the paper: within "
                   "delta) or latch (within delta, or --delta-from-noise's distance, the "
                   "pair's latch is armed; the pair links when the latch reports its capture, "
                   "made on the true distance; vehicles without a latch link by distance)")
    e.add_argument("--sweep-m-s", type=SWEEP_M_S, default=None,
                   help=range_help("with --link-on latch: a pair whose latch is armed flies "
                                   "its relative position along a spiral (0.15 m between "
                                   "turns, out to --delta-from-noise's distance or 1 m) at "
                                   "this relative speed until the latch catches", SWEEP_M_S,
                                   "off"))
    add_config_options(p)


def guidance_from(args: argparse.Namespace) -> GuidanceParams:
    """The guidance parameters of the options; a bad combination is a UserError."""
    if args.proximity_sigmas is not None and args.delta_from_noise is None:
        raise UserError("--proximity-sigmas needs --delta-from-noise SIGMA_M")
    try:
        return GuidanceParams(
            Wa=args.wa, Wr=args.wr, Wf=args.wf, K=args.k_gain, delta=args.delta_m,
            speed_limit_m_s=args.max_speed_m_s,
            approach_floor_m_s=args.approach_floor_m_s, position_sigma_m=args.delta_from_noise,
            proximity_sigmas=2.0 if args.proximity_sigmas is None else args.proximity_sigmas,
            link_on=getattr(args, "link_on", "distance"),
            sweep_m_s=getattr(args, "sweep_m_s", None),
        )
    except ValueError as exc:
        raise UserError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    mission_epilog = exit_status_epilog(MISSION_EXIT_MEANINGS)
    parser = OneLineParser(
        prog=PROG, description="Link! fleet ground station: potential-field in-flight linking.",
        epilog=f"{exit_status_epilog(MISSION_EXIT_MEANINGS, 'simulate, run, serve')}; "
        f"{exit_status_epilog(TEST_EXIT_MEANINGS, 'test')}; "
        f"{exit_status_epilog(REPORT_EXIT_MEANINGS, 'report')}",
    )
    add_version_option(parser, PROG)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                parser_class=OneLineParser)

    sim = sub.add_parser(
        "simulate",
        help="fly the linking mission in process (the paper's Section IV experiment)",
        description="Fly the whole linking mission on the in-process backend: every vehicle "
        "runs the paper's vehicle model, the guidance runs at --rate. Writes a run directory.",
        epilog=mission_epilog,
    )
    add_version_option(sim, PROG)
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
        epilog=mission_epilog,
    )
    add_version_option(run, PROG)
    add_run_options(run)

    serve = sub.add_parser(
        "serve",
        help="connect to the vehicles, then wait for a start command over MQTT and fly",
        description="As `run`, with --mqtt required: connect, discover and check the vehicles, "
        "publish the status `ready` and wait for a `start` command on PREFIX/commands "
        "(docs/mqtt.md); then fly the linking mission and write the run directory.",
        epilog=mission_epilog,
    )
    add_version_option(serve, PROG)
    add_run_options(serve)

    test = sub.add_parser(
        "test",
        help="fly scenario files (NAME.scenario.toml) and check their expectations",
        description="Read and check every scenario file (docs/scenario-files.md), then fly "
        "each on link-sim in process, on the virtual clock unless --link-speed is given "
        "(or on the vehicles at --connect URL, in real time), "
        "and print one line per file: PASS, FAIL and the expectations it missed, or SKIP. "
        "Exit 0 when all pass, 1 when one misses an expectation, 2 when a file is bad "
        "(then nothing flies).",
        epilog=exit_status_epilog(TEST_EXIT_MEANINGS),
    )
    add_version_option(test, PROG)
    test.add_argument("files", type=Path, nargs="+", metavar="FILE",
                      help="scenario files (TOML), or directories: the *.scenario.toml "
                      "files under them")
    for flag, what in (("--link-speed", "fly on the wall clock at this many times real time"),
                       ("--speed", "the same as --link-speed")):
        test.add_argument(flag, dest="speed", type=SPEED, default=None,
                          help=range_help(what, SPEED, "the virtual clock: as fast as the "
                                          "CPU, deterministic"))
    # one flag each, as --link-speed and --speed: argparse then names the one given
    for flag, what in (("--connect", "fly the vehicles at this URL instead of link-sim (real "
                        "PX4 or ArduPilot SITL, or vehicles), in real time; repeatable, as "
                        "run's --connect; scenarios with faults are skipped"),
                       ("--link-connect", "the same as --connect")):
        test.add_argument(flag, dest="connect", action="append", default=None, metavar="URL",
                          help=what)
    for flag, what in (("--count", "vehicles to fly with --connect"),
                       ("--link-count", "the same as --count")):
        test.add_argument(flag, dest="count", type=RUN_COUNT, default=None,
                          help=range_help(what, RUN_COUNT, "each scenario's fleet count"))
    test.add_argument("--out", type=Path, default=None, metavar="DIR",
                      help="where the run directories go, one per scenario (default "
                      "runs/test-*)")
    test.add_argument("--quiet", action="store_true",
                      help="print only the scenarios that failed")

    rep = sub.add_parser("report", help="redraw the figures of a run directory",
                         epilog=exit_status_epilog(REPORT_EXIT_MEANINGS))
    add_version_option(rep, PROG)
    rep.add_argument("run_dir", type=Path, help="a run directory written by simulate or run")
    rep.add_argument("--split-tlog", action="store_true",
                     help="also write one tlog per vehicle (telemetry.sysid-N.tlog) from the "
                     "run's telemetry.tlog: its frames and the station's frames addressed to "
                     "it (docs/run-directory.md)")
    return parser


def check_run_options(args: argparse.Namespace) -> str | None:
    """What is wrong across the options of run, serve and link-demo (one line), or None:
    MQTT options without --mqtt, more vehicles than the networks have sysids."""
    if getattr(args, "forward_commands", False) and not args.forward:
        return "--forward-commands needs --forward URL"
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
