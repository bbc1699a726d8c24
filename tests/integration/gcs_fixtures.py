"""Helpers for the ground-station integration tests: `link-gcs run` and `link-demo` as real
subprocesses against `link-sim` subprocesses over loopback UDP, and readers of what a run
leaves behind (summary.json, events.jsonl, telemetry.tlog).

Waits are on the programs' output with wall-clock deadlines; nothing sleeps to let physics
happen (the fleet and the station run in simulated time at --speed).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink import mavutil

_BIN = Path(sys.executable).parent
LINK_GCS = ([str(_BIN / "link-gcs")] if (_BIN / "link-gcs").exists()
            else [sys.executable, "-m", "gcs.cli"])
LINK_DEMO = ([str(_BIN / "link-demo")] if (_BIN / "link-demo").exists()
             else [sys.executable, "-m", "gcs.demo"])
#: Simulated seconds per wall second in these tests: fast, and within what the station keeps
#: up with on a 2-core machine for 16 vehicles (docs/performance.md).
SPEED = 10.0


class Program:
    """A subprocess whose stdout and stderr lines are collected as they come."""

    def __init__(self, argv: list[str]) -> None:
        self.argv = argv
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, env=env)
        self.lines: queue.Queue[str] = queue.Queue()
        self.stdout: list[str] = []
        self.stderr: list[str] = []
        threading.Thread(target=self._pump, args=(self.proc.stdout, self._out), daemon=True).start()
        threading.Thread(target=self._pump, args=(self.proc.stderr, self.stderr.append),
                         daemon=True).start()

    def _out(self, line: str) -> None:
        self.stdout.append(line)
        self.lines.put(line)

    @staticmethod
    def _pump(stream: Any, sink: Callable[[str], None]) -> None:
        for line in stream:
            sink(line.rstrip("\n"))

    def wait_line(self, needle: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=0.1)
            except queue.Empty:
                if self.proc.poll() is not None and self.lines.empty():
                    break
                continue
            if needle in line:
                return line
        raise AssertionError(f"{self.argv[0]} did not print {needle!r}:\n" + self.transcript())

    def wait(self, timeout_s: float) -> int:
        try:
            rc = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=10)
            raise AssertionError(f"{self.argv[0]} still running after {timeout_s} s:\n"
                                 + self.transcript()) from None
        time.sleep(0.05)  # let the pump threads drain the pipes
        return rc

    def signal(self, sig: int = signal.SIGINT) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(sig)

    def transcript(self) -> str:
        return "\n".join(["--- stdout", *self.stdout[-40:], "--- stderr", *self.stderr[-20:]])

    def __enter__(self) -> Program:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=10)


def gcs_run(gcs_port: int, count: int, out: Path, *extra: str, speed: float = SPEED) -> Program:
    """`link-gcs run` listening where a fleet's GCS links send."""
    return Program([*LINK_GCS, "run", "--count", str(count), "--connect",
                    f"udpin://127.0.0.1:{gcs_port}", "--speed", f"{speed:g}", "--out", str(out),
                    "--no-figures", *extra])


def read_summary(out: Path) -> dict[str, Any]:
    return dict(json.loads((out / "summary.json").read_text()))


def read_events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines() if line]


def tlog_messages(path: Path) -> list[Any]:
    """Every message of a .tlog, read with pymavlink's own log reader (as mavlogdump does)."""
    log = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    messages = []
    while (m := log.recv_match()) is not None:
        if m.get_type() != "BAD_DATA":
            messages.append(m)
    return messages


def last_heartbeats(messages: list[Any]) -> dict[int, Any]:
    """The last HEARTBEAT of each vehicle (autopilot component) in a message list."""
    last: dict[int, Any] = {}
    for m in messages:
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
            last[m.get_srcSystem()] = m
    return last


def px4_mode_of(hb: Any) -> tuple[int, int]:
    """(main, sub) of a PX4 heartbeat's custom_mode."""
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
