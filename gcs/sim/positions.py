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
#: The most vehicles a positions file may hold (`link-gcs simulate`'s largest fleet).
MAX_FILE_VEHICLES = 4096
#: A positions file longer than this is refused before it is parsed: 4096 pairs at full
#: precision, pretty-printed, take about 300 KB.
MAX_FILE_BYTES = 1 << 20
#: The seeded square holds at most this many vehicles MIN_START_SEPARATION_M apart without
#: long redraws (about 30 draws at 300 vehicles, 500 at 400, no end in sight at 1000).
MAX_SQUARE_COUNT = 300
#: Draws of the seeded square before giving up (as vehicle_sim.positions).
MAX_REDRAWS = 100_000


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
    if count > MAX_SQUARE_COUNT:
        raise PositionsError(
            f"--count {count}: the seeded {square_m:g} m square holds at most "
            f"{MAX_SQUARE_COUNT} vehicles {MIN_START_SEPARATION_M} m apart; give --positions "
            "FILE for more"
        )
    rng = np.random.default_rng(seed)
    for _ in range(MAX_REDRAWS):
        pos = rng.uniform(0.0, square_m, size=(count, 2))
        if count == 1 or closest_pair(pos)[2] >= MIN_START_SEPARATION_M:
            return pos
    raise PositionsError(
        f"could not place {count} vehicles {MIN_START_SEPARATION_M} m apart in the "
        f"{square_m:g} m square (seed {seed}); give --positions FILE"
    )


def _read_text(p: Path) -> str:
    """The file's text: at most MAX_FILE_BYTES of UTF-8."""
    try:
        with p.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise PositionsError(f"positions file {p} not found") from None
    except OSError as exc:
        raise PositionsError(f"positions file {p} cannot be read: "
                             f"{exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise PositionsError(f"positions file {p} is larger than {MAX_FILE_BYTES >> 20} MiB "
                             f"(at most {MAX_FILE_VEHICLES} pairs are read)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise PositionsError(f"positions file {p} is not UTF-8 text (byte "
                             f"0x{raw[exc.start]:02x} at offset {exc.start})") from None


def load_positions(
    path: str | Path, *, count: int | None = None, max_count: int = MAX_FILE_VEHICLES
) -> FloatArray:
    """Read and validate a positions file: at most max_count pairs (exactly count when given),
    checked in that order before their values and spacing."""
    p = Path(path)
    text = _read_text(p)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise PositionsError(
            f"positions file {p} is not valid JSON (line {exc.lineno}, column {exc.colno}: "
            f"{exc.msg})"
        ) from None
    if not isinstance(data, list) or not data:
        raise PositionsError(f"positions file {p} must hold a non-empty JSON array of pairs")
    if len(data) > max_count:
        raise PositionsError(f"positions file {p} has {len(data)} entries, more than the "
                             f"{max_count} vehicles allowed")
    if count is not None and count != len(data):
        raise PositionsError(f"--count {count} does not match the {len(data)} positions in {p}")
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
