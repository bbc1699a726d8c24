"""Connection URLs, as MAVSDK, pymavlink and MAVProxy users write them.

- UDP: `udpin://HOST:PORT` listens, `udpout://HOST:PORT` sends to; `udp://[HOST]:PORT` listens
  (MAVSDK 1.x's form). pymavlink's `udpin:HOST:PORT`, `udpout:HOST:PORT`, `udp:HOST:PORT`
  (listens, as mavutil reads it) are the same.
- TCP: `tcp://HOST:PORT` (`tcp:HOST:PORT`, MAVSDK 2's `tcpout://HOST:PORT`) connects to a
  vehicle's TCP server (ArduPilot SITL listens on 5760 + 10 x instance), reconnecting when it
  drops; `tcpin://HOST:PORT` (`tcpin:HOST:PORT`) listens, every connected peer its own route.
- Serial: `serial:///dev/ttyUSB0:57600` (MAVSDK), `serial:/dev/ttyUSB0:57600`, and pymavlink's
  `/dev/ttyUSB0,57600` and `COM3,57600`; the baud rate defaults to 57600 (a SiK radio's).

A host is an IP address (IPv4, or IPv6 in brackets: `udpin://[::1]:14550`) or `localhost`.
Each URL is one network: vehicles are addressed by (network index, sysid), so several networks
may reuse sysids.

`split_host_port` is the one reading of a URL's host and port (urllib.parse does the
splitting, brackets and IPv6 syntax); the broker URLs of gcs.mqtt.urls use it too.
"""

from __future__ import annotations

import enum
import ipaddress
import socket
from dataclasses import dataclass
from urllib.parse import SplitResult, urlsplit


class UrlError(ValueError):
    """A connection URL that cannot be used; the message is one line."""


class AddressError(ValueError):
    """What is wrong with a URL's host or port: a fragment, the caller names the URL."""


def split_url(text: str) -> SplitResult:
    """`urllib.parse.urlsplit`, refusing what it would silently mend or could not split
    (AddressError): spaces and control characters (urlsplit drops tabs and newlines), a
    query or fragment (urlsplit drops an empty one), a malformed [IPv6] host."""
    if any(c.isspace() or not c.isprintable() for c in text):
        raise AddressError("contains a space or a control character")
    if "?" in text or "#" in text:
        raise AddressError("'?' and '#' have no meaning here")
    try:
        parts = urlsplit(text)
        parts.hostname  # noqa: B018 - urlsplit checks a [bracketed] host only when asked
    except ValueError:
        raise AddressError("malformed [IPv6] host (write [ADDRESS]:PORT)") from None
    return parts


def split_host_port(parts: SplitResult, *, lowest_port: int = 1) -> tuple[str, int | None]:
    """A split URL's host (lower case, "" when it has none, an IPv6 address without its
    brackets) and port (None when it has none), or AddressError naming the problem: a port
    that is not a number or is outside lowest_port-65535, an IPv6 address without brackets."""
    hostinfo = parts.netloc.rpartition("@")[2]
    if hostinfo.startswith("["):
        after = hostinfo.partition("]")[2]
        if after and not after.startswith(":"):
            raise AddressError("malformed [IPv6] host (write [ADDRESS]:PORT)")
        port_text = after[1:]
    elif hostinfo.count(":") > 1:
        raise AddressError(f"{hostinfo!r}: an IPv6 host goes in brackets, [ADDRESS]:PORT")
    else:
        port_text = hostinfo.partition(":")[2]
    host = parts.hostname or ""
    if not port_text:
        return host, None
    if not (port_text.isascii() and port_text.isdigit()):
        raise AddressError(f"port {port_text!r} is not a number")
    port = int(port_text)
    if not lowest_port <= port <= 65535:
        raise AddressError(f"port {port} is outside {lowest_port}-65535")
    return host, port


class EndpointMode(enum.Enum):
    """What the station does with a URL (the value is the scheme it is written with)."""

    LISTEN = "udpin"
    SEND = "udpout"
    TCP_CLIENT = "tcp"
    TCP_SERVER = "tcpin"
    SERIAL = "serial"

    @property
    def is_stream(self) -> bool:
        """Whether the link is a byte stream (TCP, serial) rather than datagrams (UDP)."""
        return self in (EndpointMode.TCP_CLIENT, EndpointMode.TCP_SERVER, EndpointMode.SERIAL)


@dataclass(frozen=True)
class Endpoint:
    """One link: a mode, a host (an IP address; a serial link's device) and a port (a serial
    link's baud rate)."""

    mode: EndpointMode
    host: str
    port: int

    def __str__(self) -> str:
        if self.mode is EndpointMode.SERIAL:
            return f"serial:{self.host}:{self.port}"
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.mode.value}://{host}:{self.port}"

    @property
    def family(self) -> socket.AddressFamily:
        """The socket family of a network link's host."""
        return socket.AF_INET6 if ":" in self.host else socket.AF_INET

    @property
    def any_host(self) -> str:
        """The wildcard address of the host's family (where a sending socket binds)."""
        return "::" if self.family is socket.AF_INET6 else "0.0.0.0"


_MODES = {"udpin": EndpointMode.LISTEN, "udp": EndpointMode.LISTEN, "udpout": EndpointMode.SEND,
          "tcp": EndpointMode.TCP_CLIENT, "tcpout": EndpointMode.TCP_CLIENT,
          "tcpin": EndpointMode.TCP_SERVER}
#: Modes that listen: a missing host is every address, port 0 the OS's choice.
_LISTENING = (EndpointMode.LISTEN, EndpointMode.TCP_SERVER)
#: A SiK or RFD900 telemetry radio's default, when a serial URL names no baud rate.
DEFAULT_BAUD = 57600
#: The baud rates a serial URL may ask for.
BAUD_RANGE = (50, 4_000_000)
_FORMS = ("udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, tcpin://HOST:PORT or "
          "serial:///dev/ttyUSB0:57600")


def _pymavlink_form(text: str) -> str:
    """pymavlink's and MAVProxy's `udpin:HOST:PORT`, `udpout:HOST:PORT`, `udp:HOST:PORT`
    (listen, as mavutil reads it), `tcp:HOST:PORT` and `tcpin:HOST:PORT` written as this
    module's URLs; anything else unchanged."""
    scheme, sep, rest = text.partition(":")
    if sep and not rest.startswith("//") and scheme.lower() in _MODES:
        return f"{scheme}://{rest}"
    return text


def _is_serial(text: str) -> bool:
    """Whether text names a serial port: a serial: URL, pymavlink's DEVICE,BAUD, a /dev path
    or a Windows COMn."""
    if text.lower().startswith("serial:"):
        return True
    if "://" in text:
        return False
    device = text.partition(",")[0]
    return "," in text or device.startswith("/dev/") or (
        device[:3].upper() == "COM" and device[3:].isdigit())


def _parse_serial(given: str) -> Endpoint:
    """`serial:///dev/X:BAUD`, `serial:/dev/X:BAUD`, `serial://COM3:BAUD`, `/dev/X,BAUD`,
    `COM3,BAUD`, `/dev/X` (the baud rate 57600 when none is given)."""
    if any(c.isspace() or not c.isprintable() for c in given):
        raise UrlError(f"connection URL {given!r} contains a space or a control character")
    if given.lower().startswith("serial:"):
        rest = given[len("serial:"):]
        rest = rest[2:] if rest.startswith("//") else rest
        device, sep, baud_text = rest.rpartition(":")
        if not sep or not baud_text.isdigit():  # no baud rate (a by-path name has colons)
            device, baud_text = rest, ""
    else:
        device, comma, baud_text = given.partition(",")
        if comma and not baud_text:
            raise UrlError(f"connection URL {given!r}: no baud rate after ','")
    if not device:
        raise UrlError(f"connection URL {given!r} names no serial device (write "
                       "serial:///dev/ttyUSB0:57600 or /dev/ttyUSB0,57600)")
    if baud_text and not (baud_text.isascii() and baud_text.isdigit()):
        raise UrlError(f"connection URL {given!r}: baud rate {baud_text!r} is not a number")
    baud = int(baud_text) if baud_text else DEFAULT_BAUD
    low, high = BAUD_RANGE
    if not low <= baud <= high:
        raise UrlError(f"connection URL {given!r}: baud rate {baud} is outside {low}-{high}")
    return Endpoint(EndpointMode.SERIAL, device, baud)


def parse_url(text: str) -> Endpoint:
    """Parse one connection URL (the forms of the module doc), with a one-line error naming
    what is wrong."""
    if _is_serial(text):
        return _parse_serial(text)
    given, text = text, _pymavlink_form(text)
    if "://" not in text:
        raise UrlError(f"connection URL {given!r} has no scheme: use {_FORMS}")
    try:
        parts = split_url(text)
        mode = _MODES.get(parts.scheme)
        if mode is None:
            raise UrlError(f"connection URL {text!r}: scheme {parts.scheme!r} is not supported "
                           f"here (use {_FORMS})")
        # udpin://HOST:0, tcpin://HOST:0: the OS chooses the port
        host, port = split_host_port(parts, lowest_port=0 if mode in _LISTENING else 1)
    except AddressError as exc:
        raise UrlError(f"connection URL {text!r}: {exc}") from None
    if parts.username is not None:
        raise UrlError(f"connection URL {text!r}: a user name has no meaning here")
    if parts.path:
        raise UrlError(f"connection URL {text!r}: nothing may follow HOST:PORT")
    if port is None:
        raise UrlError(f"connection URL {text!r} lacks a port")
    host = host or ("0.0.0.0" if mode in _LISTENING else "")
    if not host:
        raise UrlError(f"connection URL {text!r}: {mode.value} needs a host to "
                       f"{'send to' if mode is EndpointMode.SEND else 'connect to'}")
    if host == "localhost":
        return Endpoint(mode, "127.0.0.1", port)
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        raise UrlError(f"connection URL {text!r}: {host!r} is not an IP address") from None
    return Endpoint(mode, str(address), port)
