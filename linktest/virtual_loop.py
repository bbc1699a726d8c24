"""An asyncio event loop on a virtual clock: time advances only when every task waits.

`VirtualTimeLoop.time()` is a counter, not the wall clock. Each turn of the loop first polls
the sockets without waiting; when nothing is ready and the next thing to do is a timer (a
`sleep`, a `call_later`), the counter jumps to that timer instead of the loop sleeping. So a
mission takes as long as the CPU needs to compute it, and a busy machine changes how long a
test takes, never what happens in it: the station, every autopilot and the world read one
clock, `loop.time()` (the station through `gcs.loopclock`, link-sim's pacing directly).

What could still make a turn depend on the machine is a datagram in flight: on loopback the
kernel normally queues it at the receiver before `sendto` returns, but a loaded machine may
hand delivery to a kernel thread. So every datagram endpoint the loop creates is counted (the
`DatagramLedger`): a datagram sent to one of this loop's own sockets is in flight until that
socket receives it, and the clock does not move while one is (the loop waits on the wall
clock for it, up to `SETTLE_WALL_S`; a datagram the kernel dropped is then written off and
counted in `ledger.written_off`). Work handed to threads (`run_in_executor`,
`asyncio.to_thread`) holds the clock the same way until it returns. Anything else that
happens outside the loop (another process, real SITL) is not waited for: with real vehicles,
run on the wall clock (`clock="wall"`).

Why not `looptime` (a pytest plugin that fast-forwards loop time): it fast-forwards the same
way, but knows nothing of datagrams in flight, is tied to pytest's fixtures, and `link-gcs
test` runs scenarios outside pytest; a loop of our own is ~150 lines (docs/scripted-tests.md).
"""

from __future__ import annotations

import asyncio
import selectors
import socket
import time
from collections.abc import Callable
from concurrent.futures import Future as ConcurrentFuture
from typing import Any, TypeVar

T = TypeVar("T")

#: How long (wall s) the clock waits for a datagram in flight before writing it off.
SETTLE_WALL_S = 0.5
#: The poll while a datagram or a thread's work is pending (wall s).
_POLL_WALL_S = 0.002

Address = tuple[Any, ...]


def _key(address: Any) -> tuple[str, int] | None:
    if isinstance(address, tuple) and len(address) >= 2:
        host = "127.0.0.1" if address[0] in ("localhost", "0.0.0.0") else str(address[0])
        return host, int(address[1])
    return None


class DatagramLedger:
    """Datagrams sent to this loop's own sockets and not yet received by them."""

    def __init__(self) -> None:
        self.bound: set[tuple[str, int]] = set()
        self.in_flight: dict[tuple[str, int], int] = {}
        self.sent = 0
        self.received = 0
        self.written_off = 0

    def bind(self, address: Any) -> None:
        key = _key(address)
        if key is not None:
            self.bound.add(key)

    def unbind(self, address: Any) -> None:
        key = _key(address)
        if key is None:
            return
        self.bound.discard(key)
        self.written_off += self.in_flight.pop(key, 0)

    def on_sent(self, destination: Any) -> None:
        key = _key(destination)
        if key is not None and key in self.bound:
            self.in_flight[key] = self.in_flight.get(key, 0) + 1
            self.sent += 1

    def on_received(self, local: tuple[str, int] | None) -> None:
        if local is None:
            return
        n = self.in_flight.get(local, 0)
        if n > 0:
            self.received += 1
            if n == 1:
                del self.in_flight[local]
            else:
                self.in_flight[local] = n - 1

    @property
    def pending(self) -> int:
        return sum(self.in_flight.values())

    def write_off(self) -> None:
        self.written_off += self.pending
        self.in_flight.clear()


class _CountingProtocol(asyncio.DatagramProtocol):
    """Forwards every callback to the endpoint's own protocol, counting what it receives."""

    def __init__(self, inner: asyncio.BaseProtocol, ledger: DatagramLedger,
                 local: tuple[str, int] | None) -> None:
        self.inner = inner
        self.ledger = ledger
        self.local = local

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.inner.connection_made(transport)

    def connection_lost(self, exc: Exception | None) -> None:
        if self.local is not None:
            self.ledger.unbind(self.local)
        self.inner.connection_lost(exc)

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.ledger.on_received(self.local)
        self.inner.datagram_received(data, addr)  # type: ignore[attr-defined]

    def error_received(self, exc: Exception) -> None:
        self.inner.error_received(exc)  # type: ignore[attr-defined]

    def pause_writing(self) -> None:
        self.inner.pause_writing()

    def resume_writing(self) -> None:
        self.inner.resume_writing()


class _FastForwardSelector(selectors.BaseSelector):
    """The loop's selector: polls without waiting, and where the loop would sleep until its
    next timer, moves the virtual clock there instead."""

    def __init__(self, inner: selectors.BaseSelector, loop: VirtualTimeLoop) -> None:
        self.inner = inner
        self.loop = loop

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self.inner.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self.inner.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self.inner.modify(fileobj, events, data)

    def get_key(self, fileobj: Any) -> selectors.SelectorKey:
        return self.inner.get_key(fileobj)

    def get_map(self) -> Any:
        return self.inner.get_map()

    def close(self) -> None:
        self.inner.close()

    def select(self, timeout: float | None = None) -> list[tuple[selectors.SelectorKey, int]]:
        events = self.inner.select(0)
        if events or timeout == 0:
            return events
        loop = self.loop
        settle_end = time.monotonic() + SETTLE_WALL_S
        while loop.ledger.pending or loop.threads_pending:
            events = self.inner.select(_POLL_WALL_S)
            if events:
                return events
            if loop.ledger.pending and time.monotonic() > settle_end and not \
                    loop.threads_pending:
                loop.ledger.write_off()  # the kernel dropped it: nothing will come
        if timeout is None:
            return self.inner.select(None)  # nothing scheduled: only the outside can wake us
        loop.advance(timeout)
        return []


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """A selector event loop whose `time()` advances only when every task waits."""

    def __init__(self) -> None:
        super().__init__()
        # A fixed epoch, not time.monotonic(): the clock's float spacing (and so every
        # rounding of a deadline or a tick) must not depend on how long the machine has
        # been up. From uptime 2^14 s on, a monotonic start made `until` spin forever and
        # changed the 16-vehicle run's events.
        self._now_s = 0.0
        self.ledger = DatagramLedger()
        self.threads_pending = 0
        self._selector: selectors.BaseSelector = _FastForwardSelector(self._selector, self)
        self.wall_start_s = time.perf_counter()

    def time(self) -> float:
        return self._now_s

    def advance(self, seconds: float) -> None:
        """Move the clock on (the selector does, when every task waits)."""
        if seconds > 0:
            self._now_s += seconds

    @property
    def virtual_elapsed_s(self) -> float:
        return self._now_s

    async def create_datagram_endpoint(  # type: ignore[override]
        self, protocol_factory: Callable[[], asyncio.BaseProtocol], *args: Any, **kwargs: Any,
    ) -> tuple[asyncio.DatagramTransport, asyncio.BaseProtocol]:
        transport, protocol = await super().create_datagram_endpoint(
            protocol_factory, *args, **kwargs)
        sock = transport.get_extra_info("socket")
        local = None
        if sock is not None and sock.family == socket.AF_INET:
            local = _key(sock.getsockname())
        ledger = self.ledger
        if local is not None:
            ledger.bind(local)
        transport.set_protocol(_CountingProtocol(protocol, ledger, local))
        plain_sendto = transport.sendto

        def sendto(data: Any, addr: Any = None) -> None:
            plain_sendto(data, addr)
            ledger.on_sent(addr if addr is not None else transport.get_extra_info("peername"))

        transport.sendto = sendto  # type: ignore[method-assign]
        return transport, protocol

    def run_in_executor(  # type: ignore[override]
        self, executor: Any, func: Callable[..., T], *args: Any,
    ) -> asyncio.Future[T]:
        self.threads_pending += 1
        future = super().run_in_executor(executor, func, *args)

        def done(_f: asyncio.Future[T] | ConcurrentFuture[T]) -> None:
            self.threads_pending -= 1

        future.add_done_callback(done)
        return future
