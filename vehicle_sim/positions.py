"""Start positions of a fleet: the paper's seeded 100 m x 100 m square, or a JSON file.

Both follow the one rule of `linkwire.positions`, which the ground station uses too: the
square is its `draw_square` (so `link-sim --seed S` and `link-gcs simulate --seed S` start from
the same layout), and a file's entries go through its `positions_from_json` (pairs of finite
numbers within MAX_START_DISTANCE_M, no two closer than MIN_START_SEPARATION_M, the two named
by row and sysid). With --first-instance K, instance k takes row k of the layout of K + N
vehicles, so several fleet processes with one seed split one layout between them.

This module reads the file: a PositionsError (a ValueError, one line naming the file) when it
cannot be read, is larger than MAX_FILE_BYTES, is not UTF-8 JSON, or holds more than
MAX_FILE_ENTRIES pairs or too few for the instances (counted before the values are checked).
"""

from __future__ import annotations

import json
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


def _read_json(path: Path) -> object:
    try:
        with path.open("rb") as f:
            raw = f.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise PositionsError(f"cannot read positions file {path}: "
                             f"{exc.strerror or exc}") from None
    if len(raw) > MAX_FILE_BYTES:
        raise PositionsError(f"positions file {path} is larger than {MAX_FILE_BYTES >> 20} MiB")
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise PositionsError(f"positions file {path} is not UTF-8 text (byte "
                             f"0x{raw[exc.start]:02x} at offset {exc.start})") from None
    except json.JSONDecodeError as exc:
        raise PositionsError(f"positions file {path} is not JSON: {exc}") from None
    except RecursionError:
        raise PositionsError(f"positions file {path} is nested too deeply to be a list of "
                             "pairs") from None


def load_positions(path: Path, first_instance: int = 0, count: int = 1) -> FloatArray:
    """A JSON list of [north_m, east_m] pairs (row k = instance k), enough for the instances
    (counted before the values are checked); every row is checked, not only the instances'."""
    need = first_instance + count
    data = _read_json(path)
    if not isinstance(data, list) or not data:
        raise PositionsError(f"positions file {path} must hold a non-empty JSON array of "
                             "[north_m, east_m] pairs")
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
