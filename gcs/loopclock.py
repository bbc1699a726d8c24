"""The station's wall clock: the running event loop's time.

Outside a scripted test this is `time.monotonic()` (asyncio's default loop clock). On
`linktest`'s virtual clock it is that clock, so the station's wall-time rules (command
retries, stall and silence watchdogs, route take-over) run in the same time as the simulated
fleet in the same loop. Outside a running loop (a constructor, a unit test) it falls back to
`time.monotonic()`.
"""

from __future__ import annotations

import asyncio
import time


def wall_s() -> float:
    """Seconds on the running loop's clock (time.monotonic() outside a loop)."""
    try:
        return asyncio.get_running_loop().time()
    except RuntimeError:
        return time.monotonic()

