"""Start positions of a fleet: the paper's seeded 100 m x 100 m square, or a JSON file.

The square is drawn exactly as `gcs.sim.inprocess.start_positions` draws it (same generator,
same redraw rule), so `link-sim --seed S` and the in-process backend start from the same
layout. With --first-instance K, instance k takes row k of the layout of K + N vehicles, so
several fleet processes with one seed split one layout between them.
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


def square_positions(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """Seeded uniform (north, east) in [0, square_m]^2, redrawn until no two are closer than
    MIN_START_SEPARATION_M."""
    if count < 1:
        raise ValueError(f"--count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    for _ in range(MAX_REDRAWS):
        pos = rng.uniform(0.0, square_m, size=(count, 2))
        if count == 1 or _min_separation(pos) >= MIN_START_SEPARATION_M:
            return pos
    raise ValueError(f"could not place {count} vehicles {MIN_START_SEPARATION_M} m apart")


def _min_separation(pos: FloatArray) -> float:
    d = np.hypot(pos[:, 0, None] - pos[None, :, 0], pos[:, 1, None] - pos[None, :, 1])
    np.fill_diagonal(d, np.inf)
    return float(d.min())


def load_positions(path: Path) -> FloatArray:
    """A JSON list of [north_m, east_m] pairs (row k = instance k)."""
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"cannot read positions file {path}: {exc.strerror or exc}") from None
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"positions file {path} is not JSON: {exc}") from None
    if not isinstance(data, list) or not data:
        raise ValueError(f"positions file {path} must hold a non-empty list of [north_m, east_m]")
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
    return np.array(rows, dtype=np.float64)


def fleet_positions(
    count: int, first_instance: int, seed: int, positions_file: Path | None
) -> FloatArray:
    """The start positions of instances first_instance .. first_instance + count - 1."""
    if count < 1:
        raise ValueError(f"--count must be at least 1, got {count}")
    if positions_file is None:
        return square_positions(first_instance + count, seed)[first_instance:]
    pos = load_positions(positions_file)
    end = first_instance + count
    if pos.shape[0] < end:
        raise ValueError(
            f"positions file {positions_file} has {pos.shape[0]} entries; instances "
            f"{first_instance}..{end - 1} need {end}"
        )
    return pos[first_instance:end]
