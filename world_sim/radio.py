"""The simulated range-limited radio: who can hear whom now (the `sim/links` table).

Pure. The world computes the table from true positions and the active faults each control
period; each agent's link layer (agv_agent.link) applies it to what it receives.
"""
from __future__ import annotations

import math

from world_sim.faults import ActiveFaults


def link_table(positions: dict[str, tuple[float, float]], comm_range: float,
               faults: ActiveFaults, radio: str = "sim") -> dict[str, dict[str, list[float]]]:
    """receiver -> sender -> [loss probability, delay ms] for every pair that can hear.

    `radio = "real"` switches the range filter off (a real radio decides), faults still apply.
    """
    ids = sorted(positions)
    table: dict[str, dict[str, list[float]]] = {r: {} for r in ids}
    for rx in ids:
        xr, yr = positions[rx]
        for tx in ids:
            if tx == rx:
                continue
            if radio == "sim":
                xt, yt = positions[tx]
                if math.hypot(xt - xr, yt - yr) > comm_range:
                    continue
            link = faults.link(tx, rx)
            if link is not None:
                table[rx][tx] = link
    return table
