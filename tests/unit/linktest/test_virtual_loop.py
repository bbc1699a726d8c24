"""The virtual clock (linktest.virtual_loop): time moves only when every task waits, never
while a datagram between the loop's own sockets or a thread's work is pending."""

from __future__ import annotations

import asyncio
import socket
import time
from typing import Any

import pytest

from linktest import VirtualTimeLoop, run
from linktest.virtual_loop import DatagramLedger


def test_a_long_sleep_takes_no_wall_time_and_moves_the_clock_exactly(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """No wall time: the loop only ever polls its sockets (select with timeout 0), and the
    clock jumps to the sleep's end instead of the loop waiting for it."""
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        await asyncio.sleep(1000.0)
        return t0, loop.time()

    loop = VirtualTimeLoop()
    sockets = loop._selector.inner  # type: ignore[attr-defined]  # the real selector
    waits: list[float | None] = []
    polls = sockets.select

    def select(timeout: float | None = None) -> Any:
        waits.append(timeout)
        return polls(timeout)

    monkeypatch.setattr(sockets, "select", select)
    jumps: list[float] = []
    advance = loop.advance
    monkeypatch.setattr(loop, "advance", lambda s: (jumps.append(s), advance(s)))
    with asyncio.Runner(loop_factory=lambda: loop) as runner:
        t0, t1 = runner.run(main())
    assert waits and set(waits) == {0}
    assert jumps == [pytest.approx(1000.0, abs=1e-6)]
    assert t1 - t0 == pytest.approx(1000.0, abs=1e-6)


def test_the_clock_starts_at_zero_whatever_the_machine_uptime() -> None:
    # Not at time.monotonic(): float rounding of every deadline would depend on the uptime.
    async def main() -> float:
        return asyncio.get_running_loop().time()

    assert run(main()) == 0.0


def test_tasks_wake_in_the_order_of_their_timers() -> None:
    async def main() -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        woke: list[tuple[str, float]] = []

        async def sleeper(name: str, s: float) -> None:
            await asyncio.sleep(s)
            woke.append((name, round(loop.time() - t0, 9)))

        await asyncio.gather(sleeper("c", 3.0), sleeper("a", 1.0), sleeper("b", 2.0))
        return woke

    assert run(main()) == [("a", 1.0), ("b", 2.0), ("c", 3.0)]


class _Recorder(asyncio.DatagramProtocol):
    def __init__(self) -> None:
        self.got: list[tuple[bytes, float]] = []

    def datagram_received(self, data: bytes, addr: Any) -> None:
        self.got.append((data, asyncio.get_running_loop().time()))


def test_a_datagram_between_own_sockets_arrives_before_the_clock_moves() -> None:
    async def main() -> tuple[list[tuple[bytes, float]], float, DatagramLedger]:
        loop = asyncio.get_running_loop()
        assert isinstance(loop, VirtualTimeLoop)
        rx_t, rx = await loop.create_datagram_endpoint(_Recorder, local_addr=("127.0.0.1", 0),
                                                       family=socket.AF_INET)
        tx_t, _ = await loop.create_datagram_endpoint(asyncio.DatagramProtocol,
                                                      local_addr=("127.0.0.1", 0),
                                                      family=socket.AF_INET)
        port = rx_t.get_extra_info("sockname")[1]
        sent_at = loop.time()
        for k in range(50):
            tx_t.sendto(b"x%d" % k, ("127.0.0.1", port))
        await asyncio.sleep(10.0)  # the clock may only jump once all 50 are in
        rx_t.close()
        tx_t.close()
        assert isinstance(rx, _Recorder)
        return rx.got, sent_at, loop.ledger

    got, sent_at, ledger = run(main())
    assert [d for d, _ in got] == [b"x%d" % k for k in range(50)]
    assert all(t == sent_at for _, t in got)
    assert ledger.sent == 50 and ledger.received == 50 and ledger.pending == 0


def test_work_in_a_thread_holds_the_clock_until_it_returns() -> None:
    async def main() -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        other = asyncio.ensure_future(asyncio.sleep(100.0))
        await asyncio.to_thread(time.sleep, 0.2)  # 0.2 s of wall time in a worker
        t1 = loop.time()
        other.cancel()
        return t0, t1

    t0, t1 = run(main())
    assert t1 == t0  # the sleeping task's 100 s did not pass while the thread worked


def test_the_ledger_counts_only_datagrams_to_its_own_sockets_and_writes_off_the_lost() -> None:
    ledger = DatagramLedger()
    ledger.bind(("127.0.0.1", 5000))
    ledger.on_sent(("127.0.0.1", 6000))  # not ours: nobody in this loop will receive it
    ledger.on_sent(("localhost", 5000))
    ledger.on_sent(("127.0.0.1", 5000))
    assert ledger.pending == 2 and ledger.sent == 2
    ledger.on_received(("127.0.0.1", 5000))
    assert ledger.pending == 1
    ledger.write_off()
    assert ledger.pending == 0 and ledger.written_off == 1
    ledger.on_sent(("127.0.0.1", 5000))
    ledger.unbind(("127.0.0.1", 5000))  # its socket closed: what was on the way is lost
    assert ledger.pending == 0 and ledger.written_off == 2


def test_the_wall_clock_runner_is_a_plain_loop() -> None:
    async def main() -> bool:
        return isinstance(asyncio.get_running_loop(), VirtualTimeLoop)

    assert run(main(), "wall") is False
    assert run(main()) is True
