"""trajectories.png: obstacles, paths, starts, goals, collisions and the modes AGVs were in."""
from __future__ import annotations

from pathlib import Path

import matplotlib
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Polygon, Rectangle

from agv_agent.obstacles import Box, Cylinder

MODE_STYLE = {"yielding": ("s", "orange"), "retreating": ("v", "purple")}


def plot_run(builder, path: Path, title: str | None = None) -> None:
    """Draw one run from a SummaryBuilder (live run or a log: the same data). A Figure of its
    own, not pyplot, whose global figure manager is not thread-safe: eval draws from worker
    threads."""
    fig = Figure(figsize=(8.2, 7), dpi=110)
    ax = fig.subplots()
    b = builder.bounds
    if b is not None:
        ax.add_patch(Rectangle((b.xmin, b.ymin), b.xmax - b.xmin, b.ymax - b.ymin,
                               fill=False, lw=1.5, ec="black"))
        ax.set_xlim(b.xmin - 0.3, b.xmax + 0.3)
        ax.set_ylim(b.ymin - 0.3, b.ymax + 0.3)
    for o in builder.obstacles:
        if isinstance(o, Cylinder):
            ax.add_patch(Circle(o.center, o.radius, fc="0.55", ec="0.3"))
        elif isinstance(o, Box):
            ax.add_patch(Polygon(o.corners(), closed=True, fc="0.55", ec="0.3"))
    colours = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    used_modes = set()
    for k, (agent_id, ag) in enumerate(sorted(builder.agents.items())):
        c = colours[k % len(colours)]
        if ag.xy:
            xs, ys = zip(*ag.xy, strict=True)
            ax.plot(xs, ys, "-", color=c, lw=1.6, label=agent_id)
            ax.plot(xs[0], ys[0], "o", color=c, ms=7)
            # the footprint at the start, to show how much room the AGV needs
            ax.add_patch(Circle((xs[0], ys[0]), ag.radius, fill=False, ec=c, ls="--"))
            ax.add_patch(Circle((xs[-1], ys[-1]), ag.radius, fill=False, ec=c))
        ax.plot(*ag.goal, "*", color=c, ms=14, mec="black")
        for x, y, mode in ag.mode_xy:
            marker, mc = MODE_STYLE.get(mode, ("x", "grey"))
            ax.plot(x, y, marker, color=mc, ms=4, alpha=0.6)
            used_modes.add(mode)
    for col in builder.collisions:
        if col.get("xy"):
            ax.plot(*col["xy"], "X", color="red", ms=14, mec="black")
    for mode in sorted(used_modes):
        marker, mc = MODE_STYLE.get(mode, ("x", "grey"))
        ax.plot([], [], marker, color=mc, label=mode)
    if builder.collisions:
        ax.plot([], [], "X", color="red", mec="black", label="collision")
    meta = builder.meta
    ax.set_title(title or f"{meta.get('scenario')}  planner={builder.planner}  "
                 f"seed={meta.get('seed')}  collisions={len(builder.collisions)}")
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    # outside the axes: inside, it hides starts and goals near the corners
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(path)

