"""The console scripts themselves, as installed: bad input to a real `link-gcs` and `link-sim`
process ends in one line on stderr, status 2 (the in-process runs of every refusal are
tests/unit/gcs/test_cli_bad_input.py)."""

from __future__ import annotations

import subprocess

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
