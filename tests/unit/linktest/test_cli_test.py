"""`link-gcs test --connect URL [--count N]`: what it refuses, in one line, before anything
flies (the flight itself: tests/integration/test_scenario_connect.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

import gcs.cli

GOOD = "[fleet]\ncount = 2\n[expect]\nlinked = true\n"


@pytest.mark.parametrize(("extra", "said"), [
    (["--count", "2"], "--count needs --connect URL"),
    (["--connect", "udpin://127.0.0.1:0", "--link-speed", "5"],
     "--link-speed is link-sim's pace; --connect flies in real time"),
    (["--connect", "tcp://:5760"], "--connect: connection URL 'tcp://:5760': tcp needs a host "
     "to connect to"),
    (["--connect", "127.0.0.1:14550"], "--connect: connection URL '127.0.0.1:14550' has no "
     "scheme"),
    (["--connect", "udpin://127.0.0.1:0", "--count", "255"],
     "--count 255: at most 254 vehicles per --connect URL"),
])
def test_connect_and_its_company_are_refused_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], extra: list[str], said: str) -> None:
    scenario = tmp_path / "two.scenario.toml"
    scenario.write_text(GOOD)
    status = gcs.cli.main(["test", str(scenario), "--out", str(tmp_path / "out"), *extra])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and said in err, err
    assert not (tmp_path / "out").exists()  # nothing flew
