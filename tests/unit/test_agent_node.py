"""The agent process's lifecycle without Zenoh: a stop while it looks for the world."""
import threading

from agv_agent.node import AgentNode, AgentOptions


class NoWorld:
    """A session on which no world answers; the first query stands for the time a SIGTERM
    arrives (the signal handler sets the stop event)."""

    def __init__(self, stop: threading.Event):
        self.stop, self.queries = stop, 0

    def get(self, key, timeout):
        self.queries += 1
        self.stop.set()
        return []


def test_a_stop_while_looking_for_the_world_exits_0_not_as_a_timeout():
    stop = threading.Event()
    session = NoWorld(stop)
    node = AgentNode(AgentOptions("agv1", config_timeout_s=60.0), stop)
    assert node.run(session) == 0          # was TimeoutError ("no world answered ... 60 s"): 1
    assert session.queries == 1
