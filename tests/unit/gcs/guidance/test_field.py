"""Eq. 11-15: the potential, its gradient and the velocity command, against the paper."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.cli_options import build_parser
from gcs.guidance import (
    NO_MATE,
    GuidanceParams,
    potential,
    potential_gradient,
    select_mates,
    velocity_command,
)
from gcs.guidance.params import RANGES
from gcs.guidance.reference import gradient_literal

PARAMS = GuidanceParams()


def random_config(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n agents in a 100 m square, at least 1 m apart, mates from Algorithm 1."""
    while True:
        pos = rng.uniform(0, 100, (n, 2))
        d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        if d.min() > 1.0:
            return pos, select_mates(pos)


def test_eq11_attraction_alone() -> None:
    pos = np.array([[0.0, 0.0], [3.0, 4.0]])
    mates = np.array([1, 0])
    v = potential(pos, mates, GuidanceParams(Wr=0.0, Wf=0.0))
    assert v == pytest.approx([0.5 * 25, 0.5 * 25])


def test_eq12_repulsion_sums_over_obstacles_not_the_mate() -> None:
    # Agent 0's mate is 1; agents 2 and 3 are its obstacles at 2 m and 4 m.
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0], [0.0, -4.0]])
    mates = np.array([1, 0, 3, 2])
    v = potential(pos, mates, GuidanceParams(Wa=0.0, Wf=0.0, Wr=500.0))
    assert v[0] == pytest.approx(0.5 * 500 * (1 / 4 + 1 / 16))


def test_eq13_flock_centring() -> None:
    pos = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    mates = np.array([NO_MATE, NO_MATE, NO_MATE])
    v = potential(pos, mates, GuidanceParams(Wa=0.0, Wr=0.0, Wf=0.5))
    assert v == pytest.approx([0.25 * 100, 0.0, 0.25 * 100])


@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 16, 33])
def test_eq15_gradient_matches_central_differences_with_c_fixed(n: int) -> None:
    rng = np.random.default_rng(100 + n)
    for _ in range(5):
        pos, mates = random_config(rng, n)
        centre = pos.mean(axis=0)
        grad = potential_gradient(pos, mates, PARAMS)
        h = 1e-5
        numeric = np.zeros_like(pos)
        for i in range(n):
            for axis in range(2):
                plus, minus = pos.copy(), pos.copy()
                plus[i, axis] += h
                minus[i, axis] -= h
                v_plus = potential(plus, mates, PARAMS, centre_ne_m=centre)[i]
                v_minus = potential(minus, mates, PARAMS, centre_ne_m=centre)[i]
                numeric[i, axis] = (v_plus - v_minus) / (2 * h)
        np.testing.assert_allclose(grad, numeric, rtol=1e-6, atol=1e-6)


def test_eq15_ignores_the_motion_of_the_centre_as_the_paper_does() -> None:
    """With c recomputed, the true gradient of V3 is Wf (r_i - c)(1 - 1/n): eq. 15 drops 1/n."""
    rng = np.random.default_rng(7)
    pos, mates = random_config(rng, 4)
    params = GuidanceParams(Wa=0.0, Wr=0.0, Wf=0.5)
    h = 1e-6
    plus, minus = pos.copy(), pos.copy()
    plus[0, 0] += h
    minus[0, 0] -= h
    true = (potential(plus, mates, params)[0] - potential(minus, mates, params)[0]) / (2 * h)
    eq15 = potential_gradient(pos, mates, params)[0, 0]
    assert true == pytest.approx(eq15 * (1 - 1 / 4), rel=1e-6)


@pytest.mark.parametrize("n", [1, 2, 3, 7, 16, 64])
def test_vectorised_gradient_equals_literal_eq15(n: int) -> None:
    rng = np.random.default_rng(n)
    pos, mates = random_config(rng, n)
    np.testing.assert_allclose(
        potential_gradient(pos, mates, PARAMS), gradient_literal(pos, mates, PARAMS),
        rtol=1e-10, atol=1e-12,
    )


def test_eq14_velocity_is_minus_k_times_gradient() -> None:
    rng = np.random.default_rng(3)
    pos, mates = random_config(rng, 9)
    for K in (0.1, 0.37, 2.0):
        params = GuidanceParams(K=K)
        np.testing.assert_allclose(
            velocity_command(pos, mates, params), -K * potential_gradient(pos, mates, params)
        )


def test_speed_limit_extension_keeps_direction() -> None:
    rng = np.random.default_rng(4)
    pos, mates = random_config(rng, 6)
    free = velocity_command(pos, mates, PARAMS)
    capped = velocity_command(pos, mates, GuidanceParams(speed_limit_m_s=0.5))
    speeds = np.linalg.norm(capped, axis=1)
    assert np.all(speeds <= 0.5 + 1e-12)
    free_speeds = np.linalg.norm(free, axis=1)
    unit_free = free / free_speeds[:, None]
    unit_capped = capped / speeds[:, None]
    np.testing.assert_allclose(unit_free, unit_capped, atol=1e-12)
    slow = free_speeds <= 0.5
    np.testing.assert_allclose(capped[slow], free[slow])


def test_single_agent_has_zero_potential_and_command() -> None:
    pos = np.array([[12.0, -3.0]])
    mates = select_mates(pos)
    assert mates.tolist() == [NO_MATE]
    assert potential(pos, mates, PARAMS) == pytest.approx([0.0])
    assert np.all(velocity_command(pos, mates, PARAMS) == 0.0)


def test_unmated_agent_is_repelled_by_everyone_and_centred() -> None:
    pos = np.array([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    mates = select_mates(pos)
    assert mates.tolist() == [1, 0, NO_MATE]
    grad = potential_gradient(pos, mates, PARAMS)
    c = pos.mean(axis=0)
    expected = PARAMS.Wf * (pos[2] - c) - PARAMS.Wr * (
        (pos[2] - pos[0]) / 100.0**2 + (pos[2] - pos[1]) / 81.0**2
    )
    np.testing.assert_allclose(grad[2], expected)


def test_mated_pair_attracts_along_the_line_between_them() -> None:
    pos = np.array([[0.0, 0.0], [0.0, 10.0]])
    v = velocity_command(pos, select_mates(pos), PARAMS)
    assert v[0, 1] > 0 and v[1, 1] < 0
    assert v[:, 0] == pytest.approx([0.0, 0.0])


def test_bad_shapes_are_refused() -> None:
    with pytest.raises(ValueError, match="shape"):
        potential(np.zeros((3, 3)), np.array([1, 0, -1]), PARAMS)
    with pytest.raises(ValueError, match="mates"):
        potential(np.zeros((3, 2)), np.array([1, 0]), PARAMS)
    with pytest.raises(ValueError, match="indices"):
        potential(np.zeros((2, 2)), np.array([5, 0]), PARAMS)


@pytest.mark.parametrize(
    ("field", "value"),
    [("Wa", -1.0), ("Wr", -0.1), ("Wf", float("nan")), ("K", 0.0), ("delta", -0.05),
     ("speed_limit_m_s", 0.0), ("K", float("inf"))],
)
def test_params_validate_themselves(field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        GuidanceParams(**{field: value})


def test_params_defaults_are_table_1() -> None:
    p = GuidanceParams()
    assert (p.Wa, p.Wr, p.Wf, p.K, p.delta) == (1.0, 500.0, 0.5, 0.1, 0.05)
    assert p.speed_limit_m_s is None


@pytest.mark.parametrize("name", sorted(RANGES))
def test_params_take_the_ranges_the_command_line_takes(
        name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """One table: GuidanceParams refuses just outside each range and takes its ends, and the
    command line's type of that option is the same range."""
    allowed = RANGES[name]
    extra = {"link_on": "latch"} if name == "sweep_m_s" else {}
    GuidanceParams(**{name: allowed.hi, **extra})
    if not allowed.lo_open:
        GuidanceParams(**{name: allowed.lo, **extra})
    for outside in (allowed.hi * 1.001, allowed.lo - 1e-6 if allowed.lo else -1e-6, math.nan):
        with pytest.raises(ValueError, match=f"guidance parameter {name} must"):
            GuidanceParams(**{name: outside, **extra})
    option = {"Wa": "--wa", "Wr": "--wr", "Wf": "--wf", "K": "--k-gain", "delta": "--delta-m",
              "speed_limit_m_s": "--max-speed-m-s", "approach_floor_m_s": "--approach-floor-m-s",
              "position_sigma_m": "--delta-from-noise", "proximity_sigmas": "--proximity-sigmas",
              "sweep_m_s": "--sweep-m-s"}[name]
    parser = build_parser()
    run = ["run", "--count", "2", "--link-on", "latch"]
    parser.parse_args([*run, option, repr(allowed.hi)])
    with pytest.raises(SystemExit):
        parser.parse_args([*run, option, repr(allowed.hi * 1.001)])
    capsys.readouterr()
