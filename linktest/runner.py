"""`run(main, clock=...)`: a scripted test's coroutine on the virtual or the wall clock."""

from __future__ import annotations

import asyncio
import enum
from collections.abc import Coroutine
from typing import Any, TypeVar

from linktest.virtual_loop import VirtualTimeLoop

T = TypeVar("T")


class Clock(enum.Enum):
    VIRTUAL = "virtual"  # time moves when every task waits: deterministic, as fast as the CPU
    WALL = "wall"  # the machine's clock (real vehicles, SITL, or a fleet at speed X)


def run(main: Coroutine[Any, Any, T], clock: Clock | str = Clock.VIRTUAL) -> T:
    """`asyncio.run(main)`, on the virtual clock by default."""
    chosen = Clock(clock)
    factory = VirtualTimeLoop if chosen is Clock.VIRTUAL else None
    with asyncio.Runner(loop_factory=factory) as runner:
        return runner.run(main)
