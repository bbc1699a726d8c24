"""scripts/fly-real-sitl.sh against the user's own real SITL builds (docs/real-sitl.md).

The flights run only when an environment variable names a build, so CI never needs SITL:

    LINK_PX4_SITL_BUILD=/path/to/PX4-Autopilot/build/px4_sitl_default \\
    LINK_ARDUCOPTER_SITL_BUILD=/path/to/ardupilot \\
    .venv/bin/pytest tests/integration/test_real_sitl.py

PX4 instances get a private /tmp each, so their working directories are kept out of /tmp:
under LINK_SITL_WORK_DIR (default ~/.cache/link-real-sitl). The bad-argument checks need no
SITL and always run.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "fly-real-sitl.sh"
LINK_GCS = Path(__file__).resolve().parents[2] / ".venv" / "bin" / "link-gcs"


def run_script(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(SCRIPT), *args], capture_output=True, text=True,
                          timeout=timeout, check=False, stdin=subprocess.DEVNULL)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ([], "--autopilot"),
        (["--autopilot", "betaflight", "--build", "."], "px4 or ardupilot"),
        (["--autopilot", "px4"], "--build"),
        (["--autopilot", "px4", "--build", "/nonexistent"], "not a directory"),
        (["--autopilot", "ardupilot", "--build", "."], "no ArduCopter SITL binary"),
        (["--autopilot", "px4", "--build", "."], "no PX4 SITL build"),
        (["--autopilot", "px4", "--build", ".", "--count", "0"], "--count"),
        (["--autopilot", "px4", "--build", ".", "--count", "11"], "1 to 10"),
        (["--autopilot", "px4", "--build", ".", "--speed", "fast"], "--speed"),
        (["--autopilot", "px4", "--build", ".", "--home", "95,0"], "--home"),
        (["--autopilot", "px4", "--build", ".", "--param", "COM_RC_IN_MODE"], "--param"),
        (["--count"], "needs a value"),
        (["--fly"], "unknown argument"),
    ],
)
def test_bad_arguments_give_one_line_and_status_2(args: list[str], needle: str) -> None:
    r = run_script(*args, timeout=30)
    assert r.returncode == 2, r.stderr
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("fly-real-sitl.sh: error: ")
    assert needle in lines[0]


def test_help_says_how() -> None:
    r = run_script("--help", timeout=30)
    assert r.returncode == 0
    for word in ("--autopilot px4|ardupilot", "--build", "--count", "--speed", "--no-netns",
                 "unshare", "summary.json", "Exit status"):
        assert word in r.stdout


# PX4 SIH's estimate wanders by tens of cm near a mate, so its phases take 100-280 s
# (docs/real-sitl.md): the phase timeout is raised for it.
FLIGHTS = [
    pytest.param("px4", "LINK_PX4_SITL_BUILD", 2, "1", id="px4-2"),
    pytest.param("px4", "LINK_PX4_SITL_BUILD", 4, "1", id="px4-4"),
    pytest.param("ardupilot", "LINK_ARDUCOPTER_SITL_BUILD", 2, "4", id="ardupilot-2"),
    pytest.param("ardupilot", "LINK_ARDUCOPTER_SITL_BUILD", 4, "4", id="ardupilot-4"),
]
PHASE_TIMEOUT_S = {"px4": "900", "ardupilot": "300"}


@pytest.mark.timeout(2400)
@pytest.mark.parametrize(("autopilot", "env", "count", "speed"), FLIGHTS)
def test_real_sitl_fleet_links(autopilot: str, env: str, count: int, speed: str,
                               tmp_path: Path) -> None:
    build = os.environ.get(env)
    if not build:
        pytest.skip(f"set {env} to your {autopilot} SITL build to fly it (docs/real-sitl.md)")
    if not LINK_GCS.exists():
        pytest.skip("no .venv/bin/link-gcs: run make test first")
    work_root = Path(os.environ.get("LINK_SITL_WORK_DIR",
                                    Path.home() / ".cache" / "link-real-sitl"))
    work = work_root / f"{autopilot}-{count}-{tmp_path.name}"
    out = tmp_path / "run"
    r = run_script("--autopilot", autopilot, "--build", build, "--count", str(count),
                   "--speed", speed, "--out", str(out), "--work", str(work),
                   "--", "--phase-timeout-s", PHASE_TIMEOUT_S[autopilot], "--quiet",
                   timeout=2300)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["linked"] is True
    assert summary["outcome"] == "linked"
    assert len(summary["phases"]) == summary["phases_expected"]
    assert sorted(summary["final_ensemble"]) == list(range(1, count + 1))
    assert summary["collisions"] == 0
    assert "outcome=linked linked=true" in r.stdout
    assert "stopped" in r.stdout
    for i in range(count):
        assert (work / str(i) / "console.log").exists()
    pids = [int(p) for p in re.findall(r"pid (\d+)\)", r.stdout)]
    assert len(pids) == count
    for pid in pids:  # every instance was stopped
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
