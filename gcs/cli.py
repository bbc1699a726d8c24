"""`link-gcs`: the ground station's command line (the console script's `main`).

Subcommands:
- `simulate`: the paper's experiment in process (no network), writing a run directory;
- `run`: the mission over MAVLink with real or simulated vehicles (gcs.station), optionally
  publishing to an MQTT broker and taking operator commands from it (`--mqtt URL`);
- `serve`: as `run`, but once the vehicles are ready it waits for a start command over MQTT;
- `report DIR`: redraw a run directory's figures from its recorded data;
- `test FILE...`: fly scenario files and check their expectations (linktest.cli_test,
  imported only when the command runs; docs/scenario-files.md).

Every user error ends in one line on stderr and exit status 2; an interrupted run exits 130.
No traceback reaches the user unless LINK_DEBUG=1 is set.

The command line is split by what each part is for; this module dispatches and re-exports
their public names (gcs.demo and the tests import them from here):
- gcs.cli_base: the program name, exit statuses, UserError, `guarded`;
- gcs.cli_options: the options and their ranges, `build_parser`, `check_run_options`;
- gcs.cli_config: the configuration file of run and serve (`--config`, `--print-config`);
- gcs.cli_outdir: the run directory (default, refusal, clearing, final writing) and the
  outcome's last lines;
- gcs.cli_run: `run` and `serve` (and the mission flying that link-demo shares);
- gcs.cli_simulate: `simulate` and `report`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from gcs.cli_base import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    PROG,
    UserError,
    guarded,
)
from gcs.cli_config import config_parsers, config_toml, parse_with_config
from gcs.cli_options import (
    DEFAULT_CONNECT,
    add_run_options,
    build_parser,
    check_run_options,
)
from gcs.cli_outdir import check_out, claim_out, default_out, report_outcome, write_outputs
from gcs.cli_run import (
    cmd_run,
    cmd_serve,
    fly_over_mavlink,
    mqtt_edge_from,
    run_config_from,
)
from gcs.cli_simulate import cmd_report, cmd_simulate
from gcs.option_ranges import (
    ALTITUDE_M,
    DELTA_M,
    K_GAIN,
    MAX_SPEED_M_S,
    MAX_SYSIDS_PER_NETWORK,
    MQTT_RATE_HZ,
    PERCENT,
    RATE_HZ,
    RUN_COUNT,
    SEED,
    SIM_COUNT,
    SPEED,
    TIMEOUT_S,
)

__all__ = [
    "ALTITUDE_M",
    "DEFAULT_CONNECT",
    "DELTA_M",
    "EXIT_FAILED",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "K_GAIN",
    "MAX_SPEED_M_S",
    "MAX_SYSIDS_PER_NETWORK",
    "MQTT_RATE_HZ",
    "PERCENT",
    "PROG",
    "RATE_HZ",
    "RUN_COUNT",
    "SEED",
    "SIM_COUNT",
    "SPEED",
    "TIMEOUT_S",
    "UserError",
    "add_run_options",
    "build_parser",
    "check_out",
    "check_run_options",
    "claim_out",
    "cmd_report",
    "cmd_run",
    "cmd_serve",
    "cmd_simulate",
    "default_out",
    "fly_over_mavlink",
    "guarded",
    "main",
    "mqtt_edge_from",
    "report_outcome",
    "run_config_from",
    "write_outputs",
]


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    with_config = config_parsers(parser)
    args = parse_with_config(parser, argv, with_config)
    problem = check_run_options(args) if args.command in ("run", "serve") else None
    if problem:
        parser.error(problem)
    if getattr(args, "print_config", False):
        sys.stdout.write(config_toml(with_config[args.command], args))
        return EXIT_OK
    handlers = {"simulate": cmd_simulate, "report": cmd_report, "run": cmd_run,
                "serve": cmd_serve, "test": cmd_test}
    return guarded(PROG, lambda: handlers[args.command](args))


def cmd_test(args: argparse.Namespace) -> int:
    """`link-gcs test`: linktest's scenario runner (imported here, not at gcs's import)."""
    # Imported here on purpose: gcs does not import linktest until this command runs.
    from linktest.cli_test import cmd_test as body  # noqa: PLC0415

    return body(args)


if __name__ == "__main__":
    sys.exit(main())
