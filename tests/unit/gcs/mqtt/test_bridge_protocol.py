"""Which CONNACK refusals make the station ask again in MQTT 3.1.1 (a broker without MQTT 5),
and which are the credentials' (they stop it); the commands' MQTT 5 subscription keeps a
retained command's flag when it is delivered live."""

from __future__ import annotations

import pytest
from aiomqtt.exceptions import MqttConnectError, MqttError

from gcs.mqtt.bridge import COMMAND_OPTIONS, is_auth_refusal, is_protocol_refusal


@pytest.mark.parametrize("rc", [1, 132])
def test_a_broker_without_mqtt_5_is_a_protocol_refusal(rc: int) -> None:
    exc = MqttConnectError(rc)
    assert is_protocol_refusal(exc) and not is_auth_refusal(exc)


@pytest.mark.parametrize("rc", [4, 5, 134, 135])
def test_refused_credentials_are_not_a_protocol_refusal(rc: int) -> None:
    exc = MqttConnectError(rc)
    assert is_auth_refusal(exc) and not is_protocol_refusal(exc)


def test_a_lost_connection_is_neither() -> None:
    assert not is_protocol_refusal(MqttError("Disconnected during message iteration"))


def test_commands_are_subscribed_retain_as_published_at_qos_1() -> None:
    assert COMMAND_OPTIONS.retainAsPublished and COMMAND_OPTIONS.QoS == 1
