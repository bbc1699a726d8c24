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
    # IPv6 UDP, in brackets
    ("udpin://[::1]:14550", Endpoint(EndpointMode.LISTEN, "::1", 14550)),
    ("udpout://[::1]:14551", Endpoint(EndpointMode.SEND, "::1", 14551)),
    ("udpin://[::]:0", Endpoint(EndpointMode.LISTEN, "::", 0)),
    # TCP: MAVSDK's and pymavlink's forms; tcp connects, tcpin listens
    ("tcp://127.0.0.1:5760", Endpoint(EndpointMode.TCP_CLIENT, "127.0.0.1", 5760)),
    ("tcp:localhost:5770", Endpoint(EndpointMode.TCP_CLIENT, "127.0.0.1", 5770)),
    ("tcp://[::1]:5760", Endpoint(EndpointMode.TCP_CLIENT, "::1", 5760)),
    ("tcpout://127.0.0.1:5760", Endpoint(EndpointMode.TCP_CLIENT, "127.0.0.1", 5760)),
    ("tcpin://0.0.0.0:5760", Endpoint(EndpointMode.TCP_SERVER, "0.0.0.0", 5760)),
    ("tcpin:127.0.0.1:0", Endpoint(EndpointMode.TCP_SERVER, "127.0.0.1", 0)),
    ("tcpin://:5762", Endpoint(EndpointMode.TCP_SERVER, "0.0.0.0", 5762)),
    # serial: MAVSDK's, serial:DEVICE:BAUD, pymavlink's DEVICE,BAUD; 57600 when none given
    ("serial:///dev/ttyUSB0:57600", Endpoint(EndpointMode.SERIAL, "/dev/ttyUSB0", 57600)),
    ("serial:/dev/ttyUSB0:921600", Endpoint(EndpointMode.SERIAL, "/dev/ttyUSB0", 921600)),
    ("/dev/ttyUSB0,57600", Endpoint(EndpointMode.SERIAL, "/dev/ttyUSB0", 57600)),
    ("COM3,57600", Endpoint(EndpointMode.SERIAL, "COM3", 57600)),
    ("serial://COM3:115200", Endpoint(EndpointMode.SERIAL, "COM3", 115200)),
    ("/dev/ttyACM0", Endpoint(EndpointMode.SERIAL, "/dev/ttyACM0", 57600)),
    ("serial:/dev/serial/by-path/pci-0:1.0-port0",
     Endpoint(EndpointMode.SERIAL, "/dev/serial/by-path/pci-0:1.0-port0", 57600)),
])
def test_connection_urls(text: str, expected: Endpoint) -> None:
    assert parse_url(text) == expected


@pytest.mark.parametrize(("text", "needle"), [
    ("0.0.0.0:14550", "has no scheme"),
    ("tcp://:5760", "tcp needs a host to connect to"),
    ("tcp://1.2.3.4:0", "port 0 is outside 1-65535"),
    ("tcpin://0.0.0.0:70000", "port 70000 is outside 0-65535"),
    ("serial:", "names no serial device"),
    ("/dev/ttyUSB0,fast", "baud rate 'fast' is not a number"),
    ("/dev/ttyUSB0,", "no baud rate after ','"),
    ("COM3,9", "baud rate 9 is outside 50-4000000"),
    ("serial:/dev/tty USB0", "a space or a control character"),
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


@pytest.mark.parametrize(("text", "shown"), [
    ("udpin://[::1]:14550", "udpin://[::1]:14550"),
    ("udpout:[2001:db8::1]:14540", "udpout://[2001:db8::1]:14540"),
    ("tcp:localhost:5760", "tcp://127.0.0.1:5760"),
    ("/dev/ttyUSB0,57600", "serial:/dev/ttyUSB0:57600"),
])
def test_an_endpoint_is_shown_as_a_url_that_parses_back(text: str, shown: str) -> None:
    assert str(parse_url(text)) == shown
    assert parse_url(shown) == parse_url(text)


def test_a_bad_forward_url_is_one_line_before_anything_binds(
        capsys: pytest.CaptureFixture[str]) -> None:
    import gcs.cli  # noqa: PLC0415

    status = gcs.cli.main(["run", "--count", "1", "--forward", "/dev/ttyUSB0,57600"])
    err = capsys.readouterr().err
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "--forward" in err and "serial" in err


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
