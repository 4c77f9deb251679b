"""A world and an agent compare wire protocol and Zenoh versions when they meet (the agent's
config query carries its versions, the config reply the world's): an incompatible agent is
refused with one line naming both, a compatible difference is a warning. Real processes over
Zenoh on loopback; the other side of each check is this test's own session."""
import subprocess
import threading

import pytest
import zenoh
from agv_tools.launcher import free_port
from fleet import cli, processes

from agv_agent import protocol, versions
from agv_agent.protocol import Keys
from agv_agent.transport import zenoh_config
from world_sim.scenario import agent_config, load_scenario

pytestmark = pytest.mark.integration
K = Keys()
MINE = versions.local()


def wait_for_world(session, timeout: float = 120.0) -> None:
    """The world declares its liveliness token after its config queryable."""
    up = threading.Event()
    sub = session.liveliness().declare_subscriber(K.alive("world"), lambda s: up.set(),
                                                  history=True)
    try:
        assert up.wait(timeout), f"the world did not come up within {timeout:.0f} s"
    finally:
        sub.undeclare()


def ask(session, payload: bytes):
    """The world's reply to a config query for agv1."""
    for reply in session.get(K.config("agv1"), timeout=30.0, payload=payload):
        return reply
    raise AssertionError("the world did not answer the config query")


def test_the_world_refuses_an_incompatible_agent_and_warns_of_a_compatible_one(tmp_path):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    world = cli("world", "pillar", "--listen", endpoint, "--start-timeout", "120")
    other_zenoh = "1.0.0" if MINE.zenoh != "1.0.0" else "1.0.1"
    with processes(world, logdir=tmp_path) as (pw,), \
            zenoh.open(zenoh_config("peer", connect=[endpoint],
                                    listen=["tcp/127.0.0.1:0"])) as session:
        wait_for_world(session)
        newer = ask(session, protocol.encode_join({"protocol": 2, "zenoh": MINE.zenoh}))
        assert newer.err is not None
        text = newer.err.payload.to_bytes().decode()
        assert text.startswith(protocol.CONFIG_REFUSAL)
        assert f"the agent speaks wire protocol 2 with Zenoh {MINE.zenoh}, the world " \
               f"wire protocol 1 with Zenoh {MINE.zenoh}: incompatible" in text
        garbage = ask(session, b"\xc1\xc1")
        assert garbage.err is not None and "unreadable" in garbage.err.payload.to_bytes().decode()
        older = ask(session, protocol.encode_join({"protocol": 1, "zenoh": other_zenoh}))
        assert older.ok is not None
        cfg = protocol.decode("config", older.ok.payload.to_bytes())
        assert cfg["world"]["versions"] == MINE.as_dict()
        pw.terminate()
        pw.wait(timeout=30)
    log = (tmp_path / "p0.log").read_text()
    assert "world: refused agent agv1: the agent speaks wire protocol 2" in log
    warnings = [ln for ln in log.splitlines() if ln.startswith("world: warning: agent agv1:")]
    assert len(warnings) == 1 and f"Zenoh {other_zenoh}" in warnings[0]


@pytest.mark.parametrize("world_says, named", [
    # a world that does not check: it replies, with versions this agent cannot join
    ({"versions": {"protocol": 1, "zenoh": "0.11.0"}},
     "the world wire protocol 1 with Zenoh 0.11.0"),
    # a world of another wire protocol, whose config this agent cannot even decode
    ({"ver": 2}, "the world wire protocol 2"),
])
def test_an_agent_refuses_a_world_it_cannot_join_in_one_line(tmp_path, world_says, named):
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    cfg = agent_config(load_scenario("pillar"), "agv1")
    if "versions" in world_says:
        cfg["world"].update(world_says)
        payload = protocol.encode("config", **cfg)
    else:
        import msgpack

        payload = msgpack.packb({protocol.VERSION_KEY: world_says["ver"], **cfg})
    asked = []

    def on_query(query):
        asked.append(protocol.decode_join(query.payload.to_bytes()))
        query.reply(query.key_expr, payload)

    with zenoh.open(zenoh_config("peer", listen=[endpoint])) as session:
        queryable = session.declare_queryable(K.config("agv1"), on_query)
        agent = subprocess.run(cli("agent", "--id", "agv1", "--connect", endpoint,
                                   "--listen", "tcp/127.0.0.1:0", "--config-timeout", "60"),
                               capture_output=True, text=True, timeout=180, check=False)
        queryable.undeclare()
    assert agent.returncode == 2, agent.stderr
    lines = [ln for ln in agent.stderr.splitlines() if "speaks" in ln]
    assert len(lines) == 1, agent.stderr
    assert lines[0].startswith("agent agv1: the agent speaks " + str(MINE)) and named in lines[0]
    assert asked and asked[0] == (MINE.protocol, MINE.zenoh)      # it said its own versions
