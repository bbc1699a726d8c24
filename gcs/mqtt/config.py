"""The MQTT edge's configuration: broker URL, snapshot rate, credentials and TLS, validated.

Credentials (docs/mqtt.md): the user name from the URL (`mqtt://USER@HOST`) or the
LINK_MQTT_USERNAME environment variable; the password from `--mqtt-password-file FILE` (its
first line) or LINK_MQTT_PASSWORD. TLS with `mqtts://`: the system's trusted CAs, or the one
given with `--mqtt-ca FILE`.
"""

from __future__ import annotations

import math
import os
import ssl
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from gcs.mqtt.urls import BrokerUrl, MqttUrlError, parse_broker_url

ENV_USERNAME = "LINK_MQTT_USERNAME"
ENV_PASSWORD = "LINK_MQTT_PASSWORD"
DEFAULT_RATE_HZ = 5.0
MAX_RATE_HZ = 50.0


class MqttConfigError(ValueError):
    """An MQTT option that cannot be used; the message is one line."""


@dataclass(frozen=True)
class MqttConfig:
    url: BrokerUrl
    snapshot_rate_hz: float = DEFAULT_RATE_HZ
    #: Snapshots waiting for the broker; beyond it the oldest is dropped (docs/mqtt.md).
    snapshot_queue_len: int = 2
    #: Events and command results waiting; they are dropped only past this (never in a mission).
    reliable_queue_len: int = 100_000
    username: str | None = None
    password: str | None = field(default=None, repr=False)
    #: Reconnecting after a lost broker: the first wait, doubled up to the max (wall seconds).
    backoff_initial_s: float = 0.25
    backoff_max_s: float = 2.0
    #: How long entering the edge waits for the first connection's outcome (wall seconds).
    first_connect_wait_s: float = 3.0
    #: aiomqtt's timeout for each exchange with the broker: connect, publish (wall seconds).
    publish_timeout_s: float = 5.0
    #: MQTT keep-alive (seconds): the broker drops the station after 1.5x this of silence.
    keepalive_s: int = 10
    #: The CA certificate (PEM) that signed the broker's, for mqtts:// (--mqtt-ca).
    ca_file: Path | None = None

    def __post_init__(self) -> None:
        rate = self.snapshot_rate_hz
        if not (math.isfinite(rate) and 0 < rate <= MAX_RATE_HZ):
            raise MqttConfigError(f"--mqtt-rate-hz must be in (0, {MAX_RATE_HZ:g}], got {rate:g}")
        if self.password is not None and not self.username:
            raise MqttConfigError(f"an MQTT password needs a user name: mqtt://USER@HOST or "
                                  f"{ENV_USERNAME}")
        if self.ca_file is not None and not self.url.tls:
            raise MqttConfigError("--mqtt-ca needs an mqtts:// URL (TLS)")
        if self.snapshot_queue_len < 1 or self.reliable_queue_len < 1:
            raise MqttConfigError("MQTT queue lengths must be at least 1")
        if not 0 < self.backoff_initial_s <= self.backoff_max_s:
            raise MqttConfigError("MQTT reconnect backoff must be 0 < initial <= max")

    @property
    def prefix(self) -> str:
        return self.url.prefix

    def tls_context(self) -> ssl.SSLContext | None:
        """The TLS context of an mqtts:// URL (verifying the broker's certificate and name)."""
        if not self.url.tls:
            return None
        try:
            return ssl.create_default_context(
                cafile=str(self.ca_file) if self.ca_file is not None else None)
        except (OSError, ssl.SSLError) as exc:
            raise MqttConfigError(f"--mqtt-ca {self.ca_file}: cannot load the CA certificate "
                                  f"({getattr(exc, 'strerror', None) or exc})") from None


def config_from_options(
    url_text: str,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    password_file: Path | None = None,
    ca_file: Path | None = None,
    env: Mapping[str, str] | None = None,
) -> MqttConfig:
    """The configuration of `--mqtt URL [--mqtt-rate-hz R] [--mqtt-password-file F]
    [--mqtt-ca F]`, with credentials from the environment; one-line errors."""
    env = os.environ if env is None else env
    try:
        url = parse_broker_url(url_text)
    except MqttUrlError as exc:
        raise MqttConfigError(str(exc)) from None
    username = url.username or env.get(ENV_USERNAME) or None
    password = env.get(ENV_PASSWORD) or None
    if password_file is not None:
        try:
            lines = password_file.read_text(encoding="utf-8").splitlines()
        except OSError as exc:
            raise MqttConfigError(f"cannot read --mqtt-password-file {password_file}: "
                                  f"{exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise MqttConfigError(f"--mqtt-password-file {password_file} is not UTF-8 "
                                  "text") from None
        if not lines or not lines[0]:
            raise MqttConfigError(f"--mqtt-password-file {password_file}: the first line "
                                  "(the password) is empty")
        password = lines[0]
    if ca_file is not None and not ca_file.is_file():
        raise MqttConfigError(f"--mqtt-ca {ca_file}: no such file")
    cfg = MqttConfig(url, rate_hz, username=username, password=password, ca_file=ca_file)
    cfg.tls_context()  # a bad CA file is a one-line error now, not at the first connection
    return cfg
