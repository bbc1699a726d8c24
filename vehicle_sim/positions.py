"""Start positions of a fleet: the paper's seeded 100 m x 100 m square, or a JSON file.

Both follow the one rule of `linkwire.positions`, which the ground station uses too: the
square is its `draw_square` (so `link-sim --seed S` and `link-gcs simulate --seed S` start from
the same layout), and a file's entries go through its `positions_from_json` (pairs of finite
numbers within MAX_START_DISTANCE_M, no two closer than MIN_START_SEPARATION_M, the two named
by row and sysid). With --first-instance K, instance k takes row k of the layout of K + N
vehicles, so several fleet processes with one seed split one layout between them.

A file is read by `linkwire.positions.read_positions_json` (a PositionsError, a ValueError,
one line naming the file, when it cannot be read, is larger than MAX_FILE_BYTES or is not
UTF-8 JSON); this module refuses more than MAX_FILE_ENTRIES pairs or too few for the
instances (counted before the values are checked).
"""

from __future__ import annotations

from pathlib import Path

from linkwire.positions import (
    BY_ROW,
    MAX_FILE_BYTES,
    MAX_FILE_ENTRIES,
    MIN_START_SEPARATION_M,
    START_SQUARE_M,
    FloatArray,
    PositionsError,
    draw_square,
    positions_from_json,
    read_positions_json,
)

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_FILE_ENTRIES",
    "MIN_START_SEPARATION_M",
    "START_SQUARE_M",
    "PositionsError",
    "fleet_positions",
    "load_positions",
    "square_positions",
]


def square_positions(count: int, seed: int, square_m: float = START_SQUARE_M) -> FloatArray:
    """The seeded square of linkwire.positions.draw_square."""
    return draw_square(count, seed, square_m)



def load_positions(path: Path, first_instance: int = 0, count: int = 1) -> FloatArray:
    """A JSON list of [north_m, east_m] pairs (row k = instance k), enough for the instances
    (counted before the values are checked); every row is checked, not only the instances'."""
    need = first_instance + count
    data = read_positions_json(path)
    if len(data) > MAX_FILE_ENTRIES:
        raise PositionsError(f"positions file {path} has {len(data)} entries, more than "
                             f"{MAX_FILE_ENTRIES}")
    if len(data) < need:
        raise PositionsError(f"positions file {path} has {len(data)} entries; instances "
                             f"{first_instance}..{need - 1} need {need}")
    return positions_from_json(data, f"positions file {path}", BY_ROW)


def fleet_positions(
    count: int, first_instance: int, seed: int, positions_file: Path | None
) -> FloatArray:
    """The start positions of instances first_instance .. first_instance + count - 1."""
    if count < 1:
        raise PositionsError(f"--count must be at least 1, got {count}")
    if positions_file is None:
        return square_positions(first_instance + count, seed)[first_instance:]
    pos = load_positions(positions_file, first_instance, count)
    return pos[first_instance:first_instance + count]
