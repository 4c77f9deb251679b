"""Decoded bus messages -> ROS 2 standard messages (rosbags typestore classes). No I/O.

The conventions are already ROS's (REP-103 axes and yaw, an optical camera frame, uint16 mm
depth, fx/fy/cx/cy, (v, omega) as a Twist), so this is a mapping, field by field:

  state  -> /{id}/odom                        nav_msgs/Odometry (the AGV's own estimate)
            /tf                               tf2_msgs/TFMessage  world -> {id}/base_link
  truth  -> /{id}/ground_truth                nav_msgs/Odometry (the world's true pose)
  cmd    -> /{id}/cmd_vel                     geometry_msgs/Twist
  plan   -> /{id}/plan                        nav_msgs/Path (chosen DWA trajectory)
            /{id}/mpc_prediction              nav_msgs/Path
  map    -> /{id}/map                         nav_msgs/OccupancyGrid
  sense  -> /{id}/camera/depth/image_raw      sensor_msgs/Image 16UC1 [mm]
            /{id}/camera/depth/camera_info    sensor_msgs/CameraInfo
            /tf_static                        {id}/base_link -> {id}/camera (first frame)
  events -> /rosout                           rcl_interfaces/Log

Header stamps are the message's sim time; `cmd` has none and takes the log's time.
"""
from __future__ import annotations

import json
import math

import numpy as np

from agv_agent import map_codec, protocol
from agv_agent.depth_codec import decode_depth

DISTRO_STORE = "ROS2_JAZZY"     # rosbags.typesys.Stores member the definitions come from
WORLD = "world"
TOPIC_TYPES = {   # topic pattern -> message type
    "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
    "/rosout": "rcl_interfaces/msg/Log",
    "/{id}/odom": "nav_msgs/msg/Odometry", "/{id}/ground_truth": "nav_msgs/msg/Odometry",
    "/{id}/cmd_vel": "geometry_msgs/msg/Twist", "/{id}/plan": "nav_msgs/msg/Path",
    "/{id}/mpc_prediction": "nav_msgs/msg/Path", "/{id}/map": "nav_msgs/msg/OccupancyGrid",
    "/{id}/camera/depth/image_raw": "sensor_msgs/msg/Image",
    "/{id}/camera/depth/camera_info": "sensor_msgs/msg/CameraInfo",
}
_LOG_LEVELS = {"collision": 40, "fault_start": 30, "fault_end": 30}   # rcl Log ERROR, WARN


def topic_type(topic: str) -> str:
    parts = topic.split("/", 2)
    generic = topic if topic in TOPIC_TYPES else "/{id}/" + (parts[2] if len(parts) > 2 else "")
    return TOPIC_TYPES[generic]


class Ros2Converter:
    """Stateful only for the camera mounts already sent on /tf_static."""

    def __init__(self, typestore, ns: str = protocol.DEFAULT_NS):
        self.T = typestore.types
        self.keys = protocol.Keys(ns)
        self.mounted: set[str] = set()
        self.bad_maps = self.bad_frames = 0

    # ------------------------------------------------------------------ building blocks
    def time(self, t: float):
        ns = max(0, round(t * 1e9))
        return self.T["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000,
                                                     nanosec=ns % 1_000_000_000)

    def header(self, t: float, frame: str):
        return self.T["std_msgs/msg/Header"](stamp=self.time(t), frame_id=frame)

    def vec(self, x=0.0, y=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))

    def quat(self, x=0.0, y=0.0, z=0.0, w=1.0):
        return self.T["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z),
                                                      w=float(w))

    def yaw(self, theta: float):
        return self.quat(z=math.sin(0.5 * theta), w=math.cos(0.5 * theta))

    def pose(self, x, y, theta=0.0, z=0.0):
        return self.T["geometry_msgs/msg/Pose"](
            position=self.T["geometry_msgs/msg/Point"](x=float(x), y=float(y), z=float(z)),
            orientation=self.yaw(theta))

    def transform(self, t, parent, child, xyz, q):
        return self.T["geometry_msgs/msg/TransformStamped"](
            header=self.header(t, parent), child_frame_id=child,
            transform=self.T["geometry_msgs/msg/Transform"](translation=self.vec(*xyz),
                                                            rotation=self.quat(*q)))

    def odometry(self, t, agent, x, y, theta, v, w):
        T = self.T
        cov = np.zeros(36)
        return T["nav_msgs/msg/Odometry"](
            header=self.header(t, WORLD), child_frame_id=f"{agent}/base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(x, y, theta),
                                                           covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=self.vec(v), angular=self.vec(z=w)),
                covariance=cov.copy()))

    def path(self, t, rows):
        T = self.T
        return T["nav_msgs/msg/Path"](header=self.header(t, WORLD), poses=[
            T["geometry_msgs/msg/PoseStamped"](header=self.header(t, WORLD),
                                               pose=self.pose(x, y, th))
            for x, y, th in np.asarray(rows, float).reshape(-1, 3)])

    # ------------------------------------------------------------------ messages
    def feed(self, key: str, msg_type: str, msg: dict, log_t: float) -> list[tuple[str, object]]:
        """(topic, message) pairs for one decoded bus message logged at sim time log_t."""
        agent = self.keys.agent_of(key)
        handler = getattr(self, f"_on_{msg_type}", None)
        if handler is None or (agent is None and msg_type in ("sense", "cmd")):
            return []
        return handler(agent, msg, log_t)

    def _on_state(self, agent, s, _log_t):
        if s.get("hello"):
            return []
        a, (x, y, th), t = s["id"], s["pose"], s["t"]
        tf = self.T["tf2_msgs/msg/TFMessage"](transforms=[self.transform(
            t, WORLD, f"{a}/base_link", (x, y, 0.0), (0.0, 0.0, math.sin(0.5 * th),
                                                      math.cos(0.5 * th)))])
        return [(f"/{a}/odom", self.odometry(t, a, x, y, th, s["v"], s["w"])), ("/tf", tf)]

    def _on_truth(self, _agent, m, _log_t):
        return [(f"/{a}/ground_truth", self.odometry(m["t"], a, x, y, th, v, w))
                for a, (x, y, th, v, w) in sorted(m["agents"].items())]

    def _on_cmd(self, agent, c, _log_t):
        return [(f"/{agent}/cmd_vel", self.T["geometry_msgs/msg/Twist"](
            linear=self.vec(c["v"]), angular=self.vec(z=c["w"])))]

    def _on_plan(self, _agent, p, _log_t):
        out = [(f"/{p['id']}/plan", self.path(p["t"], p["traj"]))]
        if p.get("mpc"):
            out.append((f"/{p['id']}/mpc_prediction", self.path(p["t"], p["mpc"])))
        return out

    def _on_map(self, _agent, m, _log_t):
        gm = map_codec.decode_map(m)
        if gm is None:
            self.bad_maps += 1
            return []
        T = self.T
        h, w = gm.cells.shape
        info = T["nav_msgs/msg/MapMetaData"](
            map_load_time=self.time(gm.t), resolution=gm.resolution, width=w, height=h,
            origin=self.pose(*gm.origin))
        return [(f"/{gm.agent}/map", T["nav_msgs/msg/OccupancyGrid"](
            header=self.header(gm.t, WORLD), info=info,
            data=gm.cells.reshape(-1).view(np.int8).copy()))]

    def _on_sense(self, agent, s, _log_t):
        from agv_tools.foxglove_scene import camera_mount

        intr = s.get("intrinsics")
        if s.get("depth") is None or not intr:
            return []
        depth = decode_depth(s["depth"])
        if depth is None:
            self.bad_frames += 1
            return []
        T, t, frame = self.T, s["t"], f"{agent}/camera"
        h, w = depth.shape
        img = T["sensor_msgs/msg/Image"](
            header=self.header(t, frame), height=h, width=w, encoding="16UC1", is_bigendian=0,
            step=2 * w, data=np.frombuffer(depth.astype("<u2").tobytes(), np.uint8))
        fx, fy, cx, cy = (float(intr[k]) for k in ("fx", "fy", "cx", "cy"))
        info = T["sensor_msgs/msg/CameraInfo"](
            header=self.header(t, frame), height=int(intr["height"]), width=int(intr["width"]),
            distortion_model="plumb_bob", d=np.zeros(5),
            k=np.array([fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0]), r=np.eye(3).ravel(),
            p=np.array([fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0]),
            binning_x=0, binning_y=0,
            roi=T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0,
                                                      do_rectify=False))
        out = [(f"/{agent}/camera/depth/image_raw", img),
               (f"/{agent}/camera/depth/camera_info", info)]
        if agent not in self.mounted:
            self.mounted.add(agent)
            xyz, q = camera_mount(intr)
            out.append(("/tf_static", T["tf2_msgs/msg/TFMessage"](transforms=[
                self.transform(t, f"{agent}/base_link", frame, xyz, q)])))
        return out

    def _on_events(self, _agent, e, _log_t):
        who = " ".join(str(e[k]) for k in ("a", "b") if e.get(k))
        text = f"{e['kind']} {who}".strip()
        if e["kind"] != "start" and e.get("detail"):
            text += " " + json.dumps(e["detail"], separators=(",", ":"), default=str)
        return [("/rosout", self.T["rcl_interfaces/msg/Log"](
            stamp=self.time(e["t"]), level=_LOG_LEVELS.get(e["kind"], 20), name="world",
            msg=text, file="", function="", line=0))]
