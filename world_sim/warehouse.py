"""`warehouse`: a seeded warehouse floor for any number of AGVs.

Shelf racks (boxes) stand in rows; between rows run aisles that alternate between two-lane
(2.0 m) and single-lane (0.8 m: one AGV of radius 0.2 passes, two cannot), and cross-aisles
(2.0 m) cut the rows into blocks. AGVs start in the staging areas at the left and right ends
and their goals lie across the floor, so traffic crosses in the aisles. The floor grows with
N (one row of racks per two AGVs), so the density of AGVs stays constant: that is what lets
`bench fleet` compare N = 8 and N = 32 at equal density.
"""
from __future__ import annotations

import numpy as np

RACK_DEPTH = 1.0          # m, a rack row's depth (y)
RACK_LENGTH = 4.0         # m, one rack block (x)
BLOCKS = 3                # rack blocks per row
CROSS_AISLE = 2.0         # m
TWO_LANE = 2.0            # m
SINGLE_LANE = 0.8         # m
STAGING = 2.5             # m of free floor at each end


def warehouse(n_agents: int, seed: int = 0, radius: float = 0.2,
              duration_s: float | None = None) -> dict:
    if n_agents < 1:
        raise ValueError("warehouse needs at least one AGV")
    rng = np.random.default_rng([seed, 13])
    rows = max(2, -(-n_agents // 2))
    aisles = [TWO_LANE if i % 2 == 0 else SINGLE_LANE for i in range(rows + 1)]
    width = 2 * STAGING + BLOCKS * RACK_LENGTH + (BLOCKS - 1) * CROSS_AISLE
    height = sum(aisles) + rows * RACK_DEPTH
    obstacles = []
    y = aisles[0]
    for r in range(rows):
        cy = y + RACK_DEPTH / 2
        for b in range(BLOCKS):
            cx = STAGING + b * (RACK_LENGTH + CROSS_AISLE) + RACK_LENGTH / 2
            obstacles.append({"type": "box", "center": [cx, cy],
                              "size": [RACK_LENGTH, RACK_DEPTH], "height": 2.0})
        y += RACK_DEPTH + aisles[r + 1]
    # staging slots: a column at each end, spaced along y
    slots_y = np.linspace(0.6, height - 0.6, max(2, -(-n_agents // 2) * 2))
    left = [(0.8, float(v)) for v in slots_y]
    right = [(width - 0.8, float(v)) for v in slots_y]
    order_l = rng.permutation(len(left))
    order_r = rng.permutation(len(right))
    agents = []
    for i in range(n_agents):
        k = i // 2
        if i % 2 == 0:     # left -> right
            start, goal = left[order_l[k]], right[order_r[-1 - k]]
        else:              # right -> left
            start, goal = right[order_r[k]], left[order_l[-1 - k]]
        agents.append({"id": f"agv{i + 1}", "start": list(start), "goal": list(goal),
                       "priority": int(n_agents - i)})
    return {
        "name": f"warehouse-{n_agents}",
        "description": f"generated warehouse: {rows} rack rows, single- and two-lane aisles, "
                       f"{n_agents} AGVs crossing between staging areas (seed {seed})",
        "duration_s": float(duration_s or 120.0 + 2.0 * n_agents), "seed": int(seed),
        "world": {"bounds": [0.0, 0.0, float(width), float(height)]},
        "robot": {"radius": radius},
        "radio": {"comm_range": 6.0},
        "obstacles": obstacles,
        "agents": agents,
    }
