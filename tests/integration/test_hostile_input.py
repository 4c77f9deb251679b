"""Processes flooded with malformed payloads on every key they subscribe to keep running,
count what they dropped, and still complete the run."""
import numpy as np
import pytest
from agv_tools.launcher import free_port
from fleet import bus_session, cli, processes

from agv_agent import protocol
from agv_agent.protocol import VERSION_KEY, Keys

pytestmark = pytest.mark.integration
N = 50            # malformed payloads per key


def _garbage(rng):
    good = protocol.encode("cmd", tick=1, v=0.1, w=0.0)
    import msgpack

    for i in range(N):
        kind = i % 5
        if kind == 0:
            yield bytes(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8))
        elif kind == 1:
            yield good[: int(rng.integers(1, len(good)))]
        elif kind == 2:
            yield msgpack.packb({VERSION_KEY: 1, "tick": 1, "v": float("nan"), "w": 0.0})
        elif kind == 3:
            yield msgpack.packb({VERSION_KEY: 1, "tick": "one", "id": ["x"]})
        else:
            yield b""


def test_flooded_world_and_agent_drop_count_and_complete(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    keys = Keys("agv")
    # --radio real: the agent then subscribes to every `fleet/*/state` (with the simulated
    # radio it subscribes only to near, known peers, and an intruder's key never reaches it)
    world = cli("world", "pillar", "--listen", endpoint, "--require", "tester",
                "--planner", "baseline", "--map", "prior", "--radio", "real")
    agent = cli("agent", "--id", "agv1", "--connect", endpoint, "--listen", "tcp/127.0.0.1:0")
    rng = np.random.default_rng(0)
    with processes(world, agent, logdir=tmp_path) as (pw, pa), bus_session(endpoint) as bus:
        # the agent declares its token only after all its subscribers exist
        bus.wait_for(lambda b: "agv1" in b.alive, 120, "the agent to come up")
        targets = [keys.cmd("agv1"), keys.faults,                 # world's subscriptions
                   keys.sense("agv1"), keys.state("intruder"), keys.events]   # agent's
        for key in targets:
            for payload in _garbage(rng):
                bus.session.put(key, payload)
        token = bus.session.liveliness().declare_token(keys.alive("tester"))
        end = bus.wait_for(lambda b: b.events("run_end"), 240, "the run to end")[0]
        final = bus.wait_for(lambda b: [m for _, m in b.of_type("stats") if m.get("final")],
                             60, "the agent's final stats")[0]
        token.undeclare()
        assert pw.wait(timeout=60) == 0 and pa.wait(timeout=60) == 0
    dropped_world = end["detail"]["dropped"]
    assert dropped_world.get("cmd", 0) >= N and dropped_world.get("faults", 0) >= N
    c = final["counters"]
    for t in ("sense", "state", "events"):
        assert c.get(f"dropped_{t}", 0) >= N, (t, c)
    assert end["detail"]["reason"] in ("all_arrived", "timeout")
