"""`link-sim --estimator-noise` and the --gnss-* options: the model they build, their ranges in
--help, bad values in one line with exit status 2 (nothing binds: every case fails first)."""

from __future__ import annotations

import dataclasses

import pytest

from vehicle_sim import cli
from vehicle_sim.estimator import CUSTOM_BASE, PX4_SIH


def model(*argv: str) -> object:
    args = cli.build_parser().parse_args(["fleet", "--count", "2", *argv])
    return cli._estimator(args)


def test_off_by_default() -> None:
    assert model() is None
    assert model("--estimator-noise", "off") is None


def test_the_preset_takes_the_seed_and_the_overrides() -> None:
    assert model("--estimator-noise", "px4-sih", "--seed", "9") == PX4_SIH.with_seed(9)
    m = model("--estimator-noise", "px4-sih", "--gnss-drift-m", "0.8",
              "--gnss-drift-tau-s", "20")
    assert m == dataclasses.replace(PX4_SIH, gnss_drift_m=0.8, gnss_drift_tau_s=20.0)


def test_custom_is_only_what_is_given() -> None:
    m = model("--estimator-noise", "custom", "--gnss-noise-m", "0.3")
    assert m == dataclasses.replace(CUSTOM_BASE, gnss_noise_m=0.3)
    assert CUSTOM_BASE.gnss_drift_m == 0.0 and CUSTOM_BASE.ekf_tau_s == PX4_SIH.ekf_tau_s


@pytest.mark.parametrize(("argv", "needle"), [
    (["--gnss-noise-m", "-1"], "argument --gnss-noise-m: must not be negative, got -1"),
    (["--gnss-drift-m", "nan"], "argument --gnss-drift-m: must be a finite number"),
    (["--gnss-drift-tau-s", "0"], "argument --gnss-drift-tau-s: must be positive, got 0"),
    (["--gnss-drift-tau-s", "0.05"], "argument --gnss-drift-tau-s: must be at least 0.1"),
    (["--estimator-noise", "px4"], "argument --estimator-noise: invalid choice: 'px4'"),
    (["--gnss-drift-m", "1"], "--gnss-drift-m needs --estimator-noise px4-sih or custom"),
])
def test_bad_values_are_one_line_and_exit_status_2(
        argv: list[str], needle: str, capsys: pytest.CaptureFixture[str]) -> None:
    # A port that cannot be bound: reaching the bind would be a different error.
    try:
        status = cli.main(["fleet", "--count", "1", "--bind", "192.0.2.1", *argv])
    except SystemExit as exc:
        status = int(exc.code or 0)
    err = capsys.readouterr().err
    assert status == 2
    assert needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err


def test_help_names_the_options_and_their_ranges(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        cli.main(["fleet", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--estimator-noise {off,px4-sih,rtk,custom}" in out
    assert "--gnss-noise-m M" in out and "(0 to 100 m, default the preset's)" in out
    assert "--gnss-drift-tau-s S" in out and "(0.1 to 3600 s, default the preset's)" in out
