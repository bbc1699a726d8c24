"""Start positions of a fleet, one rule for both programs: what a layout may be, and the
paper's seeded square.

A layout is an (n, 2) array of (north_m, east_m), row k for vehicle k+1 (its sysid on one
network). `check_positions` refuses, in one line naming the source and the vehicles, a
layout whose values are not finite or lie farther than MAX_START_DISTANCE_M from the origin,
or that puts two vehicles closer than MIN_START_SEPARATION_M (the repulsion term diverges at
0 m). `positions_from_json` turns a positions file's decoded JSON entries into a checked
layout. `draw_square` is the paper's set-up: seeded uniform positions in a square, the whole
layout redrawn while two are too close, at most MAX_REDRAWS times, then a one-line
PositionsError instead of drawing on. `link-gcs simulate`, `link-demo` (gcs.sim.positions)
and `link-sim` (vehicle_sim.positions) all use these, so a seed gives one layout everywhere.

`read_positions_json` reads a positions file (at most MAX_FILE_BYTES of UTF-8 JSON, a
non-empty array), each problem one line naming the file; counting its entries against the
command's options stays with each program, whose messages name their own options.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The paper's start area: a 100 m x 100 m square.
START_SQUARE_M = 100.0
#: Start positions closer than this are refused (the repulsion term diverges at 0 m).
MIN_START_SEPARATION_M = 0.5
#: Positions farther than this from the origin (in north or east) are refused as absurd.
MAX_START_DISTANCE_M = 100_000.0
#: A positions file longer than this is refused before it is parsed: 4096 pairs at full
#: precision, pretty-printed, take about 300 KB.
MAX_FILE_BYTES = 1 << 20
#: The most entries a positions file may hold (`link-gcs simulate`'s largest fleet).
MAX_FILE_ENTRIES = 4096
#: The seeded square holds at most this many vehicles MIN_START_SEPARATION_M apart: a draw
#: of 300 has no close pair with p ~ 0.03 (about 35 draws), of 400 with p ~ 0.002, of 1000
#: with p ~ 1e-17.
MAX_SQUARE_COUNT = 300
#: Draws of the seeded square before giving up: at MAX_SQUARE_COUNT all of them fail with
#: p ~ 5e-13, and they take ~2 s (~2 ms a draw of 300).
MAX_REDRAWS = 1000


class PositionsError(ValueError):
    """A start-position problem a user can fix; the message is one line."""


@dataclass(frozen=True)
class Naming:
    """How a message names row k of a layout, alone and in a pair (i < j)."""

    one: Callable[[int], str]
    pair: Callable[[int, int], str]


#: Vehicle ids k+1 (link-gcs, link-demo).
BY_VEHICLE = Naming(lambda k: f"vehicle {k + 1}",
                    lambda i, j: f"vehicles {i + 1} and {j + 1}")
#: Rows and sysids (link-sim, whose rows are instances).
BY_ROW = Naming(lambda k: f"sysid {k + 1}",
                lambda i, j: f"rows {i} and {j} (sysids {i + 1} and {j + 1})")


def closest_pair(pos: FloatArray) -> tuple[int, int, float]:
    """The two closest rows (i < j) and their distance (inf for fewer than two rows), a
    block of rows at a time: no n x n array for a long file."""
    n = pos.shape[0]
    best = (0, 0, math.inf)
    step = max(1, (1 << 16) // max(n, 1))
    for start in range(0, n - 1, step):
        block = pos[start:start + step]
        d = np.hypot(block[:, 0, None] - pos[None, :, 0], block[:, 1, None] - pos[None, :, 1])
        d[np.arange(start, start + block.shape[0])[:, None] >= np.arange(n)[None, :]] = np.inf
        a, j = divmod(int(np.argmin(d)), n)
        if d[a, j] < best[2]:
            best = (start + a, j, float(d[a, j]))
    return best


def check_positions(pos: FloatArray, source: str, naming: Naming = BY_VEHICLE) -> FloatArray:
    """The layout itself if it is an (n, 2) array of finite positions within
    MAX_START_DISTANCE_M, no two closer than MIN_START_SEPARATION_M; else PositionsError,
    one line beginning with `source` and naming the vehicle(s)."""
    pos = np.asarray(pos, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise PositionsError(f"{source}: positions must have shape (n, 2), got {pos.shape}")
    bad = ~np.isfinite(pos).all(axis=1) | (np.abs(pos) > MAX_START_DISTANCE_M).any(axis=1)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise PositionsError(
            f"{source}: {naming.one(k)} has an absurd position [{pos[k, 0]:g}, {pos[k, 1]:g}] "
            f"(not finite, or more than {MAX_START_DISTANCE_M / 1000:g} km from the origin)"
        )
    i, j, d = closest_pair(pos)
    if d < MIN_START_SEPARATION_M:
        raise PositionsError(
            f"{source}: {naming.pair(i, j)} start {d:.2f} m apart "
            f"(at least {MIN_START_SEPARATION_M} m needed)"
        )
    return pos


def positions_from_json(entries: list[object], source: str,
                        naming: Naming = BY_VEHICLE) -> FloatArray:
    """A checked layout from a positions file's decoded JSON list: every entry a pair of
    numbers [north_m, east_m] (entry k is row k), then `check_positions`."""
    rows: list[tuple[float, float]] = []
    for k, entry in enumerate(entries):
        if not (isinstance(entry, list) and len(entry) == 2
                and all(isinstance(v, int | float) and not isinstance(v, bool) for v in entry)):
            raise PositionsError(f"{source}: entry {k} ({naming.one(k)}) must be "
                                 f"[north_m, east_m], got {json.dumps(entry)[:60]}")
        try:
            rows.append((float(entry[0]), float(entry[1])))
        except OverflowError:  # a JSON integer too large for a float
            rows.append((math.inf, math.inf))
    return check_positions(np.array(rows, dtype=np.float64).reshape(-1, 2), source, naming)


def draw_square(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """The paper's seeded layout: `count` uniform positions in [0, square_m]^2 from
    numpy's default_rng(seed), the whole layout redrawn while two are closer than
    MIN_START_SEPARATION_M; at most MAX_SQUARE_COUNT vehicles and MAX_REDRAWS draws, else
    PositionsError in one line."""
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
        pos: FloatArray = rng.uniform(0.0, square_m, size=(count, 2))
        if closest_pair(pos)[2] >= MIN_START_SEPARATION_M:
            return pos
    raise PositionsError(
        f"could not place {count} vehicles {MIN_START_SEPARATION_M} m apart in the "
        f"{square_m:g} m square in {MAX_REDRAWS} draws (seed {seed}); give --positions FILE"
    )


def read_positions_json(path: Path) -> list[object]:
    """A positions file's decoded JSON array (not yet checked as positions); PositionsError,
    one line naming the file, when it is missing or unreadable, larger than MAX_FILE_BYTES,
    not UTF-8, not JSON, or not a non-empty array."""
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise PositionsError(f"positions file {path} not found") from None
    except OSError as exc:
        raise PositionsError(f"positions file {path} cannot be read: "
                             f"{exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise PositionsError(f"positions file {path} is larger than {MAX_FILE_BYTES >> 20} MiB "
                             f"(at most {MAX_FILE_ENTRIES} pairs are read)")
    try:
        data = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise PositionsError(f"positions file {path} is not UTF-8 text (byte "
                             f"0x{raw[exc.start]:02x} at offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise PositionsError(f"positions file {path} is not valid JSON (line {exc.lineno}, "
                             f"column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise PositionsError(f"positions file {path} is nested too deeply to be a list of "
                             "pairs") from None
    if not isinstance(data, list) or not data:
        raise PositionsError(f"positions file {path} must hold a non-empty JSON array of "
                             "[north_m, east_m] pairs")
    return data
