"""Start positions for `link-gcs simulate` and `link-demo`: the seeded square or a JSON file of
[north_m, east_m] pairs, under the one rule of linkwire.positions (which link-sim uses too).

Vehicle k of the file (0-based) is vehicle id k+1. Every problem with a file is a
`PositionsError` whose message names the file and the entry, ready for a one-line error. This
module counts a file's entries against --count; reading it (size, UTF-8, JSON), what the
positions may be, and the seeded draw are linkwire's.
"""

from __future__ import annotations

from pathlib import Path

from linkwire.positions import (
    MAX_FILE_BYTES,
    MAX_REDRAWS,
    MAX_SQUARE_COUNT,
    MAX_START_DISTANCE_M,
    MIN_START_SEPARATION_M,
    START_SQUARE_M,
    FloatArray,
    PositionsError,
    check_positions,
    closest_pair,
    draw_square,
    positions_from_json,
    read_positions_json,
)
from linkwire.positions import MAX_FILE_ENTRIES as MAX_FILE_VEHICLES

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_FILE_VEHICLES",
    "MAX_REDRAWS",
    "MAX_SQUARE_COUNT",
    "MAX_START_DISTANCE_M",
    "MIN_START_SEPARATION_M",
    "START_SQUARE_M",
    "PositionsError",
    "check_separation",
    "closest_pair",
    "load_positions",
    "random_positions",
]


def check_separation(pos: FloatArray, source: str) -> None:
    """Refuse a layout linkwire.positions refuses (two vehicles at nearly the same spot, an
    absurd position), naming the vehicles by id."""
    check_positions(pos, source)


def random_positions(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """The seeded square of linkwire.positions.draw_square (the same layout link-sim draws)."""
    return draw_square(count, seed, square_m)



def load_positions(
    path: str | Path, *, count: int | None = None, max_count: int = MAX_FILE_VEHICLES
) -> FloatArray:
    """Read and validate a positions file: at most max_count pairs (exactly count when given),
    checked in that order before their values and spacing."""
    p = Path(path)
    data = read_positions_json(p)
    if len(data) > max_count:
        raise PositionsError(f"positions file {p} has {len(data)} entries, more than the "
                             f"{max_count} vehicles allowed")
    if count is not None and count != len(data):
        raise PositionsError(f"--count {count} does not match the {len(data)} positions in {p}")
    return positions_from_json(data, f"positions file {p}")
