"""A small recorded log for the interop tests: two AGVs, their maps and depth frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from agv_tools.mcap_log import McapRecorder, RecorderParams

from agv_agent import map_codec, protocol
from agv_agent.depth_codec import encode_depth
from agv_agent.mapping.pinhole import make_intrinsics
from agv_agent.protocol import Keys

K = Keys()
TICKS = 20
DT = 0.1
AGENTS = ("agv1", "agv2")
INTRINSICS = make_intrinsics(16, 8, 80.0, 45.0, 3.0, 0.1, 0.3, 10.0)
ORIGIN, RES, SHAPE = (-1.0, -2.0), 0.1, (40, 70)    # rows = y, cols = x


def map_cells(agent: str, k: int) -> np.ndarray:
    """A map that grows with the tick: a known band, an obstacle block per agent."""
    occ = np.zeros(SHAPE, bool)
    known = np.zeros(SHAPE, bool)
    known[: 10 + k, :] = True
    col = 20 if agent == "agv1" else 50
    occ[5:9, col:col + 3] = True
    occ[0, :] = True                       # the y = origin row: tells a flipped image apart
    return map_codec.cells_of(occ, known)


def depth_image(k: int) -> np.ndarray:
    d = (1000 + 37 * np.arange(8 * 16).reshape(8, 16) + 11 * k).astype(np.uint16)
    d[0, 0] = 0                            # a pixel without return
    return d


def start_detail() -> dict:
    return {
        "scenario": "synthetic", "seed": 3, "mode": "lockstep", "duration_s": 10.0,
        "planner": "improved", "bounds": [-1.0, -2.0, 6.0, 2.0], "comm_range": 6.0,
        "obstacles": [{"type": "cylinder", "center": [2.5, 1.0], "radius": 0.3, "height": 1.0},
                      {"type": "box", "center": [2.5, -1.0], "size": [1.0, 0.4], "yaw": 0.3,
                       "height": 1.0}],
        "agents": list(AGENTS),
        "agents_info": {a: {"radius": 0.2, "goal": [5.0, y], "start": [0.0, y, 0.0],
                            "priority": p, "goal_tolerance": 0.15,
                            "kinds": {"planner": "improved"}}
                        for a, y, p in (("agv1", 0.5, 2), ("agv2", -0.5, 1))},
    }


def pose(agent: str, k: int) -> list[float]:
    y = 0.5 if agent == "agv1" else -0.5
    return [0.05 * k, y - 0.01 * k, 0.02 * k]


def traffic() -> list[tuple[str, bytes]]:
    out = [(K.events, protocol.encode("events", tick=0, t=0.0, kind="start",
                                      detail=start_detail()))]
    for k in range(TICKS + 1):
        t = round(k * DT, 6)
        out.append((K.truth, protocol.encode("truth", tick=k, t=t, agents={
            a: [*pose(a, k), 0.5, 0.2] for a in AGENTS})))
        out.append((K.links, protocol.encode("links", tick=k, t=t, hear={
            "agv1": {"agv2": [0.0, 1.0]}, "agv2": {"agv1": [0.0, 1.0]} if k % 2 else {}})))
        for a in AGENTS:
            sense = {"tick": k, "t": t, "enc": [k, k], "hear": {}}
            if k % 2 == 0:
                sense.update(depth=encode_depth(depth_image(k)), intrinsics=INTRINSICS)
            out.append((K.sense(a), protocol.encode("sense", **sense)))
            out.append((K.state(a), protocol.encode(
                "state", id=a, tick=k, t=t, pose=pose(a, k), v=0.5 + 0.01 * k, w=0.2,
                vd=[0.4, 0.6, -0.2, 0.3], radius=0.2, priority=1,
                mode="yielding" if (a == "agv2" and 5 < k < 9) else "driving", goal=[5.0, 0.0])))
            out.append((K.plan(a), protocol.encode(
                "plan", id=a, tick=k, t=t, traj=[[0.05 * k + 0.1 * j, 0.0, 0.0] for j in range(5)],
                mpc=[[0.05 * k + 0.1 * j, 0.01, 0.0] for j in range(4)])))
            out.append((K.cmd(a), protocol.encode("cmd", tick=k, v=0.5 + 0.01 * k, w=-0.1)))
            if k % 5 == 0:
                cells = map_cells(a, k)
                out.append((K.map(a), protocol.encode(
                    "map", id=a, tick=k, t=t, resolution=RES, origin=list(ORIGIN),
                    width=SHAPE[1], height=SHAPE[0], cells=map_codec.encode_cells(cells))))
        if k == 12:
            out.append((K.events, protocol.encode("events", tick=k, t=t, kind="collision",
                                                  a="agv1", b="agv2", xy=[0.6, 0.0])))
    out.append((K.events, protocol.encode("events", tick=TICKS, t=TICKS * DT, kind="run_end",
                                          detail={"reason": "timeout", "ticks": TICKS})))
    return out


def write_log(path: Path, messages=None) -> Path:
    """Small chunks, so that a truncated copy still holds most of the log."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = McapRecorder(path, params=RecorderParams(chunk_size=20_000))
    for key, payload in messages if messages is not None else traffic():
        assert rec.on_sample(key, payload)
    rec.close()
    return path
