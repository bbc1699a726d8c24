"""The telemetry log: every MAVLink datagram in and out, in the .tlog format of QGroundControl
and MAVProxy (each record: a big-endian uint64 of microseconds since the Unix epoch, then the
raw frame bytes), which pymavlink's mavlogdump.py reads."""

from __future__ import annotations

import struct
import time
from pathlib import Path
from typing import BinaryIO

_STAMP = struct.Struct(">Q")


class TlogWriter:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO | None = self.path.open("wb")

    def write(self, data: bytes) -> None:
        if self._file is None or not data:
            return
        self._file.write(_STAMP.pack(int(time.time() * 1e6)) + data)

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
