"""The link layer distrusts states that move further than physics allows."""
import math

import pytest

from agv_agent.link import LinkLayer

DT = 0.1


def _state(sender, tick, x=0.0, y=0.0, v=0.5):
    return {"id": sender, "tick": tick, "t": tick * DT, "pose": [x, y, 0.0], "v": v,
            "w": 0.0, "vd": [0.0, 0.1, -0.1, 0.1], "radius": 0.2, "priority": 0,
            "mode": "driving", "goal": [9.0, 0.0]}


def _link():
    return LinkLayer("me", seed=0, v_max=0.8, speed_margin=0.2, jump_margin=0.3)


def test_states_at_physical_speed_are_trusted():
    link = _link()
    for k in range(20):
        link.receive(_state("b", k, x=0.08 * k))          # 0.8 m/s exactly
    assert link.newest_tick("b") == 19 and link.counters["implausible_state"] == 0
    [n] = link.deliver(20, 2.0, {"b": [0.0, 0.0]}, DT)
    assert n.pose[0] == pytest.approx(0.08 * 19)


def test_a_teleport_is_flagged_and_the_old_state_keeps_ageing():
    link = _link()
    for k in range(5):
        link.receive(_state("b", k, x=0.05 * k))
    link.receive(_state("b", 5, x=3.0))                    # 2.8 m in 0.1 s
    assert link.counters["implausible_state"] == 1 and link.newest_tick("b") == 4
    [n] = link.deliver(8, 0.8, {"b": [0.0, 0.0]}, DT)
    assert n.pose[0] == pytest.approx(0.2) and n.age_s == pytest.approx(0.4)
    # the next honest state continues from the trusted one and is accepted
    link.receive(_state("b", 6, x=0.25))
    assert link.newest_tick("b") == 6 and link.counters["implausible_state"] == 1


def test_the_bound_is_speed_times_elapsed_plus_margin():
    link = _link()
    link.receive(_state("b", 0))
    bound = (0.8 + 0.2) * 1.0 + 0.3                        # 1 s later
    link.receive(_state("b", 10, x=bound - 0.001))
    assert link.newest_tick("b") == 10
    link2 = _link()
    link2.receive(_state("b", 0))
    link2.receive(_state("b", 10, x=bound / math.sqrt(2) + 0.01, y=bound / math.sqrt(2)))
    assert link2.newest_tick("b") == 0 and link2.counters["implausible_state"] == 1


def test_a_real_jump_is_trusted_again_once_reachable():
    """A large correction of the sender's estimate is distrusted only until enough sim time
    has passed for the jump to be physically reachable."""
    link = _link()
    link.receive(_state("b", 0))
    link.receive(_state("b", 1, x=2.0))                    # 2 m in 0.1 s: no
    link.receive(_state("b", 16, x=2.0))                   # in 1.6 s: bound 1.9 m, no
    link.receive(_state("b", 18, x=2.0))                   # in 1.8 s: bound 2.1 m, yes
    assert link.counters["implausible_state"] == 2 and link.newest_tick("b") == 18


def test_an_impossible_speed_is_flagged():
    link = _link()
    link.receive(_state("b", 0, v=5.0))
    assert link.newest_tick("b") == -1 and link.counters["implausible_state"] == 1


def test_check_is_off_by_default_and_senders_are_independent():
    plain = LinkLayer("me", seed=0)                         # the old constructor
    plain.receive(_state("b", 0))
    plain.receive(_state("b", 1, x=50.0, v=40.0))
    assert plain.newest_tick("b") == 1 and plain.counters["implausible_state"] == 0
    link = _link()
    link.receive(_state("b", 0))
    link.receive(_state("c", 1, x=50.0))                   # c's first state: nothing to compare
    link.receive(_state("b", 1, x=50.0))
    assert link.newest_tick("c") == 1 and link.newest_tick("b") == 0
