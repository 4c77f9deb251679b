"""The world's simulation core without Zenoh: collisions of every kind
are events, after which the collided AGVs stop; arrivals are events; the run end is detected."""
import math

from world_sim.scenario import parse_scenario
from world_sim.sim import WorldSim


def _agent(i, start, yaw, goal):
    return {"id": i, "start": [*start, yaw], "goal": list(goal)}


SCENARIO = {
    "name": "contacts", "duration_s": 20.0,
    "world": {"bounds": [0.0, 0.0, 10.0, 10.0]},
    "obstacles": [{"type": "cylinder", "center": [3.0, 8.0], "radius": 0.5},
                  {"type": "box", "center": [7.0, 2.0], "size": [2.0, 0.4], "yaw": math.pi / 4}],
    "agents": [
        _agent("pair1", (4.0, 5.0), 0.0, (8.0, 5.0)),          # head-on into pair2
        _agent("pair2", (5.0, 5.0), math.pi, (1.0, 5.0)),
        _agent("cyl", (1.5, 8.0), 0.0, (5.0, 9.5)),            # into the pillar
        _agent("box", (7.0, 3.5), -math.pi / 2, (9.0, 0.5)),   # into the rotated box
        _agent("wall", (9.5, 8.0), 0.0, (9.0, 9.0)),           # into the bounds
        _agent("goal", (1.0, 1.0), 0.0, (1.6, 1.0)),           # arrives
    ],
}


def test_every_kind_of_collision_is_one_event_and_the_collided_agvs_stop():
    sc = parse_scenario(SCENARIO, "contacts.toml")
    sim = WorldSim(sc)
    events, halted_at = [], {}
    for _ in range(40):                                       # 4 s at 10 Hz
        for i in sim.bodies:
            sim.command(i, 0.0 if i in sim.arrived else 0.5, 0.0)
        events += sim.step()
        for i, b in sim.bodies.items():
            if b.halted and i not in halted_at:
                halted_at[i] = (b.x, b.y)
    hits = sorted((e.a, e.b) for e in events if e.kind == "collision")
    assert hits == [("box", "obstacle"), ("cyl", "obstacle"), ("pair1", "pair2"),
                    ("wall", "wall")]                          # each once, not every substep
    assert [e.a for e in events if e.kind == "arrived"] == ["goal"]
    for i in ("pair1", "pair2", "cyl", "box", "wall"):
        b = sim.bodies[i]
        assert b.halted and (b.v, b.w) == (0.0, 0.0)
        # held where it collided: commands no longer move it
        assert math.hypot(b.x - halted_at[i][0], b.y - halted_at[i][1]) < 1e-9, i
        assert sim.status(i) == "collided"
    assert sim.status("goal") == "arrived" and sim.finished() == "all_stopped"
