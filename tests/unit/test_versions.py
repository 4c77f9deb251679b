"""The world/agent version handshake without a network: the verdicts, and the join payload."""
import msgpack
import pytest

from agv_agent import protocol, versions
from agv_agent.protocol import DropCounter
from agv_agent.versions import Versions

W = Versions(1, "1.10.2")


@pytest.mark.parametrize("agent, kind", [
    (Versions(1, "1.10.2"), None),
    (Versions(1, "1.10.3"), "warn"),       # another Zenoh patch: same wire format
    (Versions(1, "1.4.0"), "warn"),        # another minor: same wire format within 1.x
    (Versions(2, "1.10.2"), "refuse"),     # another wire protocol
    (Versions(1, "2.0.0"), "refuse"),      # another Zenoh major
])
def test_verdicts_name_both_sides(agent, kind):
    v = versions.verdict(W, agent)
    if kind is None:
        assert v is None
        return
    assert v[0] == kind
    assert f"the agent speaks {agent}, the world {W}" in v[1] and "\n" not in v[1]
    assert ("incompatible" in v[1]) == (kind == "refuse")


def test_local_versions_are_this_install():
    import importlib.metadata

    me = versions.local()
    assert me.protocol == protocol.SCHEMA_VERSION
    assert me.zenoh == importlib.metadata.version("eclipse-zenoh")


def test_the_join_payload_round_trips_and_hostile_ones_are_counted():
    assert protocol.decode_join(protocol.encode_join(W.as_dict())) == (1, "1.10.2")
    drops = DropCounter()
    for bad in (b"", b"\xc1", msgpack.packb([1, 2]), msgpack.packb({"protocol": "1"}),
                msgpack.packb({"protocol": True, "zenoh": "1"}),
                msgpack.packb({"protocol": 1, "zenoh": "x" * 65}),
                msgpack.packb({"protocol": 1, "zenoh": "1.0\n"}),
                msgpack.packb({"protocol": -1, "zenoh": "1.0"})):
        assert protocol.decode_join(bad, drops) is None
    assert drops.dropped["join"] == 8


def test_the_version_of_an_unreadable_message_is_still_told():
    future = msgpack.packb({protocol.VERSION_KEY: 2, "agent": {}, "world": {}})
    assert protocol.decode("config", future) is None
    assert protocol.schema_version_of(future) == 2
    assert protocol.schema_version_of(b"\xc1") is None
