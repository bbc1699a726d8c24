"""Start positions of a fleet: the paper's seeded 100 m x 100 m square, or a JSON file.

The square is drawn exactly as `gcs.sim.positions.random_positions` draws it (same generator,
same redraw rule), so `link-sim --seed S` and the in-process backend start from the same
layout. With --first-instance K, instance k takes row k of the layout of K + N vehicles, so
several fleet processes with one seed split one layout between them.

A positions file is refused (ValueError, one line naming the file) when it is not UTF-8 JSON,
is larger than MAX_FILE_BYTES, holds more than MAX_FILE_ENTRIES pairs or too few for the
instances, or puts two vehicles closer than MIN_START_SEPARATION_M: the rules of
`gcs.sim.positions.load_positions`, kept here because vehicle_sim does not import gcs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
START_SQUARE_M = 100.0
MIN_START_SEPARATION_M = 0.5
MAX_REDRAWS = 100_000
MAX_FILE_BYTES = 1 << 20
MAX_FILE_ENTRIES = 4096


def square_positions(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """Seeded uniform (north, east) in [0, square_m]^2, redrawn until no two are closer than
    MIN_START_SEPARATION_M."""
    if count < 1:
        raise ValueError(f"--count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    for _ in range(MAX_REDRAWS):
        pos = rng.uniform(0.0, square_m, size=(count, 2))
        if count == 1 or _closest_pair(pos)[2] >= MIN_START_SEPARATION_M:
            return pos
    raise ValueError(f"could not place {count} vehicles {MIN_START_SEPARATION_M} m apart")


def _closest_pair(pos: FloatArray) -> tuple[int, int, float]:
    """The two closest rows (i < j) and their distance, a block of rows at a time (no n x n
    array for a long file)."""
    n = pos.shape[0]
    best = (0, 0, math.inf)
    step = max(1, (1 << 16) // n)
    for start in range(0, n - 1, step):
        block = pos[start:start + step]
        d = np.hypot(block[:, 0, None] - pos[None, :, 0], block[:, 1, None] - pos[None, :, 1])
        d[np.arange(start, start + block.shape[0])[:, None] >= np.arange(n)[None, :]] = np.inf
        a, j = divmod(int(np.argmin(d)), n)
        if d[a, j] < best[2]:
            best = (start + a, j, float(d[a, j]))
    return best


def _read_json(path: Path) -> object:
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise ValueError(f"cannot read positions file {path}: {exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise ValueError(f"positions file {path} is larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ValueError(f"positions file {path} is not UTF-8 text (byte "
                         f"0x{raw[exc.start]:02x} at offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"positions file {path} is not JSON: {exc}") from None


def load_positions(path: Path, first_instance: int = 0, count: int = 1) -> FloatArray:
    """A JSON list of [north_m, east_m] pairs (row k = instance k), enough for the instances
    (counted before the values are checked), no two closer than MIN_START_SEPARATION_M."""
    need = first_instance + count
    data = _read_json(path)
    if not isinstance(data, list) or not data:
        raise ValueError(f"positions file {path} must hold a non-empty list of [north_m, east_m]")
    if len(data) > MAX_FILE_ENTRIES:
        raise ValueError(f"positions file {path} has {len(data)} entries, more than "
                         f"{MAX_FILE_ENTRIES}")
    if len(data) < need:
        raise ValueError(f"positions file {path} has {len(data)} entries; instances "
                         f"{first_instance}..{need - 1} need {need}")
    rows: list[tuple[float, float]] = []
    for k, item in enumerate(data):
        if (
            not isinstance(item, list)
            or len(item) != 2
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in item)
            or not all(math.isfinite(float(v)) for v in item)
        ):
            raise ValueError(
                f"positions file {path}: entry {k} must be [north_m, east_m] numbers, "
                f"got {item!r}"[:200]
            )
        if max(abs(float(item[0])), abs(float(item[1]))) > 1e6:
            raise ValueError(f"positions file {path}: entry {k} is more than 1000 km away")
        rows.append((float(item[0]), float(item[1])))
    pos = np.array(rows, dtype=np.float64)
    i, j, d = _closest_pair(pos)
    if d < MIN_START_SEPARATION_M:
        raise ValueError(f"positions file {path}: rows {i} and {j} (sysids {i + 1} and {j + 1}) "
                         f"start {d:.2f} m apart (at least {MIN_START_SEPARATION_M} m needed)")
    return pos


def fleet_positions(
    count: int, first_instance: int, seed: int, positions_file: Path | None
) -> FloatArray:
    """The start positions of instances first_instance .. first_instance + count - 1."""
    if count < 1:
        raise ValueError(f"--count must be at least 1, got {count}")
    if positions_file is None:
        return square_positions(first_instance + count, seed)[first_instance:]
    pos = load_positions(positions_file, first_instance, count)
    return pos[first_instance:first_instance + count]
