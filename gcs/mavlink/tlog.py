"""The telemetry log: every MAVLink datagram in and out, in the .tlog format of QGroundControl
and MAVProxy (each record: a big-endian uint64 of microseconds since the Unix epoch, then the
raw frame bytes), which pymavlink's mavlogdump.py, mavflighttime.py and MAVExplorer read.

The stamps come from a clock the owner sets (`clock_unix_s`); the ground station sets its own
clock, so a log of a simulated fleet flown at 10x spans the mission's simulated seconds, not
the wall seconds it took (docs/run-directory.md). Until then it is the wall clock.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str | Path,
                 clock_unix_s: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = self.path.open("wb")
        #: Seconds since the Unix epoch that each record is stamped with.
        self.clock_unix_s = clock_unix_s

    def stamp_us(self) -> int:
        """Now on the log's clock (microseconds since the Unix epoch)."""
        return int(self.clock_unix_s() * 1e6)

    def write(self, data: bytes, stamp_us: int | None = None) -> None:
        """One record, stamped now (or at `stamp_us`: the frames of one datagram share it)."""
        if self._file is None or not data:
            return
        when = self.stamp_us() if stamp_us is None else stamp_us
        self._file.write(_STAMP.pack(when) + data)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
