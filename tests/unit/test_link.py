"""The agent's link layer applies the world's link table: range, loss, delay, staleness."""
import pytest

from agv_agent.link import LinkLayer, lost
from world_sim.faults import ActiveFaults, FaultSchedule
from world_sim.radio import link_table
from world_sim.scenario import FaultSpec


def _state(sender, tick, x=0.0):
    return {"id": sender, "tick": tick, "t": tick * 0.1, "pose": [x, 0.0, 0.0], "v": 0.0,
            "w": 0.0, "vd": [0.0, 0.1, -0.1, 0.1], "radius": 0.2, "priority": 0,
            "mode": "driving", "goal": [0.0, 0.0]}


def test_range_filter():
    table = link_table({"a": (0, 0), "b": (5, 0), "c": (7, 0)}, 6.0, ActiveFaults())
    assert set(table["a"]) == {"b"} and set(table["b"]) == {"a", "c"}
    real = link_table({"a": (0, 0), "c": (70, 0)}, 6.0, ActiveFaults(), radio="real")
    assert set(real["a"]) == {"c"}


def test_fault_kinds_change_exactly_their_links():
    pos = {"a": (0, 0), "b": (1, 0), "c": (2, 0)}
    black = link_table(pos, 6.0, ActiveFaults([FaultSpec(0, 1, "blackout", agents=("a",))]))
    assert black["a"] == {} and set(black["b"]) == {"c"} and set(black["c"]) == {"b"}
    drop = link_table(pos, 6.0, ActiveFaults([FaultSpec(0, 1, "drop", pairs=(("a", "b"),))]))
    assert "a" not in drop["b"] and "b" in drop["a"] and "a" in drop["c"]
    part = link_table(pos, 6.0, ActiveFaults([FaultSpec(0, 1, "partition",
                                                        groups=(("a",), ("b", "c")))]))
    assert part["a"] == {} and set(part["b"]) == {"c"}
    loss = link_table(pos, 6.0, ActiveFaults([FaultSpec(0, 1, "loss", probability=0.3)]))
    assert loss["a"]["b"] == pytest.approx([0.3, 0.0])
    delay = link_table(pos, 6.0, ActiveFaults([FaultSpec(0, 1, "delay", agents=("c",),
                                                         delay_ms=250.0)]))
    assert delay["a"]["c"] == [0.0, 250.0] and delay["a"]["b"] == [0.0, 0.0]


def test_schedule_starts_and_ends_faults():
    s = FaultSchedule([FaultSpec(1.0, 2.0, "blackout", agents=("a",))])
    assert s.advance(0.5) == ([], [])
    started, _ = s.advance(1.0)
    assert len(started) == 1 and s.now().link("a", "b") is None
    _, ended = s.advance(3.0)
    assert len(ended) == 1 and s.now().link("a", "b") == [0.0, 0.0]


def test_loss_is_deterministic_and_close_to_its_probability():
    draws = [lost(0, "a", "b", k, 0.3) for k in range(5000)]
    assert draws == [lost(0, "a", "b", k, 0.3) for k in range(5000)]
    assert 0.27 < sum(draws) / len(draws) < 0.33


def test_delivery_through_table_delay_and_staleness():
    link = LinkLayer("me", seed=0)
    for k in range(10):
        link.receive(_state("b", k, x=float(k)))
    assert link.deliver(5, 0.5, {}, 0.1) == []                    # cannot hear: nothing
    [n] = link.deliver(10, 1.0, {"b": [0.0, 0.0]}, 0.1)           # newest: tick 9
    assert n.pose[0] == 9.0 and abs(n.age_s - 0.1) < 1e-9
    link2 = LinkLayer("me", seed=0)
    for k in range(10):
        link2.receive(_state("b", k, x=float(k)))
    [n] = link2.deliver(10, 1.0, {"b": [0.0, 300.0]}, 0.1)        # 300 ms late: tick 6
    assert n.pose[0] == 6.0
    [n] = link2.deliver(20, 2.0, {}, 0.1)                         # out of reach: kept, ageing
    assert n.pose[0] == 6.0 and abs(n.age_s - 1.4) < 1e-9


def test_hello_and_own_states_are_not_delivered():
    link = LinkLayer("me", seed=0)
    link.receive({**_state("b", 0), "hello": True})
    link.receive(_state("me", 0))
    assert link.heard_from == {"b"} and link.deliver(1, 0.1, {"b": [0, 0]}, 0.1) == []


def test_a_vanished_neighbour_is_a_stopped_disc_not_a_growing_region():
    link = LinkLayer("me", seed=0)
    moving = {**_state("b", 5, x=3.0), "v": 0.6}
    link.receive(moving)
    [n] = link.deliver(6, 0.6, {"b": [0.0, 0.0]}, 0.1)
    assert n.v == 0.6 and n.mode == "driving"
    link.vanished.add("b")
    [n] = link.deliver(100, 10.0, {}, 0.1)           # long after its last message
    assert n.v == 0.0 and n.vd == (0.0, 0.0, 0.0, 0.0) and n.age_s == 0.0
    assert n.mode == "stopped" and n.pose[0] == 3.0
    assert abs(n.radius - (0.2 + 0.6 ** 2 / 2.0)) < 1e-9   # grown by its braking distance
