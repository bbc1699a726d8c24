"""A scripted test's mistake is refused under `python -O` too (the checks are no `assert`s):
a real interpreter run with optimisation on (the in-process mistakes are
tests/unit/linktest/test_mission_mistakes.py)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration


def test_run_to_end_on_a_mission_never_entered_is_refused_under_python_dash_o(
        tmp_path: Path) -> None:
    script = ("import linktest, pathlib\n"
              "m = linktest.Mission(linktest.SimFleet(count=2), out_dir=pathlib.Path('run'))\n"
              "try:\n    linktest.run(m.run_to_end())\n"
              "except linktest.NotEnteredError as exc:\n    print(exc)\n")
    proc = subprocess.run([sys.executable, "-O", "-c", script], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("mission.run_to_end(): the Mission is not entered"), proc.stdout
