"""One start-position rule (linkwire.positions) for link-gcs simulate, link-demo and link-sim:
the same checks, the same seeded square with bounded redraws, duplicates refused in one line
naming the two vehicles (status 2 for the command lines)."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import numpy as np
import pytest

import gcs.cli
import gcs.demo
import vehicle_sim.cli
from gcs.sim import positions as gcs_positions
from linkwire import positions as rule
from linkwire.positions import (
    BY_ROW,
    PositionsError,
    check_positions,
    closest_pair,
    draw_square,
    positions_from_json,
)
from vehicle_sim import positions as sim_positions
from vehicle_sim.udp import FleetServer

DUPLICATES = [[5, 5], [5, 5], [20, 20]]


@pytest.fixture(autouse=True)
def nothing_binds(monkeypatch: pytest.MonkeyPatch) -> None:
    """A refused layout never reaches a socket (reaching one is a test failure)."""

    def refuse(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("the layout was not refused before binding")

    async def refuse_async(*_args: object, **_kwargs: object) -> None:
        refuse()

    monkeypatch.setattr(gcs.cli, "fly_over_mavlink", refuse)
    monkeypatch.setattr(FleetServer, "open", refuse_async)


def one_line(status: int, err: str) -> str:
    assert status == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(("prog", "argv", "needle"), [
    ("link-gcs", ["simulate", "--positions"], "vehicles 1 and 2 start 0.00 m apart"),
    ("link-demo", ["--positions"], "vehicles 1 and 2 start 0.00 m apart"),
    ("link-sim", ["fleet", "--count", "3", "--positions"],
     "rows 0 and 1 (sysids 1 and 2) start 0.00 m apart"),
    ("link-sim", ["vehicle", "--instance", "2", "--positions"],  # not its own row: still refused
     "rows 0 and 1 (sysids 1 and 2) start 0.00 m apart"),
])
def test_every_command_refuses_two_vehicles_on_one_spot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], prog: str, argv: list[str], needle: str
) -> None:
    path = tmp_path / "same-spot.json"
    path.write_text(json.dumps(DUPLICATES))
    main = {"link-gcs": gcs.cli.main, "link-demo": gcs.demo.main,
            "link-sim": vehicle_sim.cli.main}[prog]
    status = main([*argv, str(path)])
    err = one_line(status, capsys.readouterr().err)
    assert needle in err and f"positions file {path}" in err and "0.5 m needed" in err


def test_both_programs_read_one_file_under_one_rule(tmp_path: Path) -> None:
    path = tmp_path / "p.json"
    for content, verdict in ((DUPLICATES, " start 0.00 m apart (at least 0.5 m needed)"),
                             ([[0, 0], [2e5, 0]], " has an absurd position [200000, 0]"),
                             ([[0, 0], [1, True]], " must be [north_m, east_m], got [1, true]")):
        path.write_text(json.dumps(content))
        with pytest.raises(PositionsError) as gcs_err:
            gcs_positions.load_positions(path)
        with pytest.raises(PositionsError) as sim_err:
            sim_positions.fleet_positions(len(content), 0, 1, path)
        # the same verdict, each program naming the vehicles its own way
        for err in (gcs_err, sim_err):
            assert str(err.value).startswith(f"positions file {path}: ") and verdict in str(
                err.value), err.value
    good = [[0, 0], [3, 4], [40, 1]]
    path.write_text(json.dumps(good))
    assert gcs_positions.load_positions(path).tolist() == good
    assert sim_positions.fleet_positions(2, 1, 1, path).tolist() == good[1:]


def test_the_seeded_square_is_one_layout_and_unchanged() -> None:
    """Both programs draw the same layout for a seed, the one the earlier, separate draws
    gave (pinned by its hash)."""
    a = gcs_positions.random_positions(16, 1)
    assert np.array_equal(a, sim_positions.square_positions(16, 1))
    assert np.array_equal(a, sim_positions.fleet_positions(16, 0, 1, None))
    assert np.array_equal(a[4:], sim_positions.fleet_positions(12, 4, 1, None))
    assert hashlib.sha256(a.tobytes()).hexdigest()[:16] == "d6e8d572aadc2227"
    big = draw_square(300, 7)
    assert hashlib.sha256(big.tobytes()).hexdigest()[:16] == "db3f5ac0086dfaaa"
    assert closest_pair(big)[2] >= rule.MIN_START_SEPARATION_M


def test_the_redraws_are_bounded_and_fail_in_one_line() -> None:
    with pytest.raises(PositionsError) as err:
        draw_square(50, 3, square_m=1.0)  # 50 vehicles 0.5 m apart do not fit in 1 m x 1 m
    assert str(err.value) == (f"could not place 50 vehicles 0.5 m apart in the 1 m square in "
                              f"{rule.MAX_REDRAWS} draws (seed 3); give --positions FILE")
    with pytest.raises(PositionsError, match="holds at most 300 vehicles"):
        draw_square(rule.MAX_SQUARE_COUNT + 1, 1)
    with pytest.raises(PositionsError, match="at least 1"):
        sim_positions.fleet_positions(0, 0, 1, None)


@pytest.mark.parametrize(("pos", "needle"), [
    ([[0.0, 0.0], [math.nan, 1.0]], "vehicle 2 has an absurd position [nan, 1]"),
    ([[0.0, 0.0], [1.0, -math.inf]], "vehicle 2 has an absurd position"),
    ([[100_001.0, 0.0]], "more than 100 km from the origin"),
    ([[0.0, 0.0], [0.3, 0.4]], "vehicles 1 and 2 start 0.50 m apart"),  # 0.5 m passes...
    ([[0.0, 0.0], [0.3, 0.39]], "vehicles 1 and 2 start 0.49 m apart"),  # ...0.49 does not
    ([1.0, 2.0], "must have shape (n, 2)"),
])
def test_check_positions(pos: list[list[float]], needle: str) -> None:
    if "0.50 m" in needle:
        check_positions(np.array(pos), "here")
        return
    with pytest.raises(PositionsError) as err:
        check_positions(np.array(pos), "here")
    assert str(err.value).startswith("here: ") and needle in str(err.value)


def test_the_closest_pair_is_found_across_row_blocks() -> None:
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 1e4, size=(4096, 2))
    pos[4000] = pos[17] + [0.1, 0.0]
    i, j, d = closest_pair(pos)
    brute = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(brute, np.inf)
    assert (i, j) == (17, 4000) and d == pytest.approx(float(brute.min()))
    assert closest_pair(pos[:1])[2] == math.inf


@pytest.mark.parametrize(("entries", "needle"), [
    ([[0, 0], [1]], "entry 1 (sysid 2) must be [north_m, east_m], got [1]"),
    ([[0, 0], [False, 1]], "entry 1 (sysid 2) must be"),
    ([[0, 0], [10**400, 0]], "sysid 2 has an absurd position"),
    ([[0, 0], [30, 4], [30.3, 4]], "rows 1 and 2 (sysids 2 and 3) start 0.30 m apart"),
])
def test_entries_by_row(entries: list[object], needle: str) -> None:
    with pytest.raises(PositionsError) as err:
        positions_from_json(entries, "f", BY_ROW)
    assert needle in str(err.value)


def test_deeply_nested_json_is_a_one_line_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.json"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(PositionsError, match="nested too deeply"):
        gcs_positions.load_positions(path)
    with pytest.raises(PositionsError, match="nested too deeply"):
        sim_positions.load_positions(path)
