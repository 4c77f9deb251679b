"""Benchmark of perception: the world's camera frame and the agent's per-frame mapping pipeline.

    agv-fleet bench perception [--frames 300] [--width 64 --height 32] [--resolution 0.1]

Scene: the paper-random scenario (ten pillars, walls at the bounds); AGVs random-walk through
its free space at 0.5 m/s, seeded. Per frame, the world renders + PNG-encodes one depth image
(render_p50_ms, encode_p50_ms) and the agent runs decode -> back-project -> 3D log-odds update
-> 2D grid -> distance field (p50_ms, p99_ms), with the map accumulating over the whole walk.
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from agv_agent.depth_codec import decode_depth, encode_depth
from agv_agent.mapping.camera_mapper import CameraMapper, MapParams
from world_sim.camera import CameraParams, DepthCamera
from world_sim.geometry import obstacle_gap
from world_sim.scenario import load_scenario

DT = 0.1                  # control period [s]
SPEED = 0.5               # m/s
RADIUS = 0.2              # robot radius [m]
HEIGHT = 0.4              # robot height [m] (for rendering the others)


def add_arguments(parser):
    parser.add_argument("--frames", type=int, default=300, help="timed frames")
    parser.add_argument("--agvs", type=int, default=3, help="AGVs walking in the scene")
    parser.add_argument("--width", type=int, default=None, help="camera width [px]")
    parser.add_argument("--height", type=int, default=None, help="camera height [px]")
    parser.add_argument("--resolution", type=float, default=None, help="voxel edge [m]")
    parser.add_argument("--field-resolution", type=float, default=None, help="2D cell [m]")
    parser.add_argument("--pixel-stride", type=int, default=None, help="mapping pixel stride")
    parser.add_argument("--seed", type=int, default=0)


def _walk(sc, n_agvs: int, frames: int, rng: np.random.Generator) -> np.ndarray:
    """(frames, n_agvs, 3) poses of AGVs wandering the free space (turning away when blocked)."""
    b = sc.bounds
    poses = np.zeros((n_agvs, 3))
    for i in range(n_agvs):
        while True:
            p = rng.uniform([b.xmin + 0.5, b.ymin + 0.5, -math.pi], [b.xmax - 0.5, b.ymax - 0.5,
                                                                    math.pi])
            if obstacle_gap(sc.obstacles, p[0], p[1], RADIUS) > 0.2:
                poses[i] = p
                break
    out = np.zeros((frames, n_agvs, 3))
    turn = np.zeros(n_agvs)
    for k in range(frames):
        for i in range(n_agvs):
            turn[i] = 0.9 * turn[i] + rng.normal(0.0, 0.15)
            x, y, th = poses[i]
            th += turn[i] * DT * 4
            nx, ny = x + SPEED * DT * math.cos(th), y + SPEED * DT * math.sin(th)
            free = obstacle_gap(sc.obstacles, nx, ny, RADIUS) > 0.05 and \
                b.gap(nx, ny, RADIUS) > 0.05
            poses[i] = (nx, ny, th) if free else (x, y, th + 0.6)
        out[k] = poses
    return out


def _pct(samples, q) -> float:
    return round(float(np.percentile(np.asarray(samples) * 1e3, q)), 3)


def run(args) -> dict:
    sc = load_scenario("paper-random")
    cam_kw = {k: v for k, v in (("width", args.width), ("height", args.height)) if v}
    cam_params = CameraParams(**cam_kw)
    map_kw = {k: v for k, v in (("resolution", args.resolution),
                                ("field_resolution", args.field_resolution),
                                ("pixel_stride", args.pixel_stride)) if v}
    map_params = MapParams(**map_kw)
    rng = np.random.default_rng(args.seed)
    walk = _walk(sc, max(1, args.agvs), args.frames, rng)
    camera = DepthCamera(cam_params)
    mapper = CameraMapper(map_params, sc.bounds, RADIUS)

    render_t, encode_t, pipe_t, decode_t, update_t, field_t = [], [], [], [], [], []
    for k in range(args.frames):
        ego = walk[k, 0]
        others = np.column_stack([walk[k, 1:, :2], np.full(len(walk[k]) - 1, RADIUS),
                                  np.full(len(walk[k]) - 1, HEIGHT)])
        t0 = time.perf_counter()
        depth = camera.render(ego, sc.obstacles, sc.bounds, others, rng)
        t1 = time.perf_counter()
        png = encode_depth(depth)
        t2 = time.perf_counter()
        render_t.append(t1 - t0)
        encode_t.append(t2 - t1)

        neighbours = others[:, :3]
        t0 = time.perf_counter()
        img = decode_depth(png)
        t1 = time.perf_counter()
        mapper.update(img, camera.intrinsics, ego, neighbours)
        t2 = time.perf_counter()
        mapper.field()
        t3 = time.perf_counter()
        decode_t.append(t1 - t0)
        update_t.append(t2 - t1)
        field_t.append(t3 - t2)
        pipe_t.append(t3 - t0)

    p50 = _pct(pipe_t, 50)
    world = _pct(render_t, 50) + _pct(encode_t, 50)
    return {
        "frames": args.frames,
        "camera": dataclasses.asdict(cam_params),
        "mapping": dataclasses.asdict(map_params),
        "p50_ms": p50,
        "p99_ms": _pct(pipe_t, 99),
        "decode_p50_ms": _pct(decode_t, 50),
        "update_p50_ms": _pct(update_t, 50),
        "field_p50_ms": _pct(field_t, 50),
        "render_p50_ms": _pct(render_t, 50),
        "render_p99_ms": _pct(render_t, 99),
        "encode_p50_ms": _pct(encode_t, 50),
        "png_bytes_mean": int(np.mean([len(encode_depth(camera.render(walk[k, 0], sc.obstacles,
                                                                         sc.bounds)))
                                       for k in range(0, args.frames, max(1, args.frames // 10))])),
        "map_blocks": mapper.map.n_blocks,
        "map_bytes": mapper.map.memory_bytes(),
        "masked_points": mapper.masked_points,
        # share of one core a 16-AGV fleet at 10 Hz spends on perception (agents / world)
        "fleet16_agent_cores": round(16 * 10 * p50 / 1e3, 3),
        "fleet16_world_cores": round(16 * 10 * world / 1e3, 3),
    }
