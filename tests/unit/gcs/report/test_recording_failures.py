"""Recording never stops the flying: real OS errors, not mocks.

A full disk is /dev/full (a run file that is a symlink to it: the recorder and the telemetry
log open their files with open(), which follows it, and every flush fails with ENOSPC); a
vanished run directory is one removed with shutil.rmtree mid-run. Each failing file is warned
about once in one line naming it and the reason, is no longer written, and is named in the
final summary's `incomplete`; nothing raises; the verdict and its exit status stand.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.cli_outdir import report_outcome, write_outputs
from gcs.mavlink.tlog import TlogWriter
from gcs.mission import EventKind
from gcs.mission.controller import TickSample
from gcs.mission.events import event_from_json
from gcs.report.figures import FIGURES as FIGURE_NAMES
from gcs.report.recorder import RunRecorder
from gcs.sim import random_positions, run_inprocess

pytestmark = pytest.mark.skipif(not os.path.exists("/dev/full"),
                                reason="needs /dev/full (Linux) for a real ENOSPC")


def full_file(path: Path) -> None:
    """`path` becomes a symlink to /dev/full: whatever is written there fails with ENOSPC."""
    path.unlink(missing_ok=True)
    path.symlink_to("/dev/full")


def pair_linked(t: float) -> Any:
    return event_from_json({"t_s": t, "event": EventKind.PAIR_LINKED.value, "phase": 1,
                            "pair": [[1], [2]], "distance_m": 0.05, "by": "distance"})


def tick(t: float) -> TickSample:
    return TickSample(t, 1, np.array([[0.0, t], [1.0, 2.0]]), np.array([1.0, 2.0]),
                      np.array([1.5]), np.zeros((2, 2)))


# --- the telemetry log ----------------------------------------------------------------------

def test_a_full_disk_stops_the_tlog_once_and_never_raises(tmp_path: Path) -> None:
    path = tmp_path / "telemetry.tlog"
    full_file(path)
    said: list[str] = []
    tlog = TlogWriter(path, on_error=said.append)
    for k in range(2000):  # more than its 8 KiB buffer: the flush fails mid-run
        tlog.write(b"\xfd" + bytes(40), stamp_us=k)
    tlog.close()
    tlog.close()
    assert said == [f"cannot write {path}: No space left on device"]
    assert tlog.error == said[0]


def test_a_tlog_that_cannot_even_be_opened_is_an_error_not_an_exception(
        tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    tlog = TlogWriter(blocker / "run" / "telemetry.tlog")  # under a file: ENOTDIR
    tlog.write(b"\xfd\x00")
    tlog.close()
    assert tlog.error is not None and "Not a directory" in tlog.error


def test_a_tlog_whose_directory_vanished_is_found_at_close(tmp_path: Path) -> None:
    run = tmp_path / "run"
    tlog = TlogWriter(run / "telemetry.tlog")
    tlog.write(b"\xfd\x00", stamp_us=1)
    shutil.rmtree(run)
    tlog.write(b"\xfd\x00", stamp_us=2)  # the OS still takes it: into a file with no name
    tlog.close()
    assert tlog.error == f"cannot write {run / 'telemetry.tlog'}: removed while the run was " \
                         "recording"


# --- the recorder -----------------------------------------------------------------------------

def test_a_full_disk_under_the_events_and_trace_is_warned_once_each(tmp_path: Path) -> None:
    said: list[str] = []
    rec = RunRecorder(tmp_path, flush_every_samples=5, warn=said.append).open()
    assert rec._events is not None
    rec._events.close()
    full_file(tmp_path / "events.jsonl")
    full_file(tmp_path / "trace.jsonl")
    rec._events = (tmp_path / "events.jsonl").open("wb")
    rec._trace = (tmp_path / "trace.jsonl").open("wb")
    for k in range(20):
        rec.event(pair_linked(float(k)))  # never raises inside the mission loop
        rec.sample(tick(float(k)))
    rec.summary({"phases": [], "state": "in_progress"})  # its own file still works
    rec.close()
    assert said == [
        f"cannot write {tmp_path / 'events.jsonl'}: No space left on device (events.jsonl is "
        "incomplete from here on; the flying is not affected)",
        f"cannot write {tmp_path / 'trace.jsonl'}: No space left on device (trace.jsonl is "
        "incomplete from here on; the flying is not affected)"]
    assert rec.incomplete == ["events.jsonl", "trace.jsonl"]
    assert rec.events_written == 20 and rec.samples_written == 20


def flown(n: int = 4, seed: int = 3) -> Any:
    record = run_inprocess(random_positions(n, seed), seed=seed)
    assert record.controller is not None
    return record


def test_a_run_directory_removed_mid_run_still_gives_the_verdict(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record = flown()
    out = tmp_path / "run"
    said: list[str] = []
    rec = RunRecorder(out, warn=said.append).open()
    half = len(record.events) // 2
    rec.extend_events(record.events[:half])
    shutil.rmtree(out)  # the directory vanishes mid-flight
    rec.extend_events(record.events[half:])  # nothing raises
    summary = write_outputs(out, record.controller, record.events, record.samples,
                            record.sim_time_s, meta={"backend": "test"}, figures=True,
                            recorder=rec, warn=said.append)
    assert summary["outcome"] == "linked" and summary["linked"] is True
    assert summary["incomplete"] == ["summary.json", "events.jsonl", "trace.jsonl", "figures"]
    assert "No such file or directory" in summary["recording_errors"]["summary.json"]
    assert "removed while the run was recording" in summary["recording_errors"]["events.jsonl"]
    assert not out.exists()  # nothing resurrects a directory the user removed
    assert len(said) == 4 and all(line.count("\n") == 0 for line in said), said
    status = report_outcome(summary, out, 1.0)
    assert status == 0  # the mission's verdict, not a recording failure's
    stdout = capsys.readouterr().out.splitlines()
    verdict_line = next(line for line in stdout if line.startswith("summary.json could not"))
    verdict = json.loads(verdict_line.split("the verdict: ", 1)[1])
    assert verdict["outcome"] == "linked" and verdict["linked"] is True
    assert verdict["incomplete"] == summary["incomplete"]
    assert any(line.startswith("linked: 4 vehicles") for line in stdout), stdout
    assert f"recording incomplete in {out}: summary.json, events.jsonl, trace.jsonl, " \
           "figures" in stdout[0]


def test_a_trace_lost_to_a_full_disk_is_named_in_the_written_summary(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    record = flown()
    said: list[str] = []
    rec = RunRecorder(tmp_path, warn=said.append).open()
    assert rec._trace is not None
    rec._trace.close()
    full_file(tmp_path / "trace.jsonl")
    rec._trace = (tmp_path / "trace.jsonl").open("wb")
    summary = write_outputs(tmp_path, record.controller, record.events, record.samples,
                            record.sim_time_s, meta={"backend": "test"}, figures=False,
                            recorder=rec, warn=said.append)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["incomplete"] == ["trace.jsonl"] == summary["incomplete"]
    assert written["recording_errors"]["trace.jsonl"].endswith("No space left on device")
    assert written["outcome"] == "linked" and written["linked"] is True
    assert len(said) == 1 and "trace.jsonl" in said[0]
    assert report_outcome(summary, tmp_path, 1.0) == 0
    stdout = capsys.readouterr().out
    assert "recording incomplete" in stdout and "summary.json could not" not in stdout
    assert f"({', '.join(['summary.json', 'events.jsonl'])}" in stdout


def test_dev_full_really_fails_with_enospc() -> None:
    """The premise of the tests above, checked: /dev/full refuses every write."""
    with pytest.raises(OSError) as caught, open("/dev/full", "wb") as f:
        f.write(b"x")
        f.flush()
    assert caught.value.errno == errno.ENOSPC


def test_a_figure_the_disk_refuses_is_removed_and_the_summary_says_so(
        tmp_path: Path) -> None:
    record = flown()
    full_file(tmp_path / FIGURE_NAMES[1])  # the second figure lands on a full disk
    said: list[str] = []
    summary = write_outputs(tmp_path, record.controller, record.events, record.samples,
                            record.sim_time_s, meta={"backend": "test"}, figures=True,
                            warn=said.append)
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written["incomplete"] == ["figures"] == summary["incomplete"]
    assert written["outcome"] == "linked"
    assert not (tmp_path / FIGURE_NAMES[1]).is_symlink()
    assert (tmp_path / FIGURE_NAMES[0]).stat().st_size > 0
    assert len(said) == 1 and "No space left on device" in said[0], said
