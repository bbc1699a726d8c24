"""Start positions: a seeded square (the paper's set-up) or a JSON file of [north_m, east_m].

Vehicle k of the file (0-based) is vehicle id k+1. Every problem with a file is a
`PositionsError` whose message names the file and the entry, ready for a one-line error.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The paper's start area: a 100 m x 100 m square.
START_SQUARE_M = 100.0
#: Start positions closer than this are refused (the repulsion term diverges at 0 m).
MIN_START_SEPARATION_M = 0.5
#: Positions farther than this from the origin are refused as absurd.
MAX_START_DISTANCE_M = 100_000.0


class PositionsError(ValueError):
    """A start-position problem a user can fix; the message is one line."""


def closest_pair(pos: FloatArray) -> tuple[int, int, float]:
    """The two closest positions (indices, i < j) and their distance."""
    d = np.hypot(pos[:, 0, None] - pos[None, :, 0], pos[:, 1, None] - pos[None, :, 1])
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    return int(min(i, j)), int(max(i, j)), float(d[i, j])


def check_separation(pos: FloatArray, source: str) -> None:
    """Refuse two vehicles at (nearly) the same spot, naming them by vehicle id."""
    if pos.shape[0] < 2:
        return
    i, j, d = closest_pair(pos)
    if d < MIN_START_SEPARATION_M:
        raise PositionsError(
            f"{source}: vehicles {i + 1} and {j + 1} start {d:.2f} m apart "
            f"(at least {MIN_START_SEPARATION_M} m needed)"
        )


def random_positions(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """Seeded uniform positions in [0, square_m]^2, redrawn until no two are too close."""
    if count < 1:
        raise PositionsError(f"--count must be at least 1, got {count}")
    rng = np.random.default_rng(seed)
    while True:
        pos = rng.uniform(0.0, square_m, size=(count, 2))
        if count == 1 or closest_pair(pos)[2] >= MIN_START_SEPARATION_M:
            return pos


def load_positions(path: str | Path) -> FloatArray:
    """Read and validate a positions file."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise PositionsError(f"positions file {p} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise PositionsError(f"positions file {p} cannot be read: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PositionsError(
            f"positions file {p} is not valid JSON (line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg})"
        ) from None
    if not isinstance(data, list) or not data:
        raise PositionsError(f"positions file {p} must hold a non-empty JSON array of pairs")
    rows: list[tuple[float, float]] = []
    for k, entry in enumerate(data):
        ok = (
            isinstance(entry, list)
            and len(entry) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) for v in entry)
        )
        if not ok:
            raise PositionsError(
                f"positions file {p}: entry {k} (vehicle {k + 1}) must be [north_m, east_m], "
                f"got {json.dumps(entry)[:60]}"
            )
        north, east = float(entry[0]), float(entry[1])
        if not (math.isfinite(north) and math.isfinite(east)) or max(
            abs(north), abs(east)
        ) > MAX_START_DISTANCE_M:
            raise PositionsError(
                f"positions file {p}: vehicle {k + 1} has an absurd position {entry}"
            )
        rows.append((north, east))
    pos = np.array(rows, dtype=np.float64)
    check_separation(pos, f"positions file {p}")
    return pos
