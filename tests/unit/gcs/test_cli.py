"""The split command line: `gcs.cli:main` (the console script) still dispatches every
subcommand, and the names link-demo, the tests and the benchmarks import from gcs.cli are
still there (re-exported from the modules that hold them)."""

from __future__ import annotations

import importlib
import tomllib
from pathlib import Path

import pytest

import gcs.cli

ROOT = Path(__file__).resolve().parents[3]
MODULES = ["gcs.cli", "gcs.cli_base", "gcs.cli_options", "gcs.cli_outdir", "gcs.cli_run",
           "gcs.cli_simulate"]
#: What gcs/demo.py, tests/ and benchmarks/ use from gcs.cli.
USED = ["main", "build_parser", "check_run_options", "guarded", "UserError", "EXIT_OK",
        "EXIT_USAGE", "MAX_SYSIDS_PER_NETWORK", "SEED", "SPEED", "PERCENT", "add_run_options",
        "default_out", "check_out", "claim_out", "run_config_from", "fly_over_mavlink"]


def test_the_console_script_points_at_gcs_cli_main() -> None:
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["link-gcs"] == "gcs.cli:main"
    assert callable(gcs.cli.main)


@pytest.mark.parametrize("name", USED)
def test_gcs_cli_keeps_the_names_its_importers_use(name: str) -> None:
    assert hasattr(gcs.cli, name) and name in gcs.cli.__all__


@pytest.mark.parametrize("module", MODULES)
def test_every_cli_module_says_what_it_is_for(module: str) -> None:
    mod = importlib.import_module(module)
    assert mod.__doc__ and len(mod.__doc__.split()) >= 10


def test_every_subcommand_is_dispatched(capsys: pytest.CaptureFixture[str]) -> None:
    for command in ("simulate", "run", "serve", "report", "test"):
        with pytest.raises(SystemExit) as done:
            gcs.cli.main([command, "--help"])
        assert done.value.code == 0
        assert f"link-gcs {command}" in capsys.readouterr().out
