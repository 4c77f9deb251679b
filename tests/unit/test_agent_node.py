"""The agent process's lifecycle without Zenoh: looking for the world (stopped, a busy world,
an unknown id)."""
import threading

import pytest

from agv_agent import protocol
from agv_agent.node import AgentNode, AgentOptions, ConfigError


class NoWorld:
    """A session on which no world answers; the first query stands for the time a SIGTERM
    arrives (the signal handler sets the stop event)."""

    def __init__(self, stop: threading.Event):
        self.stop, self.queries = stop, 0

    def get(self, key, timeout, payload=None):
        self.queries += 1
        self.stop.set()
        return []


def test_a_stop_while_looking_for_the_world_exits_0_not_as_a_timeout():
    stop = threading.Event()
    session = NoWorld(stop)
    node = AgentNode(AgentOptions("agv1", config_timeout_s=60.0), stop)
    assert node.run(session) == 0          # was TimeoutError ("no world answered ... 60 s"): 1
    assert session.queries == 1


class _Payload:
    def __init__(self, data: bytes):
        self.data = data

    def to_bytes(self) -> bytes:
        return self.data


class _Reply:
    def __init__(self, ok=None, err=None):
        self.ok = None if ok is None else type("Sample", (), {"payload": _Payload(ok)})()
        self.err = None if err is None else type("Err", (), {"payload": _Payload(err)})()


class Answers:
    """A session whose config queries get these replies, one list per query."""

    def __init__(self, *replies):
        self.replies, self.queries = list(replies), 0

    def get(self, key, timeout, payload=None):
        self.queries += 1
        return self.replies.pop(0) if self.replies else []


def test_a_timed_out_config_query_is_asked_again_and_a_refusal_is_final():
    cfg = protocol.encode("config", agent={"id": "agv1"}, world={"seed": 0})
    # a busy world: Zenoh answers the first query with a "Timeout" error reply
    busy = Answers([_Reply(err=b"Timeout")], [_Reply(ok=cfg)])
    node = AgentNode(AgentOptions("agv1", config_timeout_s=60.0), threading.Event())
    assert node.fetch_config(busy)["agent"] == {"id": "agv1"}
    assert busy.queries == 2 and node.config_retries == 1
    refused = Answers([_Reply(err=(protocol.CONFIG_REFUSAL + "no agent 'agv9'").encode())])
    with pytest.raises(ConfigError, match="no agent 'agv9'"):
        AgentNode(AgentOptions("agv9"), threading.Event()).fetch_config(refused)


def test_before_the_first_tick_a_silent_world_is_waited_for_while_the_fleet_joins():
    from agv_agent.node import silence_verdict

    opts = AgentOptions("agv1", world_timeout_s=15.0, start_timeout_s=120.0)
    # joined, the world waits for the others (a loaded box: 16 agents' hellos took > 15 s)
    assert silence_verdict(30.0, started=False, world_gone=False, opts=opts) is None
    late = silence_verdict(121.0, started=False, world_gone=False, opts=opts)
    assert late is not None and "120 s" in late and "--start-timeout" in late
    # the world's token is gone, or ticks had begun: the world timeout applies
    assert silence_verdict(16.0, started=False, world_gone=True, opts=opts) is not None
    assert silence_verdict(16.0, started=True, world_gone=False, opts=opts) is not None
    assert silence_verdict(14.0, started=True, world_gone=False, opts=opts) is None
