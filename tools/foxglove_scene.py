"""Decoded bus messages -> Foxglove's well-known messages (foxglove-sdk types). No I/O.

`FoxgloveScene.feed(key, msg_type, msg)` returns `(topic, message)` pairs; a sink
(agv_tools.foxglove_export) logs them on channels named by `topics(agents)`. Frames:

  world -> {id}/base_link (true pose, truth) -> {id}/camera (optical: x right, y down, z ahead)

Topics:
  /tf                          FrameTransforms   every truth; the camera mount once its
                                                 intrinsics are known
  /world/obstacles             SceneUpdate       bounds, obstacles, goals (re-sent every
                                                 resend_every_s so a late viewer has them)
  /world/links                 SceneUpdate       radio links (green: both ways, orange: one)
  /{id}/scene                  SceneUpdate       body disc + heading in the mode's colour,
                                                 chosen DWA trajectory, MPC prediction, V_d region
  /{id}/map                    Grid              the AGV's 2D map (int8 occupancy: -1, 0, 100)
  /{id}/camera/depth           CompressedImage   the depth frame as an 8-bit PNG for display
                                                 (depth_preview; the log and the ROS 2
                                                 export keep the millimetres)
  /{id}/camera/calibration     CameraCalibration its pinhole intrinsics
  /{id}/state                  JSON              the state message (v, w, mode...: plots)
  /fleet/gaps                  JSON              gap to the nearest AGV per AGV, and the least
  /events                      Log               every world event
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass

import cv2
import numpy as np
from foxglove import messages as fm
from scipy.spatial.transform import Rotation

from agv_agent import map_codec, protocol
from agv_agent.depth_codec import decode_depth
from agv_agent.mapping.pinhole import camera_rotation
from agv_agent.obstacles import Box, Cylinder
from world_sim.scenario import obstacles_from_tables

WORLD = "world"
MODE_COLOURS = {"driving": (0.17, 0.63, 0.17), "yielding": (1.0, 0.6, 0.0),
                "retreating": (0.58, 0.4, 0.74), "arrived": (0.12, 0.47, 0.71),
                "stopped": (0.84, 0.15, 0.16)}
_PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]
GAPS_SCHEMA = {"type": "object", "properties": {
    "min_m": {"type": "number"},
    "agents": {"type": "object", "additionalProperties": {"type": "number"}}}}


@dataclass(frozen=True)
class SceneParams:
    reach_time_s: float = 1.0       # horizon of the drawn V_d region [s]
    body_height: float = 0.3        # [m]
    line_z: float = 0.02            # lines float this far above the floor [m]
    resend_every_s: float = 5.0     # sim seconds between re-sends of the static scene


def base_link(agent: str) -> str:
    return f"{agent}/base_link"


def camera_frame(agent: str) -> str:
    return f"{agent}/camera"


def topics(agents) -> dict[str, str]:
    """topic -> message type name (a foxglove.messages class, or "json:SCHEMA")."""
    out = {"/tf": "FrameTransforms", "/world/obstacles": "SceneUpdate",
           "/world/links": "SceneUpdate", "/fleet/gaps": "json:agv.gaps", "/events": "Log"}
    for a in agents:
        out.update({f"/{a}/scene": "SceneUpdate", f"/{a}/map": "Grid",
                    f"/{a}/camera/depth": "CompressedImage",
                    f"/{a}/camera/calibration": "CameraCalibration",
                    f"/{a}/state": "json:agv.state"})
    return out


def json_schemas() -> dict[str, dict]:
    return {"agv.gaps": GAPS_SCHEMA, "agv.state": protocol.json_schema("state")}


def stamp(t: float) -> fm.Timestamp:
    ns = max(0, round(t * 1e9))
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def yaw_quaternion(theta: float) -> fm.Quaternion:
    return fm.Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))


def camera_mount(intrinsics: dict) -> tuple[tuple, tuple]:
    """base_link -> camera: translation and (x, y, z, w) rotation of the optical frame."""
    q = Rotation.from_matrix(camera_rotation(0.0, float(intrinsics["pitch_deg"]))).as_quat()
    return (0.0, 0.0, float(intrinsics["mount_height"])), tuple(float(v) for v in q)


def _colour(rgb, a: float = 1.0) -> fm.Color:
    r, g, b = (c / 255.0 if max(rgb) > 1.0 else c for c in rgb)
    return fm.Color(r=float(r), g=float(g), b=float(b), a=a)


def _points(xy, z: float) -> list[fm.Point3]:
    return [fm.Point3(x=float(p[0]), y=float(p[1]), z=z) for p in np.asarray(xy, float)
            .reshape(-1, 2)]


def _pose(x=0.0, y=0.0, z=0.0, theta=0.0) -> fm.Pose:
    return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=float(z)),
                   orientation=yaw_quaternion(theta))


def _line(xy, z: float, colour: fm.Color, thickness: float,
          kind=fm.LinePrimitiveLineType.LineStrip) -> fm.LinePrimitive:
    return fm.LinePrimitive(type=kind, pose=_pose(), thickness=thickness, scale_invariant=False,
                            points=_points(xy, z), color=colour)


def calibration(intr: dict, t: float, frame: str) -> fm.CameraCalibration:
    fx, fy, cx, cy = (float(intr[k]) for k in ("fx", "fy", "cx", "cy"))
    return fm.CameraCalibration(
        timestamp=stamp(t), frame_id=frame, width=int(intr["width"]), height=int(intr["height"]),
        distortion_model="plumb_bob", D=[0.0] * 5, K=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0])


def depth_preview(png: bytes, intr: dict) -> bytes | None:
    """The world's 16-bit mm depth PNG -> an 8-bit PNG, 0 = no return, 1..255 = near..range_max.
    A browser decodes a PNG to 8 bits a channel, which puts a 3 m camera's mm depths in the
    lowest 5 % of the grey range: a black image."""
    depth = decode_depth(png)
    if depth is None:
        return None
    far = float(intr.get("range_max", 0.0)) / float(intr.get("depth_scale", 0.001))
    if not far > 0:
        return None
    img = np.where(depth > 0, 1.0 + 254.0 * np.minimum(depth / far, 1.0), 0.0)
    ok, buf = cv2.imencode(".png", np.rint(img).astype(np.uint8))
    return buf.tobytes() if ok else None


def grid(m: map_codec.GridMap) -> fm.Grid:
    w = m.cells.shape[1]
    return fm.Grid(
        timestamp=stamp(m.t), frame_id=WORLD, pose=_pose(m.origin[0], m.origin[1]),
        column_count=w, cell_size=fm.Vector2(x=m.resolution, y=m.resolution),
        row_stride=w, cell_stride=1,
        fields=[fm.PackedElementField(name="occupancy", offset=0,
                                      type=fm.PackedElementFieldNumericType.Int8)],
        data=m.cells.tobytes())


class FoxgloveScene:
    """Stateful like the rerun FleetLogger (poses, modes, the start event's floor plan)."""

    def __init__(self, ns: str = protocol.DEFAULT_NS, params: SceneParams | None = None):
        self.keys = protocol.Keys(ns)
        self.p = params or SceneParams()
        self.t = 0.0
        self.start: dict = {}
        self.radius: dict[str, float] = {}
        self.colour: dict[str, tuple] = {}
        self.mode: dict[str, str] = {}
        self.pose: dict[str, tuple] = {}
        self.mounts: dict[str, tuple] = {}
        self.next_resend_t = math.inf
        self.bad_maps = self.bad_frames = 0

    def _col(self, agent: str) -> tuple:
        if agent not in self.colour:
            self.colour[agent] = _PALETTE[len(self.colour) % len(_PALETTE)]
        return self.colour[agent]

    def feed(self, key: str, msg_type: str, msg: dict) -> list[tuple[str, object]]:
        t = msg.get("t")
        if isinstance(t, (int, float)):
            self.t = float(t)
        if msg_type == "sense":
            out = self._on_sense(self.keys.agent_of(key), msg)
        else:
            handler = getattr(self, f"_on_{msg_type}", None)
            out = handler(msg) if handler is not None else []
        if self.t >= self.next_resend_t:
            self.next_resend_t = self.t + self.p.resend_every_s
            out.append(("/world/obstacles", self._static_scene()))
        return out

    # ------------------------------------------------------------------ handlers
    def _on_events(self, e: dict) -> list:
        out = []
        kind = e["kind"]
        if kind == "start":
            self.start = e.get("detail") or {}
            for a, info in sorted((self.start.get("agents_info") or {}).items()):
                self.radius[a] = float(info["radius"])
                self._col(a)
            out.append(("/world/obstacles", self._static_scene()))
            self.next_resend_t = self.t + self.p.resend_every_s
        level = fm.LogLevel.Error if kind == "collision" else (
            fm.LogLevel.Warning if "fault" in kind else fm.LogLevel.Info)
        who = " ".join(str(e[k]) for k in ("a", "b") if e.get(k))
        text = f"{kind} {who}".strip()
        if kind != "start" and e.get("detail"):
            text += " " + json.dumps(e["detail"], separators=(",", ":"), default=str)
        out.append(("/events", fm.Log(timestamp=stamp(e["t"]), level=level,
                                      message=text[:2000], name="world")))
        return out

    def _static_scene(self) -> fm.SceneUpdate:
        d, z = self.start, self.p.line_z
        cylinders, cubes, lines, spheres = [], [], [], []
        if d.get("bounds"):
            x0, y0, x1, y1 = d["bounds"]
            lines.append(_line([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], z,
                               _colour((40, 40, 40)), 0.03, fm.LinePrimitiveLineType.LineLoop))
        grey = _colour((120, 120, 120))
        for o in obstacles_from_tables(d.get("obstacles", [])):
            if isinstance(o, Cylinder):
                cylinders.append(fm.CylinderPrimitive(
                    pose=_pose(*o.center, 0.5 * o.height),
                    size=fm.Vector3(x=2 * o.radius, y=2 * o.radius, z=o.height),
                    bottom_scale=1.0, top_scale=1.0, color=grey))
            elif isinstance(o, Box):
                cubes.append(fm.CubePrimitive(
                    pose=_pose(*o.center, 0.5 * o.height, o.yaw),
                    size=fm.Vector3(x=o.size[0], y=o.size[1], z=o.height), color=grey))
        for a, info in sorted((d.get("agents_info") or {}).items()):
            spheres.append(fm.SpherePrimitive(pose=_pose(*info["goal"][:2], z),
                                              size=fm.Vector3(x=0.16, y=0.16, z=0.16),
                                              color=_colour(self._col(a))))
        return fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(self.t), frame_id=WORLD, id="floor_plan", cylinders=cylinders,
            cubes=cubes, lines=lines, spheres=spheres)])

    def _on_truth(self, m: dict) -> list:
        tfs, out = [], []
        ts = stamp(m["t"])
        for a, (x, y, th, _v, _w) in sorted(m["agents"].items()):
            self.pose[a] = (x, y, th)
            tfs.append(fm.FrameTransform(
                timestamp=ts, parent_frame_id=WORLD, child_frame_id=base_link(a),
                translation=fm.Vector3(x=float(x), y=float(y), z=0.0),
                rotation=yaw_quaternion(th)))
            if a in self.mounts:
                (tx, ty, tz), (qx, qy, qz, qw) = self.mounts[a]
                tfs.append(fm.FrameTransform(
                    timestamp=ts, parent_frame_id=base_link(a), child_frame_id=camera_frame(a),
                    translation=fm.Vector3(x=tx, y=ty, z=tz),
                    rotation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw)))
            out.append((f"/{a}/scene", self._body(a, m["t"])))
        out.insert(0, ("/tf", fm.FrameTransforms(transforms=tfs)))
        ids = sorted(m["agents"])
        if len(ids) >= 2:
            xy = np.array([m["agents"][i][:2] for i in ids], float)
            rad = np.array([self.radius.get(i, 0.2) for i in ids])
            gap = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) \
                - rad[:, None] - rad[None, :]
            np.fill_diagonal(gap, np.inf)
            nearest = gap.min(axis=1)
            gaps = {i: float(g) for i, g in zip(ids, nearest, strict=True)}
            out.append(("/fleet/gaps", {"min_m": float(nearest.min()), "agents": gaps}))
        return out

    def _body(self, a: str, t: float) -> fm.SceneUpdate:
        r, h = self.radius.get(a, 0.2), self.p.body_height
        colour = _colour(MODE_COLOURS.get(self.mode.get(a, ""), (0.5, 0.5, 0.5)), 0.9)
        return fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(t), frame_id=base_link(a), id=f"{a}/body", frame_locked=True,
            cylinders=[fm.CylinderPrimitive(pose=_pose(z=0.5 * h),
                                            size=fm.Vector3(x=2 * r, y=2 * r, z=h),
                                            bottom_scale=1.0, top_scale=1.0, color=colour)],
            arrows=[fm.ArrowPrimitive(pose=_pose(z=h + self.p.line_z), shaft_length=1.1 * r,
                                      shaft_diameter=0.04, head_length=0.4 * r,
                                      head_diameter=0.1, color=_colour(self._col(a)))],
            texts=[fm.TextPrimitive(pose=_pose(z=h + 0.15), billboard=True, font_size=14.0,
                                    scale_invariant=True, color=_colour((20, 20, 20)),
                                    text=f"{a} {self.mode.get(a, '')}".strip())])])

    def _on_state(self, s: dict) -> list:
        if s.get("hello"):
            return []
        from agv_tools.viewer import region_outline

        a = s["id"]
        changed = self.mode.get(a) != s["mode"]
        self.mode[a] = s["mode"]
        out = [(f"/{a}/state", {k: v for k, v in s.items() if k != protocol.VERSION_KEY})]
        region = region_outline(s, self.p.reach_time_s)
        out.append((f"/{a}/scene", fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(s["t"]), frame_id=WORLD, id=f"{a}/vd_region",
            lines=[_line(region, self.p.line_z, _colour(self._col(a)), 0.015)])])))
        if changed and a in self.pose:
            out.append((f"/{a}/scene", self._body(a, s["t"])))
        return out

    def _on_plan(self, p: dict) -> list:
        a, z = p["id"], self.p.line_z
        lines = []
        traj = np.asarray(p["traj"], float).reshape(-1, 3)
        if len(traj) >= 2:
            lines.append(_line(traj[:, :2], 1.5 * z, _colour(self._col(a)), 0.04))
        if p.get("mpc"):
            mpc = np.asarray(p["mpc"], float).reshape(-1, 3)
            if len(mpc) >= 2:
                lines.append(_line(mpc[:, :2], 2.5 * z, _colour((20, 20, 20)), 0.02))
        return [(f"/{a}/scene", fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(p["t"]), frame_id=WORLD, id=f"{a}/plan", lines=lines)]))]

    def _on_links(self, m: dict) -> list:
        pairs: dict[tuple, int] = {}
        for rx, row in m["hear"].items():
            for tx in row:
                if tx != rx:
                    pair = tuple(sorted((rx, tx)))
                    pairs[pair] = pairs.get(pair, 0) + 1
        pts, colours = [], []
        for (a, b), n in sorted(pairs.items()):
            if a in self.pose and b in self.pose:
                c = _colour((40, 170, 60) if n >= 2 else (240, 150, 30))
                pts += [self.pose[a][:2], self.pose[b][:2]]
                colours += [c, c]
        line = fm.LinePrimitive(type=fm.LinePrimitiveLineType.LineList, pose=_pose(),
                                thickness=0.015, points=_points(pts, self.p.line_z),
                                colors=colours, color=_colour((40, 170, 60)))
        return [("/world/links", fm.SceneUpdate(entities=[fm.SceneEntity(
            timestamp=stamp(m["t"]), frame_id=WORLD, id="links", lines=[line])]))]

    def _on_map(self, m: dict) -> list:
        gm = map_codec.decode_map(m)
        if gm is None:
            self.bad_maps += 1
            return []
        return [(f"/{gm.agent}/map", grid(gm))]

    def _on_sense(self, agent: str | None, s: dict) -> list:
        """A sense message (its key names the agent): the depth frame and its calibration."""
        if agent is None or s.get("depth") is None or not s.get("intrinsics"):
            return []
        intr = s["intrinsics"]
        if agent not in self.mounts and "pitch_deg" in intr and "mount_height" in intr:
            self.mounts[agent] = camera_mount(intr)
        frame = camera_frame(agent)
        preview = depth_preview(s["depth"], intr)
        if preview is None:
            self.bad_frames += 1
            return []
        return [(f"/{agent}/camera/depth", fm.CompressedImage(
                    timestamp=stamp(s["t"]), frame_id=frame, data=preview, format="png")),
                (f"/{agent}/camera/calibration", calibration(intr, s["t"], frame))]
