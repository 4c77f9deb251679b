"""Efficiency in lockstep: the world's core and every AGV's brain in one process (the same
summary as a real run; tools/inprocess.py). Simulated-time results are deterministic, so the
bounds below are asserted exactly as measured by `agv-fleet eval`."""
from __future__ import annotations

import pytest

from agv_tools.inprocess import InProcessFleet
from world_sim.crossings import CASES
from world_sim.scenario import load_scenario, parse_scenario


def run(sc):
    """The summary, and every AGV's mode cycle by cycle (from the states it publishes)."""
    modes: dict[str, list[str]] = {a.id: [] for a in sc.agents}
    fleet = InProcessFleet(sc)
    feed = fleet.builder.feed

    def watch(msg_type, msg):
        if msg_type == "state" and not msg.get("hello"):
            modes[msg["id"]].append(msg["mode"])
        feed(msg_type, msg)

    fleet.builder.feed = watch
    return fleet.run(), modes


def crossing(case: str, seed: int):
    return parse_scenario(CASES[case][0](seed), f"{case}-{seed}").with_overrides(mapping="prior")


def arrival_is_final(seq: list[str]) -> bool:
    return "arrived" not in seq or set(seq[seq.index("arrived"):]) == {"arrived"}


@pytest.mark.parametrize("mapping, bound", [("prior", 1.15), ("camera", 1.25)])
def test_a_lone_agv_passes_the_pillar_near_the_lower_bound(mapping, bound):
    s, modes = run(load_scenario("pillar").with_overrides(mapping=mapping))
    assert s["success"] and s["collisions"] == []
    assert s["efficiency"] <= bound, s["efficiency"]
    assert arrival_is_final(modes["agv1"])


def test_arrival_is_final_while_the_others_drive_on():
    s, modes = run(load_scenario("paper-random").with_overrides(mapping="prior"))
    assert s["success"]
    # early by its own word: the world's arrival is the true pose within the tolerance, and
    # an AGV whose belief is a couple of centimetres farther off is still on its way
    early = [i for i, m in modes.items() if m.count("arrived") >= 10]
    assert early, "no AGV arrived early: the test needs one that waits while others drive"
    for i in early:
        assert arrival_is_final(modes[i]), (i, modes[i][modes[i].index("arrived"):])


def test_agvs_meeting_head_on_in_a_two_lane_corridor_pass_without_giving_way():
    s, modes = run(crossing("corridor", 0))
    assert s["success"] and s["collisions"] == []
    assert s["efficiency"] <= 1.5, s["efficiency"]
    # each one's time over its bound, split: the swerve round the other, and below full speed
    for a in s["agents"].values():
        assert a["lb_time_s"] + a["detour_s"] + a["slow_s"] == pytest.approx(a["time_s"],
                                                                            abs=2e-3)
        assert a["detour_s"] > 0.0 and a["slow_s"] > 0.0
    assert not any({"retreating", "yielding"} & set(m) for m in modes.values()), \
        {i: sorted(set(m)) for i, m in modes.items()}


@pytest.mark.parametrize("seed", [0, 1])
def test_a_one_lane_aisle_stand_off_resolves(seed):
    s, modes = run(crossing("aisle-1", seed))
    assert s["success"] and s["collisions"] == [], s["collisions"]
    assert s["efficiency"] <= 3.5, s["efficiency"]
    # only where the map leaves no room: somebody gives way
    assert any("retreating" in m or "yielding" in m for m in modes.values())


def test_two_agvs_meet_at_a_one_lane_crossroad_on_their_own_camera_maps():
    """crossroad-single-lane as a user runs it, each AGV on its camera map, within the
    single-lane worst bound. The higher AGV, planning before its first frame, crept along its
    start for 4 s (efficiency 3.64 then)."""
    s, _ = run(load_scenario("crossroad-single-lane"))
    assert s["success"] and s["collisions"] == [], s["collisions"]
    assert s["efficiency"] <= 3.5, s["efficiency"]


def test_agvs_either_side_of_a_wall_their_cameras_map_do_not_give_way_across_it():
    """Four AGVs cross a wall through a door wide enough for two, on their own camera maps
    (crossings doorway seed 4). The cameras map the wall by its seen face, one cell thick;
    read through it, the lowest AGV took the two for head-on in a lane, backed off 2 m short
    of the door and stood 12 s while the higher one drove through beyond the wall (2.41)."""
    sc = parse_scenario(CASES["doorway"][0](4), "doorway-4").with_overrides(mapping="camera")
    s, modes = run(sc)
    assert s["success"] and s["collisions"] == [], s["collisions"]
    assert s["efficiency"] <= 2.0, s["efficiency"]
    assert not any({"retreating", "yielding"} & set(m) for m in modes.values()), \
        {i: sorted(set(m)) for i, m in modes.items()}


def test_a_lone_agv_leaves_a_one_lane_aisle_round_its_end_without_creeping():
    """Off the aisle's centre line, with its goal just round the aisle's end: judged a metre
    on, the heading pointed round the corner already, the AGV turned early into the inner
    wall's margin and crept round it, 11 s for 1.8 s of bound (crossings aisle-1 seed 3,
    where an AGV retreated so for a higher one)."""
    data = CASES["aisle-1"][0](3)
    data["agents"] = [{"id": "agv1", "start": [2.0, -0.1], "goal": [3.45, -0.56],
                       "priority": 1}]
    s, _ = run(parse_scenario(data, "aisle-exit").with_overrides(mapping="prior"))
    assert s["success"] and s["collisions"] == []
    assert s["efficiency"] <= 2.5, s["efficiency"]


def test_with_the_side_critic_two_oncoming_flows_in_a_corridor_keep_right_and_pass():
    """corridor-4-505: two AGVs each way down a 2 m corridor, two of them head-on on its
    centre line. Without `side` they met nose to nose, the one beside one of them left it no
    room to step aside, and it made way (efficiency 1.91); keeping right, all four pass."""
    def corridor(weights):
        data = CASES["corridor"][0](505)
        if weights:
            data.setdefault("planner", {})["weights"] = weights
        return parse_scenario(data, "corridor-505").with_overrides(mapping="prior")

    s, modes = run(corridor({"side": 0.1}))
    assert s["success"] and s["collisions"] == [], s["collisions"]
    assert s["efficiency"] <= 1.25, s["efficiency"]
    assert not any("retreating" in m for m in modes.values())
    s, modes = run(corridor(None))                      # off by default
    assert s["efficiency"] > 1.5 and any("retreating" in m for m in modes.values())


def test_a_lower_agv_waits_for_a_higher_one_held_up_beside_a_one_lane_door():
    """The higher of two AGVs bound through a one-lane door from opposite sides stands beside
    it while a third goes through. Read as arriving at 0.3 m/s, it came 5 s off: the lower
    one drove into the door, they met in it, and the lower one stood 8 s before it backed
    out (efficiency 3.6). The rest margin no slack eats costs this floor a little (2.4 -> 2.8)."""
    s, modes = run(crossing("door-1", 4))
    assert s["success"] and s["collisions"] == [], s["collisions"]
    assert s["efficiency"] <= 3.0, s["efficiency"]
    assert "yielding" in modes["agv3"]


def test_sixteen_agvs_cross_a_warehouse_without_a_stand_off():
    """warehouse-16 seed 2 stood for good: two AGVs 2 cm apart, each only allowed to turn on
    the spot, and a cluster of three at a junction. Every AGV must arrive, near the bound."""
    from world_sim.warehouse import warehouse

    sc = parse_scenario(warehouse(16, 2), "warehouse-16-2").with_overrides(mapping="prior")
    s, modes = run(sc)
    assert s["success"] and s["collisions"] == [], (s["end_reason"], s["collisions"])
    assert s["efficiency"] <= 1.5, s["efficiency"]
    assert all(arrival_is_final(m) for m in modes.values())


def test_in_process_causes_split_each_agvs_slow_time():
    # a one-lane stand-off: the lower AGV's lost time is the rules', and the causes of every
    # AGV add up to its slow_s (the command leads the actual speed by a cycle)
    sc = crossing("aisle-1", 0)
    fleet = InProcessFleet(sc, causes=True)
    s = fleet.run()
    assert s["success"]
    # each cycle that kept its choice says how fast it could have gone (at most v_max), and
    # in a stand-off some cycles drive slower than they could
    planned = [r for c in fleet.cycles.values() for r in c if "v_fast" in r]
    assert planned and all(0.0 <= r["v_fast"] <= 0.8 + 1e-9 for r in planned)
    assert any(r["v_fast"] > abs(r["v"]) + 0.05 for r in planned)
    for i, a in s["agents"].items():
        assert sum(a["slow_causes"].values()) == pytest.approx(a["slow_s"], abs=0.5), i
    low = min(sc.agents, key=lambda a: a.priority).id
    assert any(k.startswith("rules: ") for k in s["agents"][low]["slow_causes"])
    # asking for the causes changes no decision
    assert InProcessFleet(sc).run()["makespan_s"] == s["makespan_s"]
