"""Link faults over real Zenoh: each kind changes exactly what is delivered.

One lockstep `agv-fleet run` with every link fault scheduled in its own window, then the recorded
MCAP is checked tick by tick: the world's `sim/links` table, the row in every agent's `sense`,
the fault_start / fault_end events, and what each agent's link layer makes of the recorded
states and rows (the agents never timed out waiting for a listed state, so the same inputs
reached them). Two more runs get their faults at runtime from `agv-fleet inject`.
"""
import math
from collections import defaultdict

import pytest
from agv_tools.mcap_log import McapLog
from fleet import run, running_fleet

from agv_agent.link import LinkLayer, lost

pytestmark = pytest.mark.integration

IDS = ("agv1", "agv2", "agv3")
SEED = 1
# three AGVs side by side (1.5 m apart, r_c = 6 m), driving parallel: every pair in range
SCENARIO = f"""
name = "faults"
duration_s = 40.0
seed = {SEED}
[world]
bounds = [-1.0, -1.0, 16.0, 4.0]
[radio]
comm_range = 6.0
[[agents]]
id = "agv1"
start = [0.0, 0.0, 0.0]
goal = [14.0, 0.0]
[[agents]]
id = "agv2"
start = [0.0, 1.5, 0.0]
goal = [14.0, 1.5]
[[agents]]
id = "agv3"
start = [0.0, 3.0, 0.0]
goal = [14.0, 3.0]
"""
SCHEDULED = """
[[faults]]
kind = "blackout"
at = 1.0
duration = 2.0
agents = ["agv1"]
[[faults]]
kind = "drop"
at = 4.0
duration = 2.0
pairs = [["agv1", "agv2"]]
[[faults]]
kind = "loss"
at = 7.0
duration = 2.0
probability = 0.5
[[faults]]
kind = "delay"
at = 10.0
duration = 2.0
delay_ms = 300.0
agents = ["agv3"]
[[faults]]
kind = "partition"
at = 13.0
duration = 2.0
groups = [["agv1"], ["agv2", "agv3"]]
"""
WINDOWS = {"blackout": (10, 30), "drop": (40, 60), "loss": (70, 90), "delay": (100, 120),
           "partition": (130, 150)}          # ticks [start, end) at 10 Hz


def expected_link(kind: str | None, tx: str, rx: str):
    """What the link tx -> rx is worth under one fault, written out by hand from the
    fault kinds' definitions (world_sim.faults)."""
    if kind == "blackout" and "agv1" in (tx, rx):
        return None
    if kind == "drop" and (tx, rx) == ("agv1", "agv2"):
        return None
    if kind == "partition" and ("agv1" in (tx, rx)):
        return None
    if kind == "loss":
        return [0.5, 0.0]
    if kind == "delay" and "agv3" in (tx, rx):
        return [0.0, 300.0]
    return [0.0, 0.0]


def active(tick: int) -> str | None:
    return next((k for k, (a, b) in WINDOWS.items() if a <= tick < b), None)


def fault_windows(events) -> dict:
    """fault kind -> [(fault_start | fault_end, tick), ...] in the order the world sent them."""
    window: dict = {}
    for e in events:
        if e["kind"] in ("fault_start", "fault_end"):
            window.setdefault(e["detail"]["kind"], []).append((e["kind"], e["tick"]))
    return window


def read_log(path):
    links, senses, states, events, truth, stats = {}, defaultdict(dict), [], [], {}, {}
    for m, msg in McapLog(path).decoded():
        if m.msg_type == "links":
            links[msg["tick"]] = msg["hear"]
        elif m.msg_type == "sense":
            senses[m.key.split("/")[2]][msg["tick"]] = msg
        elif m.msg_type == "state":
            states.append(msg)
        elif m.msg_type == "events":
            events.append(msg)
        elif m.msg_type == "truth":
            truth[msg["tick"]] = msg["agents"]
        elif m.msg_type == "stats" and msg.get("final"):
            stats[msg["id"]] = msg["counters"]
    return links, senses, states, events, truth, stats


def replay_delivery(me: str, states, senses: dict, dt: float) -> dict:
    """tick -> {sender: tick of the state delivered fresh this tick} for one agent."""
    link = LinkLayer(me, SEED)
    pending = sorted(states, key=lambda m: m["tick"])
    fresh = {}
    for tick in sorted(senses):
        while pending and pending[0]["tick"] < tick:   # what had arrived when tick k was due
            link.receive(pending.pop(0))
        s = senses[tick]
        before = {tx: m["tick"] for tx, m in link.known.items()}
        link.deliver(tick, s["t"], s["hear"], dt)
        fresh[tick] = {tx: m["tick"] for tx, m in link.known.items() if before.get(tx) !=
                       m["tick"]}
    return fresh


@pytest.fixture(scope="module")
def scheduled_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("faults")
    (d / "faults.toml").write_text(SCENARIO + SCHEDULED)
    p = run("run", str(d / "faults.toml"), "--out", str(d / "out"), "--quiet", "--map",
            "prior", "--planner", "baseline", timeout=240)
    assert p.returncode == 0, p.stderr
    return read_log(d / "out" / "fleet.mcap")


def test_every_fault_start_and_end_is_an_event(scheduled_run):
    events = scheduled_run[3]
    for kind, (a, b) in WINDOWS.items():
        starts = [e for e in events if e["kind"] == "fault_start" and e["detail"]["kind"] == kind]
        ends = [e for e in events if e["kind"] == "fault_end" and e["detail"]["kind"] == kind]
        assert [e["tick"] for e in starts] == [a] and [e["tick"] for e in ends] == [b], kind


def test_each_fault_kind_changes_exactly_its_links(scheduled_run):
    links, senses, _, _, truth, _ = scheduled_run
    last = max(WINDOWS["partition"]) + 5
    assert set(range(last)) <= set(links), "a tick's link table is missing from the log"
    for tick in range(last):
        pos = {i: truth[tick][i][:2] for i in IDS}
        for rx in IDS:
            expected = {}
            for tx in IDS:
                if tx == rx:
                    continue
                assert math.dist(pos[tx], pos[rx]) < 6.0      # the range never cuts here
                link = expected_link(active(tick), tx, rx)
                if link is not None:
                    expected[tx] = link
            assert links[tick][rx] == expected, (tick, rx)
            if tick > 0:   # lockstep: the sense row is the table row (everyone answered)
                assert senses[rx][tick]["hear"] == expected, (tick, rx)


def test_agents_receive_exactly_what_the_links_allow(scheduled_run):
    _, senses, states, _, _, stats = scheduled_run
    for i in IDS:          # no agent ever gave up waiting for a state its row listed
        assert stats[i].get("dropped_peer_wait_timeout", 0) == 0, stats[i]
    fresh = {rx: replay_delivery(rx, states, senses[rx], 0.1) for rx in IDS}
    n_lost = n_loss_links = 0
    for rx in IDS:
        for tick, got in fresh[rx].items():
            if not 1 <= tick < 160:
                continue
            kind = active(tick)
            for tx in IDS:
                if tx == rx:
                    continue
                link = expected_link(kind, tx, rx)
                if link is None:
                    assert tx not in got, (kind, tick, tx, rx)       # cut: nothing new
                elif kind == "loss":
                    n_loss_links += 1
                    if lost(SEED, tx, rx, tick - 1, 0.5):
                        n_lost += 1           # lost: at best an older one not yet delivered
                        assert got.get(tx, -1) < tick - 1, (tick, tx, rx)
                    else:
                        assert got.get(tx) == tick - 1, (tick, tx, rx)
                elif link[1] == 300.0:
                    if tick >= WINDOWS["delay"][0] + 1:              # 3 periods late
                        assert got.get(tx, tick - 4) == tick - 4, (tick, tx, rx)
                elif active(tick - 1) in (None, kind):                # steady state
                    assert got.get(tx) == tick - 1, (kind, tick, tx, rx)
    assert 0.3 < n_lost / n_loss_links < 0.7


def test_faults_injected_at_runtime_with_agv_fleet_inject(tmp_path):
    (tmp_path / "plain.toml").write_text(SCENARIO)
    out = tmp_path / "out"
    with running_fleet(tmp_path / "plain.toml", out, "--map", "prior", "--planner", "baseline",
                       "--realtime") as fleet:
        blackout = run("inject", "blackout", "--agents", "agv2", "--duration", "2",
                       "--run", str(out), "--timeout", "60", timeout=90)
        assert blackout.returncode == 0, blackout.stderr
        # an id the world does not know (here: the world's own token name) is refused; asked
        # only now that the world is known to be up, so the short timeout bounds the refusal
        # and not the world's start-up on a loaded machine
        bogus = run("inject", "kill_agent", "--agents", "world", "--run", str(out),
                    "--timeout", "3", timeout=60)
        assert bogus.returncode == 1 and "did not announce" in bogus.stderr, bogus.stderr
        part = run("inject", "partition", "--group", "agv1", "--group", "agv2,agv3",
                   "--duration", "100", "--run", str(out), timeout=60)
        assert part.returncode == 0, part.stderr
        clear = run("inject", "clear", "--run", str(out), timeout=60)
        assert clear.returncode == 0, clear.stderr
        fleet.wait(timeout=120)
    assert fleet.returncode == 0, fleet.stderr.read() if fleet.stderr else ""
    links, senses, _, events, _, _ = read_log(out / "fleet.mcap")
    window = fault_windows(events)
    assert set(window) == {"blackout", "partition"}, window
    (s0, b0), (e0, b1) = window["blackout"]
    (s1, p0), (e1, p1) = window["partition"]
    assert (s0, e0, s1, e1) == ("fault_start", "fault_end") * 2
    assert 0 < b1 - b0 <= 20 and p0 >= b0 and p1 > p0   # `clear` may end the blackout early
    for tick, table in links.items():
        if tick not in senses["agv1"]:
            continue
        blackout, partition = b0 <= tick < b1, p0 <= tick < p1
        for rx in IDS:
            for tx in IDS:
                if tx == rx:
                    continue
                cut = (blackout and "agv2" in (tx, rx)) or (partition and "agv1" in (tx, rx))
                assert (tx not in table[rx]) == cut, (tick, tx, rx, table)


def test_drop_loss_delay_injected_at_runtime_change_exactly_their_links(tmp_path):
    """The three link faults the runtime test above does not send (drop, loss, delay), each
    from `agv-fleet inject` into a running fleet: the world's table and every agent's sense row
    change exactly as their kinds say, in the windows the world's fault events give."""
    (tmp_path / "plain.toml").write_text(SCENARIO)
    out = tmp_path / "out"
    with running_fleet(tmp_path / "plain.toml", out, "--map", "prior", "--planner", "baseline",
                       "--realtime") as fleet:
        for words in (["drop", "--pair", "agv1:agv2"],
                      ["loss", "--probability", "0.5"],
                      ["delay", "--delay-ms", "300", "--agents", "agv3"]):
            p = run("inject", *words, "--duration", "2", "--run", str(out), "--timeout", "60",
                    timeout=90)
            assert p.returncode == 0, (words, p.stderr)
        fleet.wait(timeout=120)
    assert fleet.returncode == 0, fleet.stderr.read() if fleet.stderr else ""
    links, senses, _, events, truth, _ = read_log(out / "fleet.mcap")
    window = fault_windows(events)
    assert set(window) == {"drop", "loss", "delay"}, window
    spans = {}
    for kind, marks in window.items():
        (s, a), (e, b) = marks
        assert (s, e) == ("fault_start", "fault_end") and 0 < b - a <= 25, (kind, marks)
        spans[kind] = (a, b)
    checked = dict.fromkeys(spans, 0)
    for tick, table in links.items():
        on = {k for k, (a, b) in spans.items() if a <= tick < b}
        for k in on:
            checked[k] += 1
        pos = {i: truth[tick][i][:2] for i in IDS}
        for rx in IDS:
            expected = {}
            for tx in IDS:
                if tx == rx or math.dist(pos[tx], pos[rx]) >= 6.0:
                    continue
                if "drop" in on and (tx, rx) == ("agv1", "agv2"):
                    continue                                  # cut, one way only
                expected[tx] = [0.5 if "loss" in on else 0.0,
                                300.0 if "delay" in on and "agv3" in (tx, rx) else 0.0]
            assert table[rx] == expected, (tick, rx, on, table[rx])
            if tick in senses[rx]:       # realtime: each agent is sent its row of the table
                assert senses[rx][tick]["hear"] == expected, (tick, rx, on)
    assert all(n >= 10 for n in checked.values()), checked    # >= 1 s of each in the log
