"""The transport's receive buffer is a real parameter (`MavlinkTransport.open(rcvbuf_bytes=...)`):
what is asked is what the socket gets, as getsockopt reports it (Linux: double the grant,
capped at net.core.rmem_max), and None leaves the kernel's default. Loopback, port 0."""

from __future__ import annotations

import asyncio
import socket
import sys
from pathlib import Path

import pytest

from gcs.mavlink.transport import RECEIVE_BUFFER_BYTES, MavlinkTransport
from gcs.mavlink.urls import parse_url

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="Linux's SO_RCVBUF accounting")


def sysctl(name: str) -> int:
    return int(Path(f"/proc/sys/net/core/{name}").read_text())


def opened(rcvbuf: int | str | None) -> tuple[list[int], int]:
    """Open two links (a udpin and a udpout) with that request ("default": no argument);
    the transport's readings and an independent getsockopt of the first socket."""

    async def go() -> tuple[list[int], int]:
        links = MavlinkTransport([parse_url("udpin://127.0.0.1:0"), parse_url("udpout://127.0.0.1:9")],
                             lambda _key, _msg: None)
        if rcvbuf == "default":
            await links.open()
        else:
            assert not isinstance(rcvbuf, str)
            await links.open(rcvbuf_bytes=rcvbuf)
        try:
            sock = links._transports[0].get_extra_info("socket")
            return list(links.rcvbuf_bytes), int(sock.getsockopt(socket.SOL_SOCKET,
                                                                  socket.SO_RCVBUF))
        finally:
            links.close()

    return asyncio.run(go())


@pytest.mark.parametrize("asked", ["default", 256 * 1024, 1 << 20, RECEIVE_BUFFER_BYTES])
def test_the_asked_size_takes_effect(asked: int | str) -> None:
    size = RECEIVE_BUFFER_BYTES if asked == "default" else int(asked)
    readings, direct = opened(asked)
    expected = 2 * min(size, sysctl("rmem_max"))
    assert readings == [expected, expected] and direct == expected


def test_none_leaves_the_kernel_default() -> None:
    readings, direct = opened(None)
    assert readings == [sysctl("rmem_default")] * 2 and direct == readings[0]


@pytest.mark.parametrize("bad", [0, -1, 2**31])
def test_a_nonsense_size_is_refused_before_binding(bad: int) -> None:
    with pytest.raises(ValueError, match="rcvbuf_bytes must be 1 to 2"):
        opened(bad)
