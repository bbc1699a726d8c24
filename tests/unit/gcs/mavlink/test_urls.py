"""Connection URLs (gcs.mavlink.urls) and broker URLs (gcs.mqtt.urls): one host/port reading
(`split_host_port`, over urllib.parse) for both, one-line errors naming the URL."""

from __future__ import annotations

import asyncio
import socket

import pytest

from gcs.mavlink.transport import EndpointError, MavlinkTransport
from gcs.mavlink.urls import (
    AddressError,
    Endpoint,
    EndpointMode,
    UrlError,
    parse_url,
    split_host_port,
    split_url,
)
from gcs.mqtt.urls import MqttUrlError, parse_broker_url


@pytest.mark.parametrize(("text", "expected"), [
    ("udpin://0.0.0.0:14550", Endpoint(EndpointMode.LISTEN, "0.0.0.0", 14550)),
    ("udp://:14550", Endpoint(EndpointMode.LISTEN, "0.0.0.0", 14550)),
    ("udpin://127.0.0.1:0", Endpoint(EndpointMode.LISTEN, "127.0.0.1", 0)),
    ("udpout://localhost:14540", Endpoint(EndpointMode.SEND, "127.0.0.1", 14540)),
    ("UDPOUT://10.0.0.2:65535", Endpoint(EndpointMode.SEND, "10.0.0.2", 65535)),
    # pymavlink's and MAVProxy's forms: udp: listens, as mavutil reads it
    ("udpin:0.0.0.0:14550", Endpoint(EndpointMode.LISTEN, "0.0.0.0", 14550)),
    ("udp:127.0.0.1:14550", Endpoint(EndpointMode.LISTEN, "127.0.0.1", 14550)),
    ("udpout:10.0.0.2:14540", Endpoint(EndpointMode.SEND, "10.0.0.2", 14540)),
])
def test_connection_urls(text: str, expected: Endpoint) -> None:
    assert parse_url(text) == expected


@pytest.mark.parametrize(("text", "needle"), [
    ("0.0.0.0:14550", "has no scheme"),
    ("tcp://1.2.3.4:5", "UDP links only, not TCP yet: bridge it"),
    ("tcp:127.0.0.1:5760", "UDP links only, not TCP yet"),
    ("tcpin://0.0.0.0:5760", "UDP links only, not TCP yet"),
    ("serial:///dev/ttyUSB0:57600", "UDP links only, not serial yet"),
    ("/dev/ttyUSB0,57600", "UDP links only, not serial yet"),
    ("http://1.2.3.4:5", "scheme 'http' is not supported"),
    ("udpin://1.2.3.4", "lacks a port"),
    ("udpin://1.2.3.4:", "lacks a port"),
    ("udpin://1.2.3.4:x", "port 'x' is not a number"),
    ("udpin://1.2.3.4:-1", "port '-1' is not a number"),
    ("udpin://1.2.3.4:70000", "port 70000 is outside 0-65535"),
    ("udpout://1.2.3.4:0", "port 0 is outside 1-65535"),
    ("udpout://:5", "udpout needs a host"),
    ("udpin://host.example:5", "'host.example' is not an IP address"),
    ("udpin://u@1.2.3.4:5", "a user name has no meaning here"),
    ("udpin://1.2.3.4:5/x", "nothing may follow HOST:PORT"),
    ("udpin://1.2.3.4:5#", "'?' and '#' have no meaning here"),
    ("udpin://1.2.3.4:14\n550", "a space or a control character"),
    ("udpin://[::1", "malformed [IPv6] host"),
    ("udpin://::1:14550", "an IPv6 host goes in brackets"),
])
def test_bad_connection_urls_are_one_line_errors(text: str, needle: str) -> None:
    with pytest.raises(UrlError) as err:
        parse_url(text)
    message = str(err.value)
    assert needle in message and repr(text) in message and "\n" not in message


@pytest.mark.parametrize("text", ["udpin://[::1]:14550", "udpout://[2001:db8::1]:14540",
                                  "udpin://[::]:0"])
def test_ipv6_hosts_are_refused_in_one_line(text: str) -> None:
    """The transport's sockets are AF_INET: an IPv6 host is refused before anything binds."""
    with pytest.raises(UrlError) as err:
        parse_url(text)
    message = str(err.value)
    assert message == (f"connection URL {text!r}: IPv6 is not supported (the station's "
                       "sockets are IPv4 only): use an IPv4 address such as 127.0.0.1")


def test_the_link_cli_refuses_an_ipv6_connect_url(capsys: pytest.CaptureFixture[str]) -> None:
    import gcs.cli  # noqa: PLC0415

    status = gcs.cli.main(["run", "--count", "1", "--connect", "udpin://[::1]:14550"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1 and "IPv6 is not supported" in err


def test_a_bad_forward_url_is_one_line_before_anything_binds(
        capsys: pytest.CaptureFixture[str]) -> None:
    import gcs.cli  # noqa: PLC0415

    status = gcs.cli.main(["run", "--count", "1", "--forward", "tcp://127.0.0.1:14551"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "--forward" in err and "UDP links only, not TCP yet" in err


@pytest.mark.parametrize(("text", "lowest", "expected"), [
    ("x://h:1", 1, ("h", 1)),
    ("x://H.Example", 1, ("h.example", None)),  # urllib lower-cases the host
    ("x://[::1]:0", 0, ("::1", 0)),
    ("x://u@[::1]", 1, ("::1", None)),
    ("x://:8", 1, ("", 8)),
])
def test_one_host_and_port_reading(text: str, lowest: int,
                                   expected: tuple[str, int | None]) -> None:
    assert split_host_port(split_url(text), lowest_port=lowest) == expected


@pytest.mark.parametrize(("text", "needle"), [
    ("x://h:0", "port 0 is outside 1-65535"),
    ("x://h:65536", "port 65536 is outside 1-65535"),
    ("x://h:1e3", "port '1e3' is not a number"),
    ("x://[::1]x", "malformed [IPv6] host"),
    ("x://[nonsense]:1", "malformed [IPv6] host"),
])
def test_one_host_and_port_reading_refuses(text: str, needle: str) -> None:
    with pytest.raises(AddressError, match=needle.replace("[", r"\[")):
        split_host_port(split_url(text))


def test_both_url_kinds_read_ports_the_same_way() -> None:
    """The same port text gives the same verdict in either URL kind (one helper)."""
    for port_text, needle in (("x", "port 'x' is not a number"),
                              ("70000", "port 70000 is outside 1-65535")):
        with pytest.raises(UrlError, match=needle):
            parse_url(f"udpout://1.2.3.4:{port_text}")
        with pytest.raises(MqttUrlError, match=needle):
            parse_broker_url(f"mqtt://broker:{port_text}")


@pytest.mark.parametrize(("text", "host", "port", "prefix"), [
    ("mqtt://[::1]:1884/x", "::1", 1884, "x"),  # a broker may be reached over IPv6
    ("mqtt://Broker.Example.org:", "broker.example.org", 1883, "link/fleet"),
    ("mqtts://ops@10.0.0.2/a/b/", "10.0.0.2", 8883, "a/b"),
])
def test_broker_urls(text: str, host: str, port: int, prefix: str) -> None:
    url = parse_broker_url(text)
    assert (url.host, url.port, url.prefix) == (host, port, prefix)


@pytest.mark.parametrize(("text", "needle"), [
    ("mqtt://b?x", "'?' and '#' have no meaning here"),
    ("mqtt://b/a?x", "may only hold letters"),
    ("mqtt://[fe80::1]x", "malformed [IPv6] host"),
    ("mqtt://::1", "an IPv6 host goes in brackets"),
    ("mqtt://b:1 2", "a space or a control character"),
])
def test_bad_broker_urls_are_one_line_errors(text: str, needle: str) -> None:
    with pytest.raises(MqttUrlError) as err:
        parse_broker_url(text)
    assert needle in str(err.value) and "\n" not in str(err.value)


def test_a_listening_url_on_a_taken_port_says_which_form_sends() -> None:
    """`--forward udp://127.0.0.1:P` with a ground station already listening on P: udp://
    listens (MAVSDK's old form), so the error says to send with udpout://. Real sockets."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as qgc:
        qgc.bind(("127.0.0.1", 0))
        port = qgc.getsockname()[1]

        async def go() -> str:
            links = MavlinkTransport([parse_url(f"udp://127.0.0.1:{port}")],
                                     lambda _key, _msg: None)
            with pytest.raises(EndpointError) as err:
                await links.open()
            return str(err.value)

        message = asyncio.run(go())
    assert "Address already in use" in message, message
    assert f"use udpout://127.0.0.1:{port}" in message and "\n" not in message
