"""linktest's exceptions for a test's mistakes: what they are (RuntimeErrors, exported by
`linktest`), and the one line each says where linktest raises them. A SimFleet's sockets are
loopback ones; no Mission here gets as far as starting its station."""

from __future__ import annotations

from pathlib import Path

import pytest

import linktest
from linktest.errors import FleetInUseError, NotEnteredError


def test_they_are_runtime_errors_of_their_own_exported_by_linktest() -> None:
    assert linktest.NotEnteredError is NotEnteredError
    assert linktest.FleetInUseError is FleetInUseError
    assert {"NotEnteredError", "FleetInUseError"} <= set(linktest.__all__)
    for error in (NotEnteredError, FleetInUseError):
        assert issubclass(error, RuntimeError)
    assert not issubclass(FleetInUseError, NotEnteredError)
    assert not issubclass(NotEnteredError, FleetInUseError)


def test_a_mission_on_a_fleet_another_mission_flies_is_fleet_in_use(tmp_path: Path) -> None:
    async def main() -> str:
        async with linktest.SimFleet(count=2) as fleet:
            fleet.flown_by = tmp_path / "first"  # as the first Mission sets it
            with pytest.raises(FleetInUseError) as exc:
                async with linktest.Mission(fleet, out_dir=tmp_path / "second"):
                    pass
            return str(exc.value)

    said = linktest.run(main())
    assert said == (f"this SimFleet is flown by the Mission writing to {tmp_path / 'first'}: "
                    "leave that Mission's `async with` before entering another (missions in "
                    "turn), or give each Mission a SimFleet of its own")
    assert not (tmp_path / "second").exists()  # refused before anything was written


def test_a_mission_on_a_fleet_not_entered_is_not_entered(tmp_path: Path) -> None:
    fleet = linktest.SimFleet(count=2)

    async def main() -> None:
        async with linktest.Mission(fleet, out_dir=tmp_path / "run"):
            pass

    with pytest.raises(NotEnteredError) as exc:
        linktest.run(main())
    assert str(exc.value).startswith(f"Mission(out_dir={str(tmp_path / 'run')!r}): the SimFleet "
                                     "is not started: enter it first (`async with SimFleet(")
    assert not (tmp_path / "run").exists()


def test_a_fleet_entered_a_second_time_is_not_entered() -> None:
    async def main() -> str:
        fleet = linktest.SimFleet(count=2)
        async with fleet:
            pass
        with pytest.raises(NotEnteredError) as exc:
            async with fleet:
                pass
        return str(exc.value)

    assert linktest.run(main()) == ("this SimFleet is closed: a SimFleet opens once, make a new "
                                    "one for another `async with`")
