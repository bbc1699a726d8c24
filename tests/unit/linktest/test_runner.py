"""`linktest.run`: a scripted test's coroutine on a fresh event loop, the virtual clock by
default, the wall clock when asked."""

from __future__ import annotations

import asyncio

import pytest

import linktest
from gcs.loopclock import follows_wall_clock
from linktest.runner import Clock, run


async def loop_and_times() -> tuple[asyncio.AbstractEventLoop, float, float]:
    loop = asyncio.get_running_loop()
    t0 = loop.time()
    await asyncio.sleep(0.0)
    return loop, t0, loop.time()


def test_the_default_clock_is_virtual_and_starts_at_zero() -> None:
    async def main() -> tuple[asyncio.AbstractEventLoop, float]:
        await asyncio.sleep(3600.0)  # an hour, in no wall time
        return asyncio.get_running_loop(), asyncio.get_running_loop().time()

    loop, t_s = run(main())
    assert isinstance(loop, linktest.VirtualTimeLoop) and not follows_wall_clock(loop)
    assert t_s == pytest.approx(3600.0, abs=1e-9)


@pytest.mark.parametrize("clock", [Clock.VIRTUAL, "virtual"])
def test_the_virtual_clock_by_enum_or_name(clock: Clock | str) -> None:
    loop, t0, _ = run(loop_and_times(), clock=clock)
    assert isinstance(loop, linktest.VirtualTimeLoop) and t0 == 0.0


@pytest.mark.parametrize("clock", [Clock.WALL, "wall"])
def test_the_wall_clock_is_asyncios_own_loop(clock: Clock | str) -> None:
    loop, _, _ = run(loop_and_times(), clock=clock)
    assert not isinstance(loop, linktest.VirtualTimeLoop) and follows_wall_clock(loop)


def test_each_run_is_a_fresh_loop_closed_after_it() -> None:
    first, t0, _ = run(loop_and_times())
    second, t1, _ = run(loop_and_times())
    assert first is not second and first.is_closed() and second.is_closed()
    assert t0 == t1 == 0.0  # each virtual clock starts at zero


def test_the_result_comes_back_and_an_exception_goes_through() -> None:
    async def answer() -> int:
        return 42

    async def fail() -> None:
        raise KeyError("sysid 9")

    assert run(answer()) == 42
    with pytest.raises(KeyError, match="sysid 9"):
        run(fail())


def test_an_unknown_clock_is_a_value_error_naming_it() -> None:
    main = loop_and_times()
    try:
        with pytest.raises(ValueError, match="'fast' is not a valid Clock"):
            run(main, clock="fast")
    finally:
        main.close()
