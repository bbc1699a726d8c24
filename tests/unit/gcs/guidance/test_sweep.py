"""Linking on estimated positions (docs/estimators.md): the options are off by default (the
paper's law, unchanged) and each does what it says, on the sans-I/O controller and the pure
guidance: the approach floor, the proximity distance from the estimate's noise, and linking
on the latch's capture instead of an estimated distance."""

from __future__ import annotations

import argparse
import math
from dataclasses import replace

import numpy as np
import pytest

from gcs.cli_base import EXIT_USAGE, UserError
from gcs.cli_options import build_parser, guidance_from
from gcs.guidance import GuidanceParams, velocity_command
from gcs.guidance.sweep import sweep_offset
from gcs.mission import LinkingController
from gcs.mission.events import PairLinked

PAPER_KEYS = {"Wa", "Wr", "Wf", "K", "delta", "speed_limit_m_s"}


def test_the_options_are_off_by_default() -> None:
    p = GuidanceParams()
    assert (p.approach_floor_m_s, p.position_sigma_m, p.link_on) == (None, None, "distance")
    assert p.link_distance_m == p.delta == 0.05
    assert set(p.as_dict()) == PAPER_KEYS  # summary.json records what it did before
    assert GuidanceParams(**p.as_dict()) == p
    on = GuidanceParams(approach_floor_m_s=0.1, link_on="latch")
    assert GuidanceParams(**on.as_dict()) == on
    args = build_parser().parse_args(["run", "--count", "2"])
    assert guidance_from(args) == GuidanceParams(speed_limit_m_s=5.0)
    args = build_parser().parse_args(["simulate"])
    assert guidance_from(args) == GuidanceParams()


@pytest.mark.parametrize("bad", [
    {"approach_floor_m_s": 0.0}, {"approach_floor_m_s": math.inf}, {"position_sigma_m": -1.0},
    {"proximity_sigmas": 0.0}, {"link_on": "hope"}])
def test_bad_values_are_refused(bad: dict[str, object]) -> None:
    with pytest.raises(ValueError):
        GuidanceParams(**bad)  # type: ignore[arg-type]


def refusal(parser: argparse.ArgumentParser, argv: list[str],
            capsys: pytest.CaptureFixture[str]) -> str:
    """The one error line the parser exits with (status 2: a usage error)."""
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(argv)
    assert exit_.value.code == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


def test_the_command_line_options_parse_and_check(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    args = parser.parse_args(["run", "--count", "4", "--link-on", "latch",
                              "--approach-floor-m-s", "0.1", "--delta-from-noise", "0.59",
                              "--proximity-sigmas", "1.5"])
    p = guidance_from(args)
    assert (p.link_on, p.approach_floor_m_s, p.position_sigma_m) == ("latch", 0.1, 0.59)
    assert p.link_distance_m == pytest.approx(1.5 * math.sqrt(2) * 0.59)
    with pytest.raises(UserError, match="--proximity-sigmas needs --delta-from-noise"):
        guidance_from(parser.parse_args(["run", "--count", "2", "--proximity-sigmas", "3"]))
    for bad, says in (
            (["--approach-floor-m-s", "0"],
             "argument --approach-floor-m-s: must be positive, got 0 (allowed: 0.01 to 5 m/s)"),
            (["--delta-from-noise", "1000"],
             "argument --delta-from-noise: must be at most 100, got 1000 "
             "(allowed: 0.001 to 100 m)"),
            (["--link-on", "hope"], "argument --link-on: invalid choice: 'hope'")):
        assert says in refusal(parser, ["run", "--count", "2", *bad], capsys)
    # In process there is no latch to report a capture: simulate has no --link-on.
    assert "unrecognized arguments: --link-on latch" in refusal(
        parser, ["simulate", "--link-on", "latch"], capsys)
    with pytest.raises(SystemExit) as exit_:
        parser.parse_args(["run", "--help"])
    assert exit_.value.code == 0
    helptext = " ".join(capsys.readouterr().out.split())
    for needle in ("--link-on {distance,latch}", "0.01 to 5 m/s, default off",
                   "0.001 to 100 m, default off", "0.1 to 10, default 2"):
        assert needle in helptext, needle


def test_the_floor_keeps_a_far_pair_closing_and_leaves_the_rest() -> None:
    pos = np.array([[0.0, 0.0], [0.4, 0.0], [0.02, 30.0], [0.0, 30.0], [60.0, 60.0]])
    mates = np.array([1, 0, 3, 2, -1])
    base = GuidanceParams(Wr=0.0, Wf=0.0)  # the attraction alone
    law = velocity_command(pos, mates, base)
    floored = velocity_command(pos, mates, replace(base, approach_floor_m_s=0.2))
    # 0.4 m apart the law asks ~0.04 m/s; the floor raises it to 0.2, the direction kept.
    assert np.linalg.norm(law[0]) < 0.05
    assert np.linalg.norm(floored[:2], axis=1) == pytest.approx([0.2, 0.2])
    cos = floored[0] @ law[0] / np.linalg.norm(floored[0]) / np.linalg.norm(law[0])
    assert cos == pytest.approx(1.0)
    # Within delta (2 cm), and without a mate, the paper's law as it is.
    np.testing.assert_array_equal(floored[2:], law[2:])
    # The speed limit still has the last word.
    both = velocity_command(pos, mates, replace(base, approach_floor_m_s=0.2,
                                                speed_limit_m_s=0.1))
    assert np.linalg.norm(both[:2], axis=1) == pytest.approx([0.1, 0.1])


def test_the_floor_closes_a_pair_faster_than_the_law() -> None:
    def time_to_link(params: GuidanceParams) -> float:
        pos, mates, t, dt = np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([1, 0]), 0.0, 0.05
        while np.linalg.norm(pos[0] - pos[1]) > params.delta:
            pos = pos + dt * velocity_command(pos, mates, params)
            t += dt
        return t

    assert time_to_link(GuidanceParams(approach_floor_m_s=0.1)) < 0.6 * time_to_link(
        GuidanceParams())


def _pair_controller(params: GuidanceParams) -> LinkingController:
    ctrl = LinkingController([1, 2], params)
    ctrl.await_latches = True  # as the MAVLink runner sets it
    return ctrl


def _linked(out_events: list[object]) -> list[PairLinked]:
    return [e for e in out_events if isinstance(e, PairLinked)]


def test_delta_from_noise_declares_a_pair_close_at_k_sigmas() -> None:
    params = GuidanceParams(position_sigma_m=0.5)  # 2 x sqrt(2) x 0.5 = 1.41 m
    ctrl = _pair_controller(params)
    out = ctrl.tick(0.0, np.array([[0.0, 0.0], [1.5, 0.0]]))
    assert not _linked(out.events) and not out.latch_requests
    out = ctrl.tick(0.05, np.array([[0.0, 0.0], [1.4, 0.0]]))
    assert [e.distance_m for e in _linked(out.events)] == [1.4]
    assert out.latch_requests == [((1,), (2,))]
    # Off: 1.4 m is nothing to the paper's delta.
    ctrl = _pair_controller(GuidanceParams())
    assert not _linked(ctrl.tick(0.0, np.array([[0.0, 0.0], [1.4, 0.0]])).events)


def test_link_on_latch_arms_at_the_link_distance_and_links_on_the_capture_only() -> None:
    ctrl = _pair_controller(GuidanceParams(link_on="latch"))
    far, dip = np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([[0.0, 0.0], [0.03, 0.0]])
    assert not ctrl.tick(0.0, far).latch_requests
    out = ctrl.tick(0.05, dip)  # an estimated dip below delta: the latch is armed, no link
    assert out.latch_requests == [((1,), (2,))] and not _linked(out.events)
    out = ctrl.tick(0.10, far)
    assert not out.latch_requests and not _linked(out.events)  # armed once
    assert ctrl.tick(0.15, dip).latch_requests == []
    assert ctrl.plan.linked == set() and not ctrl.finished
    assert np.linalg.norm(ctrl.tick(0.2, far).vel_cmd_ne_m_s[0]) > 0  # still pulled in
    ctrl.latch_engaged((1,), (2,))  # the latch caught the true pair
    ctrl.latch_settled((1,), (2,))
    out = ctrl.tick(0.25, far)  # wherever the estimates say they are
    linked = _linked(out.events)
    assert [(e.by, e.distance_m) for e in linked] == [("latch", 1.0)]
    assert ctrl.finished and ctrl.phase_durations_s == [0.25]


def test_link_on_latch_without_a_latch_links_by_distance() -> None:
    ctrl = _pair_controller(GuidanceParams(link_on="latch"))
    out = ctrl.tick(0.0, np.array([[0.0, 0.0], [0.04, 0.0]]))
    assert out.latch_requests and not _linked(out.events)
    ctrl.latch_settled((1,), (2,))  # UNSUPPORTED: a virtual link
    assert not _linked(ctrl.tick(0.05, np.array([[0.0, 0.0], [0.3, 0.0]])).events)
    out = ctrl.tick(0.10, np.array([[0.0, 0.0], [0.05, 0.0]]))
    assert [e.by for e in _linked(out.events)] == ["distance"] and ctrl.finished


def test_link_on_distance_is_the_paper_rule_tick_for_tick() -> None:
    rng = np.random.default_rng(3)
    start = rng.uniform(0, 40, size=(6, 2))
    a = LinkingController(range(1, 7), GuidanceParams(speed_limit_m_s=5.0))
    b = LinkingController(range(1, 7), GuidanceParams(speed_limit_m_s=5.0, link_on="distance"))
    pa, pb = start.copy(), start.copy()
    for k in range(4000):
        oa, ob = a.tick(k * 0.05, pa), b.tick(k * 0.05, pb)
        np.testing.assert_array_equal(oa.vel_cmd_ne_m_s, ob.vel_cmd_ne_m_s)
        assert [e.to_json() for e in oa.events] == [e.to_json() for e in ob.events]
        pa, pb = pa + 0.05 * oa.vel_cmd_ne_m_s, pb + 0.05 * ob.vel_cmd_ne_m_s
        if a.finished:
            break
    assert a.finished and b.finished


def test_the_sweep_spirals_out_to_its_radius_and_back_with_turns_closer_than_the_capture() -> None:
    t = np.arange(0.0, 200.0, 0.05)
    q = np.array([sweep_offset(float(x), 1.0, 1.0)[0] for x in t])
    r = np.hypot(q[:, 0], q[:, 1])
    assert r.max() == pytest.approx(1.0, abs=0.01) and r[0] == 0.0
    assert r.min() < 0.05 and np.argmax(r) < len(r) - 1  # out and back in
    speed = np.hypot(*np.diff(q, axis=0).T) / 0.05
    assert np.median(speed) == pytest.approx(1.0, rel=0.05)
    # Every point of the disk is passed within 0.10 m (link-sim's capture distance).
    rng = np.random.default_rng(1)
    for point in rng.uniform(-0.7, 0.7, size=(50, 2)):
        assert np.hypot(*(q - point).T).min() < 0.10
    with pytest.raises(ValueError):
        sweep_offset(0.0, 0.0, 1.0)


def test_the_sweep_flies_an_armed_pair_of_vehicles_along_the_spiral_only() -> None:
    params = GuidanceParams(link_on="latch", sweep_m_s=0.5)
    with pytest.raises(ValueError, match="link_on"):
        GuidanceParams(sweep_m_s=0.5)
    ctrl = _pair_controller(params)
    law = _pair_controller(GuidanceParams(link_on="latch"))
    far, near = np.array([[0.0, 0.0], [2.0, 0.0]]), np.array([[0.0, 0.0], [0.04, 0.0]])
    np.testing.assert_array_equal(ctrl.tick(0.0, far).vel_cmd_ne_m_s,
                                  law.tick(0.0, far).vel_cmd_ne_m_s)  # not armed: the law
    assert ctrl.tick(0.05, near).latch_requests  # armed: the sweep from the next tick on
    law.tick(0.05, near)
    cmd = ctrl.tick(5.0, near).vel_cmd_ne_m_s
    assert not np.allclose(cmd, law.tick(5.0, near).vel_cmd_ne_m_s)
    np.testing.assert_allclose(cmd[0] + cmd[1], 0.0, atol=1e-12)  # the pair's mean kept
    assert np.hypot(*(cmd[0] - cmd[1])) <= 2 * 0.5 + 1e-9  # bounded relative speed
    ctrl.latch_engaged((1,), (2,))
    assert ctrl.tick(5.05, near).events and ctrl.finished


def test_link_on_latch_asks_an_ensemble_pair_again_every_few_seconds() -> None:
    ctrl = LinkingController([1, 2, 3, 4], GuidanceParams(link_on="latch"))
    ctrl.await_latches = True
    pos = np.array([[0.0, 0.0], [0.02, 0.0], [30.0, 0.0], [30.02, 0.0]])
    ctrl.tick(0.0, pos)
    ctrl.latch_engaged((1,), (2,))
    ctrl.latch_engaged((3,), (4,))
    assert ctrl.tick(0.05, pos).events  # phase 1 done, phase 2 pairs [1, 2] with [3, 4]
    together = np.array([[0.0, 0.0], [0.02, 0.0], [0.01, 0.03], [0.03, 0.03]])
    requests = [(t, ctrl.tick(t, together).latch_requests) for t in np.arange(0.1, 12.0, 0.05)]
    asked = [round(t, 2) for t, r in requests if r]
    assert asked == [0.1, 5.1, 10.1], asked
    assert not ctrl.finished
