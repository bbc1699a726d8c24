"""Broker URLs: `mqtt://[USER@]HOST[:PORT][/PREFIX]`, and `mqtts://` for TLS.

The port defaults to 1883 (mqtt) or 8883 (mqtts). PREFIX is the topic prefix that names the
fleet (default `link/fleet`): every topic of the station is PREFIX/status, PREFIX/snapshot...
A password never goes in the URL (it would show in the process list and in shell history):
it comes from the environment or a file (gcs.mqtt.config).
"""

from __future__ import annotations

import enum
import ipaddress
import re
from dataclasses import dataclass

from gcs.mavlink.urls import AddressError, split_host_port, split_url

DEFAULT_PREFIX = "link/fleet"
_HOSTNAME = re.compile(r"^(?=.{1,253}$)([A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)"
                       r"(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")
_TOPIC_LEVEL = re.compile(r"^[A-Za-z0-9_.\-]+$")


class MqttUrlError(ValueError):
    """A broker URL that cannot be used; the message is one line."""


class Scheme(enum.Enum):
    MQTT = "mqtt"
    MQTTS = "mqtts"  # MQTT over TLS

    @property
    def default_port(self) -> int:
        return 8883 if self is Scheme.MQTTS else 1883


@dataclass(frozen=True)
class BrokerUrl:
    scheme: Scheme
    host: str
    port: int
    username: str | None = None
    prefix: str = DEFAULT_PREFIX

    @property
    def tls(self) -> bool:
        return self.scheme is Scheme.MQTTS

    def __str__(self) -> str:
        user = f"{self.username}@" if self.username else ""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"{self.scheme.value}://{user}{host}:{self.port}/{self.prefix}"


def check_prefix(prefix: str, where: str) -> str:
    """A topic prefix: levels of letters, digits, `_`, `.` and `-`; no wildcards, no empty
    level, no leading `$` (reserved by brokers)."""
    levels = prefix.split("/")
    for level in levels:
        if not level:
            raise MqttUrlError(f"{where}: topic prefix {prefix!r} has an empty level")
        if not _TOPIC_LEVEL.match(level):
            raise MqttUrlError(f"{where}: topic prefix level {level!r} may only hold letters, "
                               "digits, '_', '.' and '-' (no MQTT wildcards)")
    return prefix


def parse_broker_url(text: str) -> BrokerUrl:
    """Parse `--mqtt URL`, with a one-line error naming what is wrong."""
    where = f"--mqtt {text!r}"
    scheme_text, sep, rest = text.partition("://")
    if not sep:
        raise MqttUrlError(f"{where} has no scheme: use mqtt://HOST[:PORT][/PREFIX] "
                           "(or mqtts:// for TLS)")
    try:
        scheme = Scheme(scheme_text.lower())
    except ValueError:
        raise MqttUrlError(f"{where}: scheme {scheme_text!r} is not supported (mqtt:// or "
                           "mqtts://)") from None
    # The prefix is a topic, not a URL path: '#' and '+' in it are MQTT wildcards (refused by
    # check_prefix), so only the authority goes through urllib.
    authority, slash, path = rest.partition("/")
    prefix = check_prefix(path.strip("/"), where) if slash and path.strip("/") else DEFAULT_PREFIX
    try:
        parts = split_url(f"{scheme.value}://{authority}")
        host, port = split_host_port(parts)
    except AddressError as exc:
        raise MqttUrlError(f"{where}: {exc}") from None
    if parts.password is not None:
        raise MqttUrlError(f"{where}: do not put the password in the URL; use "
                           "LINK_MQTT_PASSWORD or --mqtt-password-file")
    if parts.username == "":
        raise MqttUrlError(f"{where}: empty user name before '@'")
    if not host:
        raise MqttUrlError(f"{where} lacks a host")
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if not _HOSTNAME.match(host):
            raise MqttUrlError(f"{where}: {host!r} is not a host name or IP address") from None
    return BrokerUrl(scheme, host, scheme.default_port if port is None else port,
                     parts.username, prefix)
