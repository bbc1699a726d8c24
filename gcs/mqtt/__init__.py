"""MQTT edge of the ground station (docs/mqtt.md).

Fleet snapshots, mission events and a retained status go out through a broker; operator
commands come in. The pure parts (URLs, topics, payloads, commands, the outbox and its drop
policy) are sans-I/O; `bridge` is the thin aiomqtt adapter that the mission runs as an edge.
"""

from gcs.mqtt.config import MqttConfig, MqttConfigError
from gcs.mqtt.urls import BrokerUrl, MqttUrlError, parse_broker_url

__all__ = ["BrokerUrl", "MqttConfig", "MqttConfigError", "MqttUrlError", "parse_broker_url"]
