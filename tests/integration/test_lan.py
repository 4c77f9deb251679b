"""A LAN across network namespaces: one namespace per host, joined by veth pairs to a
bridge in a "switch" namespace, private addresses only inside them, real packet loss from
iptables on a receiver's INPUT chain. The host's own interfaces are never touched; the
namespaces are created and always deleted by the fixture. Needs root, `ip` and `iptables`
(skipped with the reason otherwise). Also checks the deploy/ files load.
"""
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh
from agv_tools.mcap_log import McapLog

pytestmark = pytest.mark.integration

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
SUBNET = "10.213.7"                  # /24, exists only inside the test's namespaces
LOSS = 0.05                          # packet drop probability on a receiver's INPUT chain
SCENARIO = """
name = "lan"
duration_s = 40.0
seed = 5
[world]
bounds = [-1.0, -2.0, 8.0, 4.0]
[[agents]]
id = "agv1"
start = [0.0, 0.0, 0.0]
goal = [6.0, 0.0]
[[agents]]
id = "agv2"
start = [0.0, 2.0, 0.0]
goal = [6.0, 2.0]
"""


# ------------------------------------------------------------------------ deploy/ files
@pytest.mark.parametrize("name, mode", [("zenoh-loopback.json5", "peer"),
                                        ("zenoh-lan-peer.json5", "peer"),
                                        ("zenoh-router.json5", "router"),
                                        ("zenoh-client.json5", "client")])
def test_deploy_zenoh_configs_load(name, mode):
    conf = zenoh.Config.from_file(str(DEPLOY / name))
    assert json.loads(conf.get_json("mode")) == mode


def test_deploy_service_units_run_the_cli():
    units = {p.name: p.read_text() for p in (DEPLOY / "systemd").glob("*.service")}
    assert set(units) == {"agv-router.service", "agv-world.service", "agv-agent@.service"}
    for name, text in units.items():
        assert "[Service]" in text and "ExecStart=" in text and "[Install]" in text, name
    assert '--id "%i"' in units["agv-agent@.service"]
    env = (DEPLOY / "systemd" / "agv-fleet.env").read_text()
    for var in ("AGV_BIN", "AGV_ROUTER", "AGV_ZENOH_CONFIG", "AGV_SCENARIO"):
        assert f"{var}=" in env


# ------------------------------------------------------------------------ namespaces
def _sh(*argv, check=True):
    return subprocess.run(argv, capture_output=True, text=True, check=check, timeout=30)


def _privilege_problem() -> str | None:
    if os.geteuid() != 0:
        return "needs root (ip netns, iptables)"
    for tool in ("ip", "iptables"):
        if shutil.which(tool) is None:
            return f"`{tool}` is not installed (apt-get install -y iproute2 iptables)"
    probe = f"agvprobe{os.getpid() % 100000}"
    p = _sh("ip", "netns", "add", probe, check=False)
    if p.returncode != 0:
        return f"`ip netns add` is not permitted here: {p.stderr.strip()}"
    try:
        q = _sh("ip", "netns", "exec", probe, "iptables", "-A", "INPUT", "-m", "statistic",
                "--mode", "random", "--probability", "0.5", "-j", "DROP", check=False)
        if q.returncode != 0:
            return f"iptables statistic match unavailable: {q.stderr.strip()}"
    finally:
        _sh("ip", "netns", "del", probe, check=False)
    return None


class Lan:
    """Hosts h0..h{n-1} on one bridged /24; h{i} has address SUBNET.{i+1}."""

    def __init__(self, n: int):
        tag = f"{os.getpid() % 100000}"
        self.switch = f"agv{tag}sw"
        self.hosts = [f"agv{tag}h{i}" for i in range(n)]
        self.made: list[str] = []

    def addr(self, i: int) -> str:
        return f"{SUBNET}.{i + 1}"

    def up(self) -> None:
        _sh("ip", "netns", "add", self.switch)
        self.made.append(self.switch)
        sw = ("ip", "netns", "exec", self.switch)
        _sh(*sw, "ip", "link", "add", "br0", "type", "bridge")
        _sh(*sw, "ip", "link", "set", "br0", "up")
        for i, h in enumerate(self.hosts):
            _sh("ip", "netns", "add", h)
            self.made.append(h)
            # the veth pair is created straight inside the two namespaces: never in the host's
            _sh("ip", "link", "add", "eth0", "netns", h, "type", "veth", "peer", "name",
                f"port{i}", "netns", self.switch)
            _sh(*sw, "ip", "link", "set", f"port{i}", "master", "br0")
            _sh(*sw, "ip", "link", "set", f"port{i}", "up")
            ex = ("ip", "netns", "exec", h)
            _sh(*ex, "ip", "addr", "add", f"{self.addr(i)}/24", "dev", "eth0")
            _sh(*ex, "ip", "link", "set", "eth0", "up")
            _sh(*ex, "ip", "link", "set", "lo", "up")
            # multicast scouting (224.0.0.224) goes out of the LAN interface
            _sh(*ex, "ip", "route", "add", "224.0.0.0/4", "dev", "eth0")

    def down(self) -> None:
        for ns in reversed(self.made):       # deleting a namespace deletes its veth ends
            _sh("ip", "netns", "del", ns, check=False)
        self.made = []

    def on(self, i: int, *argv: str) -> list[str]:
        return ["ip", "netns", "exec", self.hosts[i], *argv]

    def drop_input(self, i: int, probability: float) -> None:
        _sh(*self.on(i, "iptables", "-A", "INPUT", "-m", "statistic", "--mode", "random",
                     "--probability", str(probability), "-j", "DROP"))

    def dropped_packets(self, i: int) -> int:
        out = _sh(*self.on(i, "iptables", "-L", "INPUT", "-v", "-n", "-x")).stdout
        rows = [line.split() for line in out.splitlines() if "DROP" in line.split()[2:3]]
        return sum(int(r[0]) for r in rows)


@pytest.fixture
def lan():
    problem = _privilege_problem()
    if problem:
        pytest.skip(problem)
    net = Lan(3)
    try:
        net.up()
        yield net
    finally:
        net.down()
    assert not set(net.hosts + [net.switch]) & set(_sh("ip", "netns", "list").stdout.split())


def _cli(*words: str) -> list[str]:
    return [sys.executable, "-m", "agv_tools.cli", *words]


def _start(argv, log: Path) -> subprocess.Popen:
    with open(log, "wb") as f:
        return subprocess.Popen(argv, stdout=f, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL,
                                env=dict(os.environ, PYTHONUNBUFFERED="1"))


def _wait_all(procs: dict, timeout: float, logs: Path) -> dict:
    deadline = time.monotonic() + timeout
    for name, p in procs.items():
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            tails = {n: (logs / f"{n}.log").read_text()[-600:] for n in procs}
            pytest.fail(f"{name} still running after {timeout:.0f} s: {tails}")
    return {n: p.returncode for n, p in procs.items()}


def _stop_all(procs: dict) -> None:
    for p in procs.values():
        if p.poll() is None:
            p.terminate()
    for p in procs.values():
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _check_run(mcap: Path, codes: dict, logs: Path) -> dict:
    assert all(c == 0 for c in codes.values()), (codes, {
        n: (logs / f"{n}.log").read_text()[-800:] for n in codes})
    ends = [m for r, m in McapLog(mcap).decoded() if r.msg_type == "events"
            and m["kind"] == "run_end"]
    assert ends and ends[0]["detail"]["reason"] == "all_arrived", ends
    states = {m["id"] for r, m in McapLog(mcap).decoded() if r.msg_type == "state"}
    assert states == {"agv1", "agv2"}
    return ends[0]


def test_peers_on_three_hosts_with_real_packet_loss(lan, tmp_path):
    """h0: world + recorder; h1: agv1; h2: agv2. Peer mode, explicit endpoints; agv1's and
    agv2's hosts drop LOSS of every packet they receive (TCP retransmits: the run is late,
    never wrong)."""
    (tmp_path / "lan.toml").write_text(SCENARIO)
    world_ep = f"tcp/{lan.addr(0)}:7447"
    lan.drop_input(1, LOSS)
    lan.drop_input(2, LOSS)
    procs = {}
    try:
        procs["world"] = _start(lan.on(0, *_cli(
            "world", str(tmp_path / "lan.toml"), "--map", "prior", "--planner", "improved",
            "--listen", world_ep, "--require", "recorder", "--start-timeout", "120")),
            tmp_path / "world.log")
        procs["recorder"] = _start(lan.on(0, *_cli(
            "record", str(tmp_path / "lan.mcap"), "--until-end", "--quiet",
            "--connect", world_ep, "--listen", f"tcp/{lan.addr(0)}:0")),
            tmp_path / "recorder.log")
        for i, agent in ((1, "agv1"), (2, "agv2")):
            procs[agent] = _start(lan.on(i, *_cli(
                "agent", "--id", agent, "--connect", world_ep,
                "--listen", f"tcp/{lan.addr(i)}:0")), tmp_path / f"{agent}.log")
        codes = _wait_all(procs, 150, tmp_path)
    finally:
        _stop_all(procs)
    _check_run(tmp_path / "lan.mcap", codes, tmp_path)
    assert lan.dropped_packets(1) > 0 and lan.dropped_packets(2) > 0   # the loss was real


def test_router_and_clients_on_three_hosts(lan, tmp_path):
    """h0: `agv-fleet router`; h1: world + recorder; h2: both agents, all clients of the
    router through deploy/zenoh-client.json5."""
    (tmp_path / "lan.toml").write_text(SCENARIO)
    router_ep = f"tcp/{lan.addr(0)}:7447"
    client = ["--zenoh-config", str(DEPLOY / "zenoh-client.json5"), "--connect", router_ep]
    lan.drop_input(2, LOSS)
    procs = {}
    try:
        router = subprocess.Popen(lan.on(0, *_cli("router", "--listen", router_ep)),
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  stdin=subprocess.DEVNULL, text=True,
                                  env=dict(os.environ, PYTHONUNBUFFERED="1"))
        procs["router"] = router
        line = router.stdout.readline()        # bounded: the router prints, or exits
        assert json.loads(line)["listen"] == [router_ep], line
        procs["world"] = _start(lan.on(1, *_cli(
            "world", str(tmp_path / "lan.toml"), "--map", "prior", "--planner", "improved",
            "--require", "recorder", *client)), tmp_path / "world.log")
        procs["recorder"] = _start(lan.on(1, *_cli(
            "record", str(tmp_path / "lan.mcap"), "--until-end", "--quiet", *client)),
            tmp_path / "recorder.log")
        for agent in ("agv1", "agv2"):
            procs[agent] = _start(lan.on(2, *_cli("agent", "--id", agent, *client)),
                                  tmp_path / f"{agent}.log")
        run_procs = {n: p for n, p in procs.items() if n != "router"}
        codes = _wait_all(run_procs, 150, tmp_path)
        router.terminate()                      # SIGTERM: the router stops cleanly
        assert router.wait(timeout=20) == 0
    finally:
        _stop_all(procs)
    _check_run(tmp_path / "lan.mcap", codes, tmp_path)


def test_multicast_scouting_peers_find_each_other(lan, tmp_path):
    """No endpoint anywhere: every process uses deploy/zenoh-lan-peer.json5 and finds the
    others by multicast scouting across the bridge."""
    (tmp_path / "lan.toml").write_text(SCENARIO)
    lan_peer = ["--zenoh-config", str(DEPLOY / "zenoh-lan-peer.json5")]
    procs = {}
    try:
        procs["world"] = _start(lan.on(0, *_cli(
            "world", str(tmp_path / "lan.toml"), "--map", "prior", "--planner", "improved",
            "--require", "recorder", *lan_peer)), tmp_path / "world.log")
        procs["recorder"] = _start(lan.on(0, *_cli(
            "record", str(tmp_path / "lan.mcap"), "--until-end", "--quiet", *lan_peer)),
            tmp_path / "recorder.log")
        for i, agent in ((1, "agv1"), (2, "agv2")):
            procs[agent] = _start(lan.on(i, *_cli("agent", "--id", agent, *lan_peer)),
                                  tmp_path / f"{agent}.log")
        codes = _wait_all(procs, 150, tmp_path)
    finally:
        _stop_all(procs)
    _check_run(tmp_path / "lan.mcap", codes, tmp_path)
