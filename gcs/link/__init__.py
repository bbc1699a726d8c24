"""The ground station's MAVLink side: endpoint URLs, a sans-I/O codec per peer, one asyncio
transport routing by (network, sysid), command futures resolved by COMMAND_ACK, the tlog."""
