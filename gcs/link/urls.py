"""MAVSDK-style connection URLs: `udpin://HOST:PORT` (listen) and `udpout://HOST:PORT` (send to).

`udp://[HOST]:PORT` is accepted as MAVSDK 1.x wrote a listening port (the same as udpin). Each
URL is one network: vehicles are addressed by (network index, sysid), so several networks may
reuse sysids.
"""

from __future__ import annotations

import enum
import ipaddress
from dataclasses import dataclass


class UrlError(ValueError):
    """A connection URL that cannot be used; the message is one line."""


class LinkMode(enum.Enum):
    LISTEN = "udpin"
    SEND = "udpout"


@dataclass(frozen=True)
class Endpoint:
    mode: LinkMode
    host: str
    port: int

    def __str__(self) -> str:
        return f"{self.mode.value}://{self.host}:{self.port}"


def parse_url(text: str) -> Endpoint:
    """Parse one connection URL, with a one-line error naming what is wrong."""
    scheme, sep, rest = text.partition("://")
    if not sep:
        raise UrlError(f"connection URL {text!r} has no scheme: use udpin://HOST:PORT or "
                       "udpout://HOST:PORT")
    modes = {"udpin": LinkMode.LISTEN, "udp": LinkMode.LISTEN, "udpout": LinkMode.SEND}
    if scheme not in modes:
        raise UrlError(f"connection URL {text!r}: scheme {scheme!r} is not supported here "
                       "(udpin:// or udpout://)")
    host, colon, port_text = rest.rpartition(":")
    if not colon:
        raise UrlError(f"connection URL {text!r} lacks a port")
    host = host.strip("[]") or ("0.0.0.0" if modes[scheme] is LinkMode.LISTEN else "")
    if not host:
        raise UrlError(f"connection URL {text!r}: udpout needs a host to send to")
    try:
        port = int(port_text)
    except ValueError:
        raise UrlError(f"connection URL {text!r}: port {port_text!r} is not a number") from None
    lowest = 0 if modes[scheme] is LinkMode.LISTEN else 1  # udpin://HOST:0: the OS chooses
    if not lowest <= port <= 65535:
        raise UrlError(f"connection URL {text!r}: port {port} is outside {lowest}-65535")
    if host != "localhost":
        try:
            ipaddress.ip_address(host)
        except ValueError:
            raise UrlError(f"connection URL {text!r}: {host!r} is not an IP address") from None
    return Endpoint(modes[scheme], "127.0.0.1" if host == "localhost" else host, port)
