"""`link-gcs simulate` and `link-gcs report` as a user runs them: real subprocesses.

Bad input must end in one line on stderr, a non-zero exit and no traceback.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.guidance import select_mates
from gcs.report.figures import FIGURES

pytestmark = pytest.mark.integration

LINK_GCS = [sys.executable, "-m", "gcs.cli"]


def link_gcs(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*LINK_GCS, *args], capture_output=True, text=True, timeout=120, cwd=cwd, check=False
    )


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0]


def test_simulate_writes_the_run_directory_and_report_redraws_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = link_gcs("simulate", "--count", "4", "--seed", "2", "--out", str(out))
    assert proc.returncode == 0, proc.stderr
    assert "phase 1/2: 4 agents, 2 pair(s)" in proc.stdout
    assert "linked: 4 vehicles in 2 phase(s)" in proc.stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is True
    assert summary["vehicles"] == [1, 2, 3, 4]
    assert [p["index"] for p in summary["phases"]] == [1, 2]
    assert all(p["duration_s"] > 0 for p in summary["phases"])
    for key in ("total_time_s", "min_nonmate_separation_m", "collisions"):
        assert key in summary
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    assert events[0]["event"] == "mission_started" and events[-1]["event"] == "mission_completed"
    for name in FIGURES:
        assert (out / name).stat().st_size > 10_000
        (out / name).unlink()
    proc = link_gcs("report", str(out))
    assert proc.returncode == 0, proc.stderr
    assert all((out / name).exists() for name in FIGURES)


def test_positions_file_sets_the_start_and_phase_one_pairs(tmp_path: Path) -> None:
    positions = [[0.0, 0.0], [30.0, 4.0], [2.0, 9.0], [25.0, 25.0], [5.0, 30.0]]
    path = tmp_path / "pos.json"
    path.write_text(json.dumps(positions))
    out = tmp_path / "run"
    proc = link_gcs("simulate", "--positions", str(path), "--out", str(out), "--no-figures")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["start_positions_ne_m"] == positions
    mates = select_mates(np.array(positions))
    expected = [[[i + 1], [int(j) + 1]] for i, j in enumerate(mates) if j > i]
    assert summary["phases"][0]["pairs"] == expected
    assert summary["phases"][0]["unmated"] == [[int(np.flatnonzero(mates == -1)[0]) + 1]]


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("[[0, 0], [1, 2", "is not valid JSON"),
        ('{"a": 1}', "non-empty JSON array"),
        ("[]", "non-empty JSON array"),
        ("[[0, 0], [1]]", "entry 1 (vehicle 2) must be [north_m, east_m]"),
        ('[[0, 0], ["a", 2]]', "must be [north_m, east_m]"),
        ("[[0, 0], [1e308, 0]]", "absurd position"),
        ("[[0, 0], [5, 5], [5, 5]]", "vehicles 2 and 3 start 0.00 m apart"),
    ],
)
def test_bad_positions_file_is_one_line(tmp_path: Path, content: str, needle: str) -> None:
    path = tmp_path / "pos.json"
    path.write_text(content)
    assert_one_line_error(link_gcs("simulate", "--positions", str(path)), needle, str(path))


def test_missing_positions_file(tmp_path: Path) -> None:
    missing = tmp_path / "nope.json"
    assert_one_line_error(link_gcs("simulate", "--positions", str(missing)), "not found")


def test_count_mismatch_with_positions(tmp_path: Path) -> None:
    path = tmp_path / "pos.json"
    path.write_text("[[0, 0], [10, 0]]")
    assert_one_line_error(
        link_gcs("simulate", "--positions", str(path), "--count", "3"), "does not match"
    )


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--count", "0"], "must be at least 1"),
        (["--count", "-4"], "must be at least 1"),
        (["--count", "many"], "expected a whole number"),
        (["--wr", "-500"], "Wr must not be negative"),
        (["--k-gain", "-0.1"], "K must not be negative"),
        (["--delta-m", "0"], "delta must be positive"),
        (["--wa", "nan"], "finite number"),
        (["--rate", "7"], "must divide the physics rate"),
    ],
)
def test_bad_arguments_are_one_line(args: list[str], needle: str) -> None:
    proc = link_gcs("simulate", *args)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert needle in proc.stderr.strip().splitlines()[-1]


def test_report_of_a_missing_or_broken_directory(tmp_path: Path) -> None:
    assert_one_line_error(link_gcs("report", str(tmp_path / "none")), "not found")
    (tmp_path / "summary.json").write_text("{broken")
    assert_one_line_error(link_gcs("report", str(tmp_path)), "not valid JSON")
