"""Pinhole camera geometry shared by the world's renderer and the agent's back-projection.

Camera frame is OpenCV's: x right, y down, z along the optical axis. The camera sits above the
robot's centre at `mount_height`, looks along the heading, tilted down by `pitch_deg`. Depth
pixels are z-depth (along the optical axis), so a pixel's point is depth * (x/z, y/z, 1).
"""
from __future__ import annotations

import math

import numpy as np

INTRINSIC_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "depth_scale", "range_max",
                  "mount_height", "pitch_deg")


def make_intrinsics(width: int, height: int, hfov_deg: float, vfov_deg: float, range_max: float,
                    range_min: float, mount_height: float, pitch_deg: float) -> dict:
    """The intrinsics dict of the sense message (depth_scale: metres per uint16 unit)."""
    fx = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    fy = 0.5 * height / math.tan(math.radians(vfov_deg) / 2.0)
    return {"fx": fx, "fy": fy, "cx": 0.5 * (width - 1), "cy": 0.5 * (height - 1),
            "width": int(width), "height": int(height), "depth_scale": 0.001,
            "range_max": float(range_max), "range_min": float(range_min),
            "mount_height": float(mount_height), "pitch_deg": float(pitch_deg)}


def check_intrinsics(intr) -> str | None:
    """Why an intrinsics dict from the wire is unusable, or None when it is fine."""
    if not isinstance(intr, dict):
        return "intrinsics is not a map"
    for k in INTRINSIC_KEYS:
        v = intr.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"intrinsics.{k} missing or not a finite number"
    if intr["fx"] <= 0 or intr["fy"] <= 0 or intr["depth_scale"] <= 0 or intr["range_max"] <= 0:
        return "intrinsics fx, fy, depth_scale and range_max must be > 0"
    if intr["width"] < 1 or intr["height"] < 1 or intr["width"] * intr["height"] > 1 << 20:
        return "intrinsics width/height out of range"
    return None


def pixel_rays(intr: dict, stride: int = 1) -> np.ndarray:
    """(N, 3) camera-frame rays (x/z, y/z, 1), row-major over every `stride`-th row and column."""
    u = (np.arange(0, int(intr["width"]), stride) - intr["cx"]) / intr["fx"]
    v = (np.arange(0, int(intr["height"]), stride) - intr["cy"]) / intr["fy"]
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)], axis=1)


def camera_rotation(theta: float, pitch_deg: float) -> np.ndarray:
    """World-from-camera rotation: columns are the camera's x (right), y (down), z (optical)."""
    c, s = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(math.radians(pitch_deg)), math.sin(math.radians(pitch_deg))
    fwd, up = np.array([c, s, 0.0]), np.array([0.0, 0.0, 1.0])
    right = np.array([s, -c, 0.0])
    optical = cp * fwd - sp * up
    down = -sp * fwd - cp * up
    return np.stack([right, down, optical], axis=1)


def camera_origin(intr: dict, pose) -> np.ndarray:
    return np.array([float(pose[0]), float(pose[1]), float(intr["mount_height"])])


def world_rays(intr: dict, pose, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Camera origin (3,) and world-frame pixel rays (N, 3) scaled so that t = z-depth."""
    dirs = pixel_rays(intr, stride) @ camera_rotation(float(pose[2]), intr["pitch_deg"]).T
    return camera_origin(intr, pose), dirs


def backproject(depth: np.ndarray, intr: dict, pose, stride: int = 1):
    """Depth image + intrinsics + robot pose (x, y, theta) -> (origin (3,), points (M, 3)).

    Only pixels with a return (non-zero) give points; they are in the world frame.
    """
    origin, dirs = world_rays(intr, pose, stride)
    z = np.asarray(depth)[::stride, ::stride].ravel() * float(intr["depth_scale"])
    ok = z > 0.0
    return origin, origin + dirs[ok] * z[ok, None]
