"""The run directory as the run goes (gcs.report.recorder) and the --out rules.

- events.jsonl is appended and flushed event by event, trace.jsonl in chunks, summary.json
  replaced atomically; nothing is written twice;
- a cut last line (a station killed mid-write) is read around, a bad line elsewhere is not;
- a run refuses an --out that holds an earlier run (unless --overwrite, which removes only a
  run's files), a file, a path under a file, / and the home directory: one line, status 2.
"""

from __future__ import annotations

import asyncio
import json
import os
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from gcs import cli, demo
from gcs.guidance import GuidanceParams
from gcs.mission import EventKind, LinkingController, MissionEvent
from gcs.mission.controller import TickSample
from gcs.mission.events import event_from_json
from gcs.report.figures import fig4_title
from gcs.report.recorder import RunRecorder, recording_edge, station_summary
from gcs.report.rundir import RunDirError, is_run_file, load_run_dir
from gcs.station.runner import StationState

#: Each kind's fields, unless a test gives them.
DEFAULT_FIELDS: dict[EventKind, dict[str, Any]] = {
    EventKind.PAIR_LINKED: {"phase": 1, "pair": [[1], [2]], "distance_m": 0.05, "by": "distance"},
    EventKind.PREFLIGHT_OK: {"vehicles": [1, 2], "reference": [47.4, 8.5, 488.0]},
}


def event(t: float, kind: EventKind = EventKind.PAIR_LINKED, **fields: Any) -> MissionEvent:
    return event_from_json({"t_s": t, "event": kind.value, **DEFAULT_FIELDS[kind], **fields})


def sample(t: float, phase: int = 1) -> TickSample:
    pos = np.array([[0.0, t], [1.0, 2.0]])
    return TickSample(t, phase, pos, np.array([1.0, 2.0]), np.array([1.5]), np.zeros((2, 2)))


def lines(path: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in path.read_text().splitlines() if line]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


# --- the recorder ---------------------------------------------------------------------------

def test_events_are_on_disk_as_they_happen(tmp_path: Path) -> None:
    rec = RunRecorder(tmp_path / "run").open()
    assert lines(tmp_path / "run" / "events.jsonl") == []
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["state"] == "in_progress"
    rec.event(event(1.0, EventKind.PREFLIGHT_OK, vehicles=[1, 2]))
    # Read through another handle while the recorder still holds the file open.
    assert lines(tmp_path / "run" / "events.jsonl") == [
        {"t_s": 1.0, "event": "preflight_ok", "vehicles": [1, 2],
         "reference": [47.4, 8.5, 488.0]}]
    rec.event(event(2.0))
    assert [e["event"] for e in lines(tmp_path / "run" / "events.jsonl")] == [
        "preflight_ok", "pair_linked"]
    rec.close()
    rec.close()  # twice is fine
    rec.event(event(3.0))  # after close: ignored, no error
    assert len(lines(tmp_path / "run" / "events.jsonl")) == 2


def test_the_trace_is_written_in_whole_chunks(tmp_path: Path) -> None:
    clock = FakeClock()
    rec = RunRecorder(tmp_path, flush_every_samples=3, flush_every_s=1.0, clock=clock).open()
    trace = tmp_path / "trace.jsonl"
    rec.sample(sample(0.0))
    rec.sample(sample(0.1))
    assert trace.read_bytes() == b""  # buffered
    rec.sample(sample(0.2))
    assert [r["t_s"] for r in lines(trace)] == [0.0, 0.1, 0.2]  # 3 samples: a chunk
    rec.sample(sample(0.3))
    clock.now = 1.5
    rec.sample(sample(0.4))  # a second of wall time since the last chunk
    assert len(lines(trace)) == 5
    rec.sample(sample(0.5))
    assert trace.read_text().endswith("\n") and len(lines(trace)) == 5
    rec.close()  # the rest, at the end
    assert [r["t_s"] for r in lines(trace)] == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]


def test_the_final_write_adds_only_what_was_not_recorded(tmp_path: Path) -> None:
    events = [event(float(k)) for k in range(5)]
    samples = [sample(0.1 * k) for k in range(7)]
    with RunRecorder(tmp_path) as rec:
        for e in events[:3]:
            rec.event(e)
        for s in samples[:4]:
            rec.sample(s)
        rec.extend_events(events)
        rec.extend_samples(samples)
        rec.extend_events(events)  # again: nothing new
    assert [e["t_s"] for e in lines(tmp_path / "events.jsonl")] == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert len(lines(tmp_path / "trace.jsonl")) == 7


def test_the_summary_is_replaced_atomically(tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    rec = RunRecorder(tmp_path).open({"phases": [], "state": "in_progress", "n": 0})
    summary = tmp_path / "summary.json"
    seen: list[tuple[str, Any]] = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd: int) -> None:
        seen.append(("fsync", fd))
        real_fsync(fd)

    def replace(src: Any, dst: Any) -> None:
        # At the rename the new content is whole in the temporary file, in the same
        # directory, and the old summary is still what a reader sees.
        assert Path(src).parent == Path(dst).parent == tmp_path
        assert json.loads(Path(src).read_text())["n"] == 1
        assert json.loads(summary.read_text())["n"] == 0
        seen.append(("replace", Path(dst).name))
        real_replace(src, dst)

    monkeypatch.setattr(os, "fsync", fsync)
    monkeypatch.setattr(os, "replace", replace)
    rec.summary({"phases": [], "state": "in_progress", "n": 1})
    assert [kind for kind, _ in seen] == ["fsync", "replace"]
    assert json.loads(summary.read_text())["n"] == 1
    # A summary that cannot be written leaves the last one whole and no temporary file.
    with pytest.raises(RunDirError, match="cannot write"):
        rec.summary({"phases": [], "bad": object()})
    assert json.loads(summary.read_text())["n"] == 1
    rec.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "events.jsonl", "summary.json", "trace.jsonl"]
    assert oct(summary.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class FakeRunner:
    """What recording_edge reads of a MissionRunner."""

    def __init__(self, controller: LinkingController | None = None) -> None:
        self.listeners: list[Any] = []
        self.sample_listeners: list[Any] = []
        self.events: list[MissionEvent] = []
        self.samples: list[TickSample] = []
        self.controller = controller
        self.fleet: list[Any] = []
        self.state = StationState.PREFLIGHT
        self.station = SimpleNamespace(tlog=None)

    def emit(self, e: MissionEvent) -> None:
        self.events.append(e)
        for listener in self.listeners:
            listener(e)

    def result(self, error: str | None) -> Any:
        return SimpleNamespace(meta={"backend": "mavlink", "error": error})


def test_the_edge_records_events_samples_and_provisional_summaries(tmp_path: Path) -> None:
    ids = [1, 2, 3, 4]
    ctrl = LinkingController(ids, GuidanceParams())
    runner = FakeRunner()
    rec = RunRecorder(tmp_path).open()
    early = event(0.5, EventKind.PREFLIGHT_OK, vehicles=ids)
    runner.events.append(early)  # before the edge subscribed: still recorded, once

    async def fly() -> None:
        async with recording_edge(rec, meta={"note": "x"})(runner):  # type: ignore[arg-type]
            runner.controller = ctrl
            runner.state = StationState.LINKING
            out = ctrl.tick(1.0, np.array([[0.0, 0.0], [0.0, 10.0], [30.0, 0.0], [30.0, 9.0]]))
            for e in out.events:
                runner.emit(e)
            assert out.sample is not None
            runner.samples.append(out.sample)
            for listener in runner.sample_listeners:
                listener(out.sample)
            await asyncio.sleep(0)
        assert not runner.listeners and not runner.sample_listeners

    asyncio.run(fly())
    rec.close()
    kinds = [e["event"] for e in lines(tmp_path / "events.jsonl")]
    assert kinds == ["preflight_ok", "mission_started", "phase_started"]
    assert len(lines(tmp_path / "trace.jsonl")) == 1
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["state"] == "in_progress" and summary["linked"] is False
    assert summary["outcome"] == "in_progress" and not summary["reasons"]  # no verdict yet
    assert summary["station_state"] == "linking" and summary["note"] == "x"
    assert [p["index"] for p in summary["phases"]] == [1]
    assert summary["phases"][0]["duration_s"] is None and summary["vehicles"] == ids


def test_the_provisional_summary_before_the_phases(tmp_path: Path) -> None:
    summary = station_summary(FakeRunner())  # type: ignore[arg-type]
    assert summary["state"] == "in_progress" and summary["phases"] == []
    assert summary["linked"] is False and summary["station_state"] == "preflight"


# --- reading a run cut short ------------------------------------------------------------------

def simulated_run(out: Path, *extra: str) -> None:
    assert cli.main(["simulate", "--count", "4", "--seed", "2", "--out", str(out),
                     "--quiet", "--no-figures", *extra]) == 0


def test_a_cut_last_line_is_read_around(tmp_path: Path) -> None:
    out = tmp_path / "run"
    simulated_run(out)
    full = load_run_dir(out)
    for name in ("trace.jsonl", "events.jsonl"):
        text = (out / name).read_text()
        (out / name).write_text(text[: len(text) - 37])  # the last line cut mid-write
    cut = load_run_dir(out)
    assert len(cut.trace) == len(full.trace) - 1
    assert len(cut.events) == len(full.events) - 1
    assert cut.notes == ["events.jsonl: the last line was cut short (left out)",
                         "trace.jsonl: the last line was cut short (left out)"]
    lines_ = (out / "trace.jsonl").read_text().splitlines()
    lines_[3] = lines_[3][:20]  # a bad line that is not the last: an error, not a crash
    (out / "trace.jsonl").write_text("\n".join(lines_) + "\n")
    with pytest.raises(RunDirError, match="line 4 is not valid JSON"):
        load_run_dir(out)


def test_report_draws_what_a_killed_run_left(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    simulated_run(out)
    summary = json.loads((out / "summary.json").read_text())
    summary.update(state="in_progress", linked=False)
    summary["phases"][-1]["duration_s"] = None
    (out / "summary.json").write_text(json.dumps(summary))
    trace = (out / "trace.jsonl").read_text()
    first_phase_2 = trace.index('"phase": 2')
    (out / "trace.jsonl").write_text(trace[: first_phase_2 - 5])  # cut inside the last line
    capsys.readouterr()
    assert cli.main(["report", str(out)]) == 0
    printed = capsys.readouterr()
    assert "Traceback" not in printed.err and printed.err == ""
    note, *paths = printed.out.splitlines()
    assert "did not finish" in note and "trace.jsonl: the last line was cut short" in note
    assert [Path(p).name for p in paths] == ["fig1_potential_field.png", "fig2_phase_starts.png",
                                             "fig3_potentials.png", "fig4_mate_distances.png"]


def test_report_of_a_run_killed_before_its_first_phase(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    RunRecorder(tmp_path).open().close()  # what a station leaves when killed in preflight
    (tmp_path / "trace.jsonl").write_text('{"t_s": 0.1, "pha')
    capsys.readouterr()
    assert cli.main(["report", str(tmp_path)]) == 0
    printed = capsys.readouterr()
    assert printed.err == ""
    assert len(printed.out.splitlines()) == 1 and "nothing to draw" in printed.out


# --- where a run may write --------------------------------------------------------------------

def one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err and "internal error" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


#: Each command with what it needs to get as far as its --out (nothing listens: a refusal
#: must come before anything binds; a missed refusal fails fast on the preflight timeout).
COMMANDS: dict[str, tuple[Any, list[str]]] = {
    "simulate": (cli.main, ["simulate", "--count", "2", "--quiet", "--no-figures"]),
    "run": (cli.main, ["run", "--count", "1", "--connect", "udpout://127.0.0.1:9",
                       "--preflight-timeout-s", "1", "--quiet"]),
    "serve": (cli.main, ["serve", "--count", "1", "--connect", "udpout://127.0.0.1:9",
                         "--mqtt", "mqtt://127.0.0.1:1", "--preflight-timeout-s", "1",
                         "--quiet"]),
    "link-demo": (demo.main, ["--count", "1", "--quiet"]),
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("where", ["non-empty", "file", "under a file", "root", "home"])
def test_an_out_no_run_should_write_is_refused_in_one_line(
        command: str, where: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
        monkeypatch: pytest.MonkeyPatch) -> None:
    main, argv = COMMANDS[command]
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "summary.json").write_text("{}")
    (tmp_path / "a-file").write_text("x")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    out, needle = {
        "non-empty": (tmp_path / "old", "is not empty (an earlier run?): choose another --out "
                      "or pass --overwrite"),
        "file": (tmp_path / "a-file", "is a file, not a directory"),
        "under a file": (tmp_path / "a-file" / "run", "a-file is a file, not a directory"),
        "root": (Path("/"), "is a filesystem root"),
        "home": (tmp_path / "home", "is the home directory"),
    }[where]
    assert main([*argv, "--out", str(out)]) == cli.EXIT_USAGE
    prog = "link-demo" if command == "link-demo" else "link-gcs"
    one_line_error(capsys, f"{prog}: error: run directory {out} ", needle)
    assert (tmp_path / "old" / "summary.json").read_text() == "{}"  # nothing touched
    assert (tmp_path / "a-file").read_text() == "x"
    if where in ("root", "home"):  # --overwrite changes nothing there
        assert main([*argv, "--out", str(out), "--overwrite"]) == cli.EXIT_USAGE
        one_line_error(capsys, needle)


def test_overwrite_removes_only_the_earlier_runs_files(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    old = ["summary.json", "events.jsonl", "trace.jsonl", "telemetry.tlog",
           "fig1_potential_field.png", "fig9_old.png", ".summary.json.123.ab12cd34.tmp"]
    for name in old:
        (out / name).write_text("old")
    assert all(is_run_file(name) for name in old)
    (out / "notes.txt").write_text("mine")
    assert cli.main(["simulate", "--count", "2", "--quiet", "--no-figures", "--out", str(out),
                     "--overwrite"]) == cli.EXIT_USAGE
    one_line_error(capsys, "holds 'notes.txt'", "--overwrite removes only a run's files")
    assert sorted(p.name for p in out.iterdir()) == sorted([*old, "notes.txt"])  # untouched
    (out / "notes.txt").unlink()
    (out / "sub").mkdir()
    assert cli.main(["simulate", "--count", "2", "--quiet", "--no-figures", "--out", str(out),
                     "--overwrite"]) == cli.EXIT_USAGE
    one_line_error(capsys, "holds 'sub'")
    (out / "sub").rmdir()
    simulated_run(out, "--overwrite")
    # The old tlog and figures are gone (simulate writes neither with --no-figures).
    assert sorted(p.name for p in out.iterdir()) == ["events.jsonl", "summary.json",
                                                     "trace.jsonl"]
    assert json.loads((out / "summary.json").read_text())["linked"] is True


def test_an_empty_or_new_out_is_fine_and_default_outs_never_collide(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "empty").mkdir()
    simulated_run(tmp_path / "empty")
    simulated_run(tmp_path / "new" / "deeper")
    monkeypatch.chdir(tmp_path)
    first = cli.default_out("sim")
    first.mkdir(parents=True)
    second = cli.default_out("sim")
    assert second != first and second.name.startswith(first.name)


def test_a_file_given_as_the_run_directory_is_named_as_a_file(tmp_path: Path) -> None:
    (tmp_path / "summary.json").write_text("{}")
    with pytest.raises(RunDirError, match=r"is a file, not a run directory"):
        load_run_dir(tmp_path / "summary.json")
    with pytest.raises(RunDirError, match=r"not found"):
        load_run_dir(tmp_path / "absent")


def test_figure_4_claims_only_what_the_run_did() -> None:
    assert "every pair linked" in fig4_title(8, 8, "linked")
    assert fig4_title(6, 8, "failed") == ("Distance between mates: 6 of 8 pairs linked; "
                                          "the run failed")
    assert "every" not in fig4_title(8, 8, "collided")
