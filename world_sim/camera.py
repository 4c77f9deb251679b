"""The AGVs' depth camera: analytic, vectorised ray casting against the scene (paper §3 input).

Camera geometry (frames, intrinsics) lives in agv_agent.mapping.pinhole, shared with the agents'
back-projection. A pixel holds the z-depth (along the optical axis) in mm, 0 = no return.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agv_agent.mapping.pinhole import camera_rotation, make_intrinsics, pixel_rays
from agv_agent.obstacles import Bounds, Box, Cylinder


@dataclass(frozen=True)
class CameraParams:
    """Scenario `[camera]` keys. Defaults: a small RealSense-D435-like depth camera.

    64x32 pixels is the default because every world tick renders one frame per AGV (16-32 per
    control period on 2 cores) and every agent ray-traces every pixel into its map: at 87 deg
    that is 1.4 deg per column, ~6 cm between neighbouring rays at r_s = 2.5 m, about the 5 cm
    map voxel, so more pixels mostly re-trace the same voxels (bench: 80x40 costs the agent
    ~30 % more per frame, 48x24 ~35 % less with visible holes at range).
    """

    width: int = 64                  # pixels
    height: int = 32                 # pixels
    hfov_deg: float = 87.0           # horizontal field of view [deg]
    vfov_deg: float = 58.0           # vertical field of view [deg]
    range_max: float = 2.5           # r_s, the perception radius: farther returns read 0 [m]
    range_min: float = 0.1           # nearer returns read 0 [m]
    mount_height: float = 0.3        # optical centre above the floor [m]
    pitch_deg: float = 10.0          # tilt of the optical axis below the horizon [deg]
    # 5 Hz, half the control rate: the map is of static things and moves 16 cm between frames
    # at v_max, while each frame costs an agent ~4 ms (ray insertion); with frames staggered
    # across AGVs this is what keeps 16 AGVs real-time on 2 cores (`agv-fleet bench fleet`)
    rate_hz: float = 5.0             # frames per second
    depth_noise: float = 0.0025      # k in sigma = k * d^2 [1/m]: stereo-like error growth
    quantisation_mm: int = 1         # depth step of the uint16 image [mm]
    dropout: float = 0.01            # probability that a pixel has no return (reads 0)

    def __post_init__(self):
        if self.width < 1 or self.height < 1:
            raise ValueError("camera width and height must be >= 1")
        if not (0.0 < self.hfov_deg < 180.0 and 0.0 < self.vfov_deg < 180.0):
            raise ValueError("camera hfov_deg and vfov_deg must be in (0, 180)")
        if not (0.0 <= self.range_min < self.range_max <= 65.0):
            raise ValueError("camera needs 0 <= range_min < range_max <= 65 m (uint16 mm)")
        if self.mount_height <= 0.0:
            raise ValueError("camera mount_height must be > 0")
        if not -60.0 <= self.pitch_deg <= 60.0:
            raise ValueError("camera pitch_deg must be in [-60, 60]")
        if self.rate_hz <= 0.0 or self.depth_noise < 0.0 or self.quantisation_mm < 1:
            raise ValueError("camera rate_hz > 0, depth_noise >= 0, quantisation_mm >= 1")
        if not 0.0 <= self.dropout <= 1.0:
            raise ValueError("camera dropout must be a probability")


CULL_MARGIN = 0.2    # m beyond the range at which an obstacle is left out of a frame


def intrinsics(params: CameraParams) -> dict:
    """Pinhole intrinsics + mounting, sent with every frame so the agent can back-project."""
    return make_intrinsics(params.width, params.height, params.hfov_deg, params.vfov_deg,
                           params.range_max, params.range_min, params.mount_height,
                           params.pitch_deg)


def _slab(o, d, lo, hi):
    """Entry/exit ray parameters of the slab lo <= o + t d <= hi (broadcast; inf-safe)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - o) / d
        tb = (hi - o) / d
    return np.minimum(ta, tb), np.maximum(ta, tb)


def _nearest_cylinders(o, dirs, cyl):
    """Nearest entry parameter per ray into finite vertical cylinders cyl (M, 4): x, y, r, h."""
    dx, dy, dz = dirs[:, 0:1], dirs[:, 1:2], dirs[:, 2:3]
    px, py = o[0] - cyl[:, 0], o[1] - cyl[:, 1]
    a = np.maximum(dx * dx + dy * dy, 1e-12)
    b = dx * px + dy * py                              # half of the usual b
    c = px * px + py * py - cyl[:, 2] ** 2
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    t_in, t_out = (-b - root) / a, (-b + root) / a     # side wall (infinite cylinder)
    z_in, z_out = _slab(o[2], dz, 0.0, cyl[:, 3])      # between the floor and the top cap
    enter = np.maximum(t_in, z_in)
    leave = np.minimum(t_out, z_out)
    hit = (disc >= 0.0) & (enter <= leave) & (enter > 0.0)
    return np.where(hit, enter, np.inf).min(axis=1)


def _nearest_boxes(o, dirs, boxes):
    """Nearest entry parameter per ray into rotated boxes (M, 6): x, y, yaw, length, width, h."""
    c, s = np.cos(boxes[:, 2]), np.sin(boxes[:, 2])
    ox, oy = o[0] - boxes[:, 0], o[1] - boxes[:, 1]
    lox, loy = c * ox + s * oy, -s * ox + c * oy
    ldx = dirs[:, 0:1] * c + dirs[:, 1:2] * s
    ldy = -dirs[:, 0:1] * s + dirs[:, 1:2] * c
    x_in, x_out = _slab(lox, ldx, -0.5 * boxes[:, 3], 0.5 * boxes[:, 3])
    y_in, y_out = _slab(loy, ldy, -0.5 * boxes[:, 4], 0.5 * boxes[:, 4])
    z_in, z_out = _slab(o[2], dirs[:, 2:3], 0.0, boxes[:, 5])
    enter = np.maximum(np.maximum(x_in, y_in), z_in)
    leave = np.minimum(np.minimum(x_out, y_out), z_out)
    hit = (enter <= leave) & (enter > 0.0)
    return np.where(hit, enter, np.inf).min(axis=1)


@dataclass(frozen=True)
class StaticScene:
    """The fixed obstacles as the ray caster's arrays, converted once, not every frame."""

    cylinders: np.ndarray     # (M, 4) x, y, radius, height
    boxes: np.ndarray         # (M, 6) x, y, yaw, length, width, height


def static_scene(obstacles) -> StaticScene:
    cyl, box = [], []
    for ob in obstacles:
        if isinstance(ob, Cylinder):
            cyl.append((ob.center[0], ob.center[1], ob.radius, ob.height))
        elif isinstance(ob, Box):
            box.append((ob.center[0], ob.center[1], ob.yaw, ob.size[0], ob.size[1], ob.height))
        else:
            raise TypeError(f"cannot render obstacle {ob!r}")
    return StaticScene(np.asarray(cyl, dtype=float).reshape(-1, 4),
                       np.asarray(box, dtype=float).reshape(-1, 6))


class DepthCamera:
    """A camera with its rays precomputed; `render` is called once per frame."""

    def __init__(self, params: CameraParams):
        self.params = params
        self.intrinsics = intrinsics(params)
        self.rays = pixel_rays(self.intrinsics)            # (N, 3), z component 1
        self.ray_norm = np.linalg.norm(self.rays, axis=1)  # z-depth -> euclidean range

    def render(self, pose, obstacles, bounds: Bounds, others=None,
               rng: np.random.Generator | None = None) -> np.ndarray:
        """uint16 (H, W) z-depth image [mm] from the robot pose (x, y, theta); 0 = no return.

        obstacles: Cylinder/Box list, or its StaticScene (built once, as the world does);
        bounds: the outside is a wall of unlimited height;
        others: (K, 4) other AGVs as short cylinders (x, y, radius, height); rng: noise and
        dropout (None renders an ideal image).
        """
        p = self.params
        x, y, th = float(pose[0]), float(pose[1]), float(pose[2])
        o = np.array([x, y, p.mount_height])
        dirs = self.rays @ camera_rotation(th, p.pitch_deg).T   # t along dirs = z-depth
        reach = p.range_max / self.ray_norm.min()               # farthest z-depth of interest

        # floor z = 0, and the walls: where the ray leaves the bounds rectangle
        with np.errstate(divide="ignore"):
            t = np.where(dirs[:, 2] < 0.0, -o[2] / dirs[:, 2], np.inf)
        _, tx = _slab(x, dirs[:, 0], bounds.xmin, bounds.xmax)
        _, ty = _slab(y, dirs[:, 1], bounds.ymin, bounds.ymax)
        t = np.minimum(t, np.minimum(tx, ty))

        scene = obstacles if isinstance(obstacles, StaticScene) else static_scene(obstacles)
        cyl, box = scene.cylinders, scene.boxes
        if others is not None and len(others):
            cyl = np.vstack([cyl, np.asarray(others, dtype=float).reshape(-1, 4)])
        # cull what cannot be within range (bounding circles) ...
        cyl = cyl[np.hypot(cyl[:, 0] - x, cyl[:, 1] - y) - cyl[:, 2] <= reach]
        box = box[np.hypot(box[:, 0] - x, box[:, 1] - y)
                  - 0.5 * np.hypot(box[:, 3], box[:, 4]) <= reach]
        # ... and a box also by its footprint rectangle: the circles kept most of a
        # warehouse's long shelves, and boxes were 40 % of the world's CPU. The rectangle
        # cut lies CULL_MARGIN beyond the range: depth noise is added before the range gate
        # (sigma = depth_noise * d^2, 1.6 cm at 2.5 m), so only a box that far cannot return.
        if len(box):
            c, s = np.cos(box[:, 2]), np.sin(box[:, 2])
            dx, dy = x - box[:, 0], y - box[:, 1]
            gap = np.hypot(np.maximum(np.abs(c * dx + s * dy) - 0.5 * box[:, 3], 0.0),
                           np.maximum(np.abs(c * dy - s * dx) - 0.5 * box[:, 4], 0.0))
            box = box[gap <= reach + CULL_MARGIN]
        if len(cyl):
            t = np.minimum(t, _nearest_cylinders(o, dirs, cyl))
        if len(box):
            t = np.minimum(t, _nearest_boxes(o, dirs, box))
        return self._sensor_model(t, rng)

    def _sensor_model(self, depth: np.ndarray, rng) -> np.ndarray:
        """Range gate (on the euclidean range, so r_s is a true radius), noise, dropout, mm."""
        p = self.params
        if rng is not None and p.depth_noise > 0.0:
            finite = np.isfinite(depth)
            depth = depth.copy()
            depth[finite] += rng.normal(0.0, 1.0, finite.sum()) * p.depth_noise \
                * depth[finite] ** 2
        rng_m = depth * self.ray_norm
        valid = np.isfinite(depth) & (rng_m >= p.range_min) & (rng_m <= p.range_max)
        if rng is not None and p.dropout > 0.0:
            valid &= rng.random(depth.shape) >= p.dropout
        q = p.quantisation_mm
        mm = np.where(valid, np.round(np.where(valid, depth, 0.0) * 1000.0 / q) * q, 0.0)
        return np.clip(mm, 0, 65535).astype(np.uint16).reshape(p.height, p.width)


def render_depth(params: CameraParams, pose, obstacles, bounds: Bounds, others=None,
                 rng: np.random.Generator | None = None) -> np.ndarray:
    """One frame without keeping a DepthCamera (the world should keep one per AGV)."""
    return DepthCamera(params).render(pose, obstacles, bounds, others, rng)
