"""The console scripts themselves, as installed: bad input to a real `link-gcs` and `link-sim`
process ends in one line on stderr, status 2 (the in-process runs of every refusal are
tests/unit/gcs/test_cli_bad_input.py); `--version` of each prints the installed version, and
`--print-config`'s output read back by `--config` prints the same file (the in-process tests
are tests/unit/gcs/test_cli_config.py and test_cli_help.py)."""

from __future__ import annotations

import importlib.metadata
import subprocess
from pathlib import Path

import pytest

from tests.integration.sim_fixtures import console_script
from tests.unit.gcs.test_cli_bad_input import assert_one_line

pytestmark = pytest.mark.integration


@pytest.mark.parametrize(
    ("script", "module", "argv", "needle"),
    [
        ("link-gcs", "gcs.cli", ["simulate", "--count", "0"], "argument --count"),
        ("link-sim", "vehicle_sim.cli", ["fleet", "--count", "2", "--duration", "-1"],
         "argument --duration"),
    ],
)
def test_console_scripts(script: str, module: str, argv: list[str], needle: str) -> None:
    proc = subprocess.run([*console_script(script, module), *argv], capture_output=True,
                          text=True, timeout=60, check=False)
    assert proc.stdout == ""
    assert_one_line(proc.returncode, proc.stderr, needle, f"(see {script} --help)")


@pytest.mark.parametrize(
    ("script", "module", "argv"),
    [("link-gcs", "gcs.cli", []), ("link-gcs", "gcs.cli", ["run"]),
     ("link-sim", "vehicle_sim.cli", []), ("link-sim", "vehicle_sim.cli", ["fleet"]),
     ("link-demo", "gcs.demo", [])],
)
def test_version(script: str, module: str, argv: list[str]) -> None:
    proc = subprocess.run([*console_script(script, module), *argv, "--version"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert (proc.returncode, proc.stderr) == (0, "")
    assert proc.stdout == f"{script} {importlib.metadata.version('link-fleet')}\n"


def test_print_config_round_trips_through_the_console_script(tmp_path: Path) -> None:
    gcs = console_script("link-gcs", "gcs.cli")
    first = subprocess.run([*gcs, "run", "--count", "3", "--connect", "udpin://0.0.0.0:14551",
                            "--land", "--rate", "12.5", "--print-config"],
                           capture_output=True, text=True, timeout=60, check=False)
    assert (first.returncode, first.stderr) == (0, "")
    cfg = tmp_path / "mission.toml"
    cfg.write_text(first.stdout, encoding="utf-8")
    again = subprocess.run([*gcs, "run", "--config", str(cfg), "--print-config"],
                           capture_output=True, text=True, timeout=60, check=False)
    assert (again.returncode, again.stdout) == (0, first.stdout)


def test_a_bad_config_file_is_one_line(tmp_path: Path) -> None:
    cfg = tmp_path / "mission.toml"
    cfg.write_text("count = 4\nrat = 10\n", encoding="utf-8")
    proc = subprocess.run([*console_script("link-gcs", "gcs.cli"), "run", "--config",
                           str(cfg)], capture_output=True, text=True, timeout=60, check=False)
    assert proc.stdout == ""
    assert_one_line(proc.returncode, proc.stderr, "unknown key 'rat' (did you mean 'rate'?)",
                    "(see link-gcs --help)")
