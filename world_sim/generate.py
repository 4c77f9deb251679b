"""Seeded scenario generators (as TOML-ready dicts, validated by the normal loader).

`random_pillars`: a square field of r = 0.5 pillars with AGVs starting on its rim and goals
across it, so paths cross in the middle (the paper's Section 6 setting, scaled to N AGVs).
"""
from __future__ import annotations

import math

import numpy as np


def goal_gap(radius: float) -> float:
    """How far apart generated goals are kept: an AGV fits between two arrived ones."""
    return 4.0 * radius + 0.2


def random_pillars(seed: int, n_agents: int, size: float = 12.0, n_pillars: int | None = None,
                   radius: float = 0.2, duration_s: float = 150.0) -> dict:
    rng = np.random.default_rng([seed, 7])
    n_pillars = n_pillars if n_pillars is not None else int(round(size * size / 14.0))
    half = size / 2.0
    agents = []
    # starts on a circle near the rim, goals diametrically opposite (+ jitter): every path
    # crosses the centre, where the pillars are
    phase = rng.uniform(0, 2 * math.pi)
    rim = half - 1.0
    gap = goal_gap(radius)
    for i in range(n_agents):
        a = phase + 2 * math.pi * i / n_agents + rng.uniform(-0.15, 0.15)
        for _ in range(50):
            # goals must not overlap (two goals 0.2 m apart made a field nobody can finish);
            # redrawn only on a clash, so fields without one are as before
            b = a + math.pi + rng.uniform(-0.4, 0.4)
            g = (rim * math.cos(b), rim * math.sin(b))
            if all(math.hypot(g[0] - o["goal"][0], g[1] - o["goal"][1]) >= gap
                   for o in agents):
                break
        agents.append({"id": f"agv{i + 1}", "start": [rim * math.cos(a), rim * math.sin(a)],
                       "goal": [g[0], g[1]], "priority": n_agents - i})
    ends = np.array([a["start"] for a in agents] + [a["goal"] for a in agents])
    pillars = []
    tries = 0
    while len(pillars) < n_pillars and tries < 10_000:
        tries += 1
        c = rng.uniform(-half + 1.5, half - 1.5, 2)
        # keep starts/goals free (room to manoeuvre) and pillars apart (no sealed pockets)
        if np.min(np.hypot(*(ends - c).T)) < 0.5 + radius + 0.6:
            continue
        if pillars and np.min(np.hypot(*(np.array(pillars) - c).T)) < 1.0 + 2 * radius + 0.4:
            continue
        pillars.append(c)
    return {
        "name": f"random-{n_agents}-{seed}",
        "description": f"seeded random pillar field, {n_agents} AGVs crossing (seed {seed})",
        "duration_s": duration_s, "seed": int(seed),
        "world": {"bounds": [-half, -half, half, half]},
        "robot": {"radius": radius},
        "radio": {"comm_range": 6.0},
        "obstacles": [{"type": "cylinder", "center": [float(c[0]), float(c[1])], "radius": 0.5}
                      for c in pillars],
        "agents": agents,
    }


def with_dropouts(data: dict, seed: int, loss: float = 0.3, blackout=(1.0, 3.0),
                  n_blackouts: int = 2) -> dict:
    """The same scenario with radio trouble: `loss` on every link for the whole run, and
    blackouts of 1-3 s for random agents at random times (seeded)."""
    rng = np.random.default_rng([seed, 11])
    ids = [a["id"] for a in data["agents"]]
    faults = [{"at": 0.0, "duration": float(data.get("duration_s", 120.0)), "kind": "loss",
               "probability": loss}]
    for _ in range(n_blackouts):
        faults.append({"at": float(rng.uniform(2.0, 20.0)),
                       "duration": float(rng.uniform(*blackout)), "kind": "blackout",
                       "agents": [str(rng.choice(ids))]})
    out = dict(data)
    out["faults"] = list(data.get("faults", [])) + faults
    out["name"] = f"{data['name']}+dropout"
    return out
