"""The station's wall clock: the running loop's time (a virtual one in scripted tests), and
time.monotonic() outside a loop."""

from __future__ import annotations

import asyncio
import time

import linktest
from gcs.loopclock import follows_wall_clock, wall_s


def test_outside_a_loop_it_is_the_monotonic_clock() -> None:
    before = time.monotonic()
    now = wall_s()
    assert before <= now <= time.monotonic()


def test_inside_a_loop_it_is_that_loops_clock() -> None:
    async def main() -> tuple[float, float, float]:
        loop = asyncio.get_running_loop()
        t0 = wall_s()
        await asyncio.sleep(100.0)  # virtual: no wall time passes
        return t0, wall_s(), loop.time()

    t0, t1, loop_now = linktest.run(main())
    assert (t0, t1) == (0.0, 100.0)  # the virtual clock, not time.monotonic()
    assert t1 == loop_now


def test_asyncios_own_loop_follows_the_wall_clock_a_virtual_one_does_not() -> None:
    class Shifted(asyncio.SelectorEventLoop):
        def time(self) -> float:
            return super().time() + 1.0

    loops = [asyncio.new_event_loop(), linktest.VirtualTimeLoop(), Shifted()]
    try:
        assert [follows_wall_clock(loop) for loop in loops] == [True, False, False]
    finally:
        for loop in loops:
            loop.close()
