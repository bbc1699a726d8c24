"""A byte stream over one file descriptor on the asyncio loop: a serial port (a telemetry
radio, a companion computer's UART) or a pseudo-terminal, for both programs.

`open_serial` opens and configures a serial device with pyserial (raw bytes, the baud rate,
8N1, no flow control) and hands back its descriptor, non-blocking; `FdStream` reads it with
`loop.add_reader` (every readiness reads what is there and hands it on) and writes it through a
bounded buffer (`loop.add_writer` while the device cannot take more): a link slower than its
traffic (a 57600-baud radio carries about 5.7 kB/s) drops whole frames and counts them, it
never queues without bound nor sends half a frame. pyserial's own asyncio wrappers are not
used: the loop's reader and writer on the descriptor are all a POSIX serial port needs, as for
the station's UDP sockets, and they need no further package.
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import tty
from collections.abc import Callable

#: Bytes read at most per readiness.
READ_BYTES = 65536
#: A frame is dropped rather than queued while this many bytes wait to be written.
MAX_PENDING_BYTES = 64 * 1024


def open_serial(device: str, baud: int) -> int:
    """The non-blocking descriptor of a serial device opened raw at `baud`, 8N1 (OSError, with
    the device and the reason, when it cannot be opened or configured)."""
    import serial  # noqa: PLC0415 - only the serial links need it

    if os.name != "posix":
        raise OSError(f"{device}: serial links need a POSIX system (Linux, macOS)")
    try:
        port = serial.Serial(device, baud, timeout=0, write_timeout=0, exclusive=None)
    except serial.SerialException as exc:
        raise OSError(exc.errno, os_reason(exc)) from None
    except ValueError as exc:
        raise OSError(None, str(exc)) from None
    fd = os.dup(port.fileno())
    port.close()  # the duplicate keeps the configured port open
    os.set_blocking(fd, False)
    return fd


def os_reason(exc: OSError) -> str:
    """An OS error's reason in a few words ("Connection refused", "No such file or
    directory"), without the call and arguments asyncio and pyserial wrap around it."""
    if isinstance(exc.errno, int) and exc.errno > 0:
        return os.strerror(exc.errno)
    return exc.strerror or str(exc)


def open_pty() -> tuple[int, int, str]:
    """A new pseudo-terminal, raw: its controller's descriptor (non-blocking), its other end's
    descriptor and that end's path, which a ground station opens as a serial port. Keep the
    other end's descriptor open while the controller is read: a pty whose other end nobody
    holds reads as an error (EIO), so a ground station closing and reopening it would end it."""
    controller, follower = os.openpty()
    tty.setraw(follower)
    path = os.ttyname(follower)
    os.set_blocking(controller, False)
    return controller, follower, path


class FdStream:
    """Reads and writes one descriptor on the running loop; `on_data(bytes)` is told every
    read, `on_closed(reason)` once when the descriptor ends (end of file, an error such as a
    radio unplugged). The stream owns the descriptor and closes it."""

    def __init__(self, fd: int, on_data: Callable[[bytes], None],
                 on_closed: Callable[[str], None], *,
                 max_pending_bytes: int = MAX_PENDING_BYTES) -> None:
        self.fd = fd
        self.on_data = on_data
        self.on_closed = on_closed
        self.max_pending_bytes = max_pending_bytes
        self.loop = asyncio.get_running_loop()
        self.pending = bytearray()
        self.closed = False
        #: Writes dropped whole because the device could not keep up.
        self.dropped_writes = 0
        self.loop.add_reader(fd, self._read_ready)

    def _read_ready(self) -> None:
        try:
            data = os.read(self.fd, READ_BYTES)
        except (BlockingIOError, InterruptedError):
            return
        except OSError as exc:  # EIO: a pty whose other end closed, a radio unplugged
            self._end(os_reason(exc))
            return
        if not data:
            self._end("end of file")
            return
        self.on_data(data)

    def write(self, data: bytes) -> bool:
        """Queue data whole, or drop it (False) when the stream is closed or too far behind."""
        if self.closed:
            return False
        if len(self.pending) + len(data) > self.max_pending_bytes:
            self.dropped_writes += 1
            return False
        was_idle = not self.pending
        self.pending += data
        if was_idle:
            self._write_ready()
        return True

    def _write_ready(self) -> None:
        if self.closed:
            return
        try:
            sent = os.write(self.fd, self.pending)
        except (BlockingIOError, InterruptedError):
            sent = 0
        except OSError as exc:
            self._end(os_reason(exc))
            return
        del self.pending[:sent]
        if self.pending:
            self.loop.add_writer(self.fd, self._write_ready)
        else:
            self.loop.remove_writer(self.fd)

    def _end(self, reason: str) -> None:
        if self.closed:
            return
        self.close()
        self.on_closed(reason)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.pending.clear()
        with contextlib.suppress(Exception):
            self.loop.remove_reader(self.fd)
        with contextlib.suppress(Exception):
            self.loop.remove_writer(self.fd)
        with contextlib.suppress(OSError):
            os.close(self.fd)
