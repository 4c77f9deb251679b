"""The secured fleet: `agv-fleet secure` configs on a real Zenoh router with its ACL.

One router (the module's fixture) enforces user/password authentication and the access-control
list over TLS; every other process is a client with its own credentials. Checked: nobody joins
without credentials; AGV 2's credentials publish nothing as AGV 3 (no subscriber ever receives
it) and cannot impersonate the world, the operator or the config service; the secured fleet run
completes; an authenticated agent's malformed, out-of-range and implausible states are dropped
and counted by the agent that receives them.
"""
import json
import queue
import shutil
import time
from pathlib import Path

import msgpack
import pytest
import zenoh
from agv_tools.launcher import free_port
from agv_tools.secure import SecureParams, generate
from fleet import Bus, cli, processes, run, wait_matched

from agv_agent import protocol
from agv_agent.protocol import VERSION_KEY, Keys

pytestmark = pytest.mark.integration

AGENTS = ("agv1", "agv2", "agv3")
LANES = """
name = "secure-lanes"
duration_s = {duration}
seed = 3
[world]
bounds = [-1.0, -1.5, 6.0, 5.5]
"""
AGENT = """
[[agents]]
id = "{id}"
start = [0.0, {y}, 0.0]
goal = [4.0, {y}]
"""
K = Keys("agv")


def _scenario(path, agents, duration=30.0):
    text = LANES.format(duration=duration) + "".join(
        AGENT.format(id=a, y=2.0 * i) for i, a in enumerate(agents))
    path.write_text(text)
    return str(path)


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """Generated credentials/configs and a running router that enforces them."""
    d = tmp_path_factory.mktemp("secure")
    port = free_port()
    # TLS wherever openssl exists (the default); otherwise the same ACL over plain TCP
    manifest = generate(AGENTS, d / "conf", SecureParams(router=f"127.0.0.1:{port}",
                                                         listen=f"127.0.0.1:{port}",
                                                         tls=shutil.which("openssl") is not None))
    router = cli("router", "--zenoh-config", manifest["router"])
    with processes(router, logdir=d / "router-logs") as (proc,):
        deadline = time.monotonic() + 60   # up once an authenticated client gets a session
        while True:
            try:
                with _open("recorder", manifest):
                    break
            except zenoh.ZError:
                assert time.monotonic() < deadline and proc.poll() is None, "no router"
        yield {"dir": d, "manifest": manifest, "port": port, "router": proc}
    assert proc.returncode is not None


def _config(name, manifest, **changes):
    """A process's generated config, optionally altered (e.g. credentials removed)."""
    conf = json.loads(Path(manifest[name]).read_text().split("\n", 1)[1])
    conf["connect"]["timeout_ms"] = 5000          # tests fail fast instead of retrying forever
    conf["connect"]["exit_on_failure"] = True
    for path, value in changes.items():
        node = conf
        *head, last = path.split("/")
        for part in head:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(last, None)
        else:
            node[last] = value
    return zenoh.Config.from_json5(json.dumps(conf))


def _open(name, manifest, **changes):
    return zenoh.open(_config(name, manifest, **changes))


def _state(agent, tick, x=0.0, y=0.0, **extra):
    return {"id": agent, "tick": tick, "t": tick * 0.1, "pose": [x, y, 0.0], "v": 0.0, "w": 0.0,
            "vd": [0.0, 0.0, 0.0, 0.0], "radius": 0.2, "priority": 0, "mode": "stopped",
            "goal": [4.0, y], **extra}


# ----------------------------------------------------------------------------- who may join
def test_no_credentials_cannot_join(secure):
    m = secure["manifest"]
    for changes in ({"transport/auth": None},                               # no password
                    {"transport/auth/usrpwd/password": "guess"},            # wrong password
                    {"transport/auth/usrpwd/user": "mallory"}):             # unknown user
        with pytest.raises(zenoh.ZError):
            _open("agv2", m, **{"connect/timeout_ms": 2000, **changes})
    # a peer without credentials opens a session (peers may start alone) but is never linked:
    # nothing it publishes arrives, and it hears nothing the world publishes
    with _open("recorder", m) as rec, _open("world", m) as world, \
            _open("agv2", m, mode="peer", **{"transport/auth": None,
                                             "connect/exit_on_failure": False}) as intruder:
        bus = Bus(rec)
        heard = []
        sub = intruder.declare_subscriber(K.all, lambda s: heard.append(str(s.key_expr)))
        wait_matched(world, K.links)           # the recorder's subscription has reached it
        for i in range(3):
            intruder.put(K.faults, protocol.encode("faults", kind="blackout", agents=["agv1"]))
            world.put(K.links, protocol.encode("links", tick=i, t=0.1 * i, hear={}))
        bus.wait_for(lambda b: len(b.of_type("links")) >= 3, 20, "the world's links")
        assert not bus.of_type("faults")
        assert K.links not in heard        # (its own puts it hears locally, that is all)
        sub.undeclare()


# ----------------------------------------------------------------------- what each may send
@pytest.mark.parametrize("mode", ["client", "peer"])
def test_agv2_credentials_cannot_speak_for_others(secure, mode):
    m = secure["manifest"]
    with _open("recorder", m) as rec, _open("recorder", m) as rec2, _open("agv3", m) as agv3, \
            _open("world", m) as world, _open("operator", m) as operator, \
            _open("agv2", m, mode=mode) as rogue:
        bus = Bus(rec)
        faults_heard = []
        fsub = world.declare_subscriber(K.faults, lambda s: faults_heard.append(s))
        # AGV 2 tries to be AGV 3 (state, cmd, liveliness, config answers) and the world
        fake_config = rogue.declare_queryable(K.config("agv3"), lambda q: q.reply(
            q.key_expr, protocol.encode("config", agent={}, world={})))
        token = rogue.liveliness().declare_token(K.alive("agv3"))
        rounds = 3
        wait_matched(rogue, K.state("agv2"))    # the positive controls' routes are up
        wait_matched(operator, K.faults)
        for i in range(rounds):
            rogue.put(K.state("agv3"), protocol.encode("state", **_state("agv3", i)))
            rogue.put(K.plan("agv3"), protocol.encode("plan", id="agv3", tick=i, t=0.0,
                                                      traj=[[0.0, 0.0, 0.0]]))
            rogue.put(K.cmd("agv3"), protocol.encode("cmd", tick=i, v=0.5, w=0.0))
            rogue.put(K.sense("agv3"), protocol.encode("sense", tick=i, t=0.0, enc=[0, 0],
                                                       hear={}))
            rogue.put(K.links, protocol.encode("links", tick=i, t=0.0, hear={}))
            rogue.put(K.events, protocol.encode("events", tick=i, t=0.0, kind="run_end"))
            rogue.put(K.faults, protocol.encode("faults", kind="clear"))
            rec2.put(K.faults, protocol.encode("faults", kind="clear"))  # read-only role
            # positive controls: AGV 2 as itself, the operator's fault
            rogue.put(K.state("agv2"), protocol.encode("state", **_state("agv2", i)))
            operator.put(K.faults, protocol.encode("faults", kind="blackout",
                                                   agents=["agv1"], duration=float(i)))
        # wait for what the asserts below read: the recorder's copy of the operator's faults
        # too, not only the world's (a CI run once failed on the recorder lagging the world)
        bus.wait_for(lambda b: len(b.of_type("state")) >= rounds
                     and len(b.of_type("faults")) >= rounds
                     and len(faults_heard) >= rounds, 20, "AGV 2's own states and the faults")
        own_token = rogue.liveliness().declare_token(K.alive("agv2"))
        bus.wait_for(lambda b: "agv2" in b.alive, 20, "AGV 2's own token")
        replies = list(agv3.get(K.config("agv3"), timeout=2.0))
        # the recorder, subscribed to agv/**, got only what AGV 2 may publish
        assert {k for k, _ in bus.of_type("state")} == {K.state("agv2")}
        assert {k for k, _, _ in bus.messages} == {K.state("agv2"), K.faults}
        assert all(m["kind"] == "blackout" for _, m in bus.of_type("faults"))
        assert len(faults_heard) == rounds          # the operator's, neither AGV 2's nor recorder's
        assert "agv3" not in bus.alive and replies == []
        for h in (own_token, token, fake_config, fsub):
            h.undeclare()


# -------------------------------------------------------------------------- the secured run
def test_secured_fleet_run_succeeds(secure, tmp_path):
    m = secure["manifest"]
    sc = _scenario(tmp_path / "lanes.toml", AGENTS)
    world = cli("world", sc, "--zenoh-config", m["world"], "--require", "recorder",
                "--map", "prior")
    agents = [cli("agent", "--id", a, "--zenoh-config", m[a]) for a in AGENTS]
    with processes(world, *agents, logdir=tmp_path / "logs") as procs, \
            _open("recorder", m) as rec:
        bus = Bus(rec)
        bus.wait_for(lambda b: set(AGENTS) | {"world"} <= b.alive, 120, "the fleet to come up")
        token = rec.liveliness().declare_token(K.alive("recorder"))
        bus.wait_for(lambda b: b.events("start"), 60, "the run to start")
        # the operator's credentials inject a fault; the world confirms it (fault_start)
        inject = run("inject", "loss", "--probability", "0.1", "--duration", "0.5",
                     "--zenoh-config", m["operator"], timeout=60)
        assert inject.returncode == 0, inject.stderr
        end = bus.wait_for(lambda b: b.events("run_end"), 240, "the run to end")[0]
        finals = bus.wait_for(lambda b: len({m["id"] for _, m in b.of_type("stats")
                                             if m.get("final")}) == len(AGENTS) and
                              [m for _, m in b.of_type("stats") if m.get("final")],
                              60, "every agent's final stats")
        token.undeclare()
        assert [p.wait(timeout=60) for p in procs] == [0] * len(procs)
    assert end["detail"]["reason"] == "all_arrived", end
    assert {e["a"] for e in bus.events("arrived")} == set(AGENTS)
    assert not bus.events("collision")
    assert [e["detail"]["kind"] for e in bus.events("fault_start")] == ["loss"]
    for f in finals:      # the honest fleet trips no alarm
        assert f["counters"]["implausible_state"] == 0, f
        assert f["counters"].get("dropped_state", 0) == 0, f


# ------------------------------------------------------------------ an authenticated liar
N_BAD = 10


def _bad_states(tick):
    """Payloads on agv/fleet/agv2/state that an authenticated AGV 2 could send."""
    good = protocol.encode("state", **_state("agv2", tick, y=2.0))
    yield "malformed", good[: len(good) // 2]
    yield "malformed", b"\x00garbage"
    nan = msgpack.packb({VERSION_KEY: 1, **_state("agv2", tick, y=2.0), "v": float("nan")})
    yield "malformed", nan
    far = msgpack.packb({VERSION_KEY: 1, **_state("agv2", tick, x=1e9, y=2.0)})
    yield "out_of_range", far
    fast = msgpack.packb({VERSION_KEY: 1, **_state("agv2", tick, y=2.0), "v": 500.0})
    yield "out_of_range", fast
    # valid schema, but 5 m from where AGV 2 was 0.1 s earlier
    yield "implausible", protocol.encode("state", **_state("agv2", tick, x=5.0, y=2.0))
    # valid, but claiming to be another AGV on AGV 2's key
    yield "impersonation", protocol.encode("state", **_state("agv3", tick, y=2.0))


def test_authenticated_agent_lying_states_are_dropped_and_counted(secure, tmp_path):
    """The test plays AGV 2 with AGV 2's credentials, answering the world every tick; each bad
    tick it first sends its lies, then the honest state, which AGV 1 must still accept."""
    m = secure["manifest"]
    sc = _scenario(tmp_path / "pair.toml", ("agv1", "agv2"), duration=6.0)
    world = cli("world", sc, "--zenoh-config", m["world"], "--require", "recorder",
                "--map", "prior", "--planner", "baseline", "--tracker", "none")
    agent = cli("agent", "--id", "agv1", "--zenoh-config", m["agv1"])
    senses: queue.Queue = queue.Queue()
    with processes(world, agent, logdir=tmp_path / "logs") as procs, \
            _open("recorder", m) as rec, _open("agv2", m) as me:
        bus = Bus(rec)
        sub = me.declare_subscriber(K.sense("agv2"),
                                    lambda s: senses.put(protocol.decode("sense",
                                                                         s.payload.to_bytes())))
        hello = protocol.encode("state", **_state("agv2", 0, y=2.0, hello=True))
        deadline = time.monotonic() + 120
        while "agv1" not in bus.alive:          # AGV 1 joins once it has heard us
            me.put(K.state("agv2"), hello)
            assert time.monotonic() < deadline, "agv1 did not come up"
            with bus.cond:
                bus.cond.wait(0.2)
        token = me.liveliness().declare_token(K.alive("agv2"))
        rtoken = rec.liveliness().declare_token(K.alive("recorder"))
        sent = {"malformed": 0, "out_of_range": 0, "implausible": 0, "impersonation": 0}
        answered = -1
        while not bus.events("run_end"):
            try:
                sense = senses.get(timeout=0.5)
            except queue.Empty:
                continue
            if sense is None or sense["tick"] <= answered:
                continue
            tick = answered = sense["tick"]
            if 1 <= tick <= N_BAD:
                for kind, payload in _bad_states(tick):
                    me.put(K.state("agv2"), payload)
                    sent[kind] += 1
            me.put(K.state("agv2"), protocol.encode("state", **_state("agv2", tick, y=2.0)))
            me.put(K.cmd("agv2"), protocol.encode("cmd", tick=tick, v=0.0, w=0.0))
        final = bus.wait_for(lambda b: [m for k, m in b.of_type("stats")
                                        if m["id"] == "agv1" and m.get("final")], 60,
                             "agv1's final stats")[0]
        end = bus.events("run_end")[0]
        token.undeclare()
        rtoken.undeclare()
        sub.undeclare()
        assert [p.wait(timeout=60) for p in procs] == [0, 0]
    c = final["counters"]
    assert c["dropped_state"] >= sent["malformed"] + sent["out_of_range"] == 5 * N_BAD, c
    assert c["implausible_state"] == sent["implausible"] == N_BAD, c
    assert c["dropped_state_id_mismatch"] >= N_BAD, c
    # every honest state after a lie was still taken: AGV 1 never waited out a tick for us
    assert c.get("dropped_peer_wait_timeout", 0) == 0, c
    assert end["detail"]["ticks"] > N_BAD
