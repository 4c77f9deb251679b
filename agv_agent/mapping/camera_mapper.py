"""The agent's perception pipeline: depth frame -> 3D log-odds map -> 2D grid -> distance field.

    depth (uint16 mm) + intrinsics + pose --back-project--> points (world)
      --mask neighbours--> OccupancyMap3D.insert_rays (eq 14, free-space clearing)
      --voxel changes--> FlatGrid (eq 15, height band) --on demand--> DistanceField

Unknown space is free for planning by default: the planner only looks ~2-3 m ahead, which is
inside the camera's view, and the world's bounds are known walls (DistanceField pads the border
solid). `unknown_policy = "occupied"` treats never-observed ground cells as obstacles instead.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from agv_agent.mapping.flatten import FlatGrid
from agv_agent.mapping.grid import DistanceField
from agv_agent.mapping.occupancy3d import OccupancyMap3D
from agv_agent.mapping.pinhole import camera_origin, camera_rotation, check_intrinsics, pixel_rays

UNKNOWN_POLICIES = ("free", "occupied")


@dataclass(frozen=True)
class MapParams:
    """Scenario `[mapping]` keys. Probabilities default to OctoMap's."""

    resolution: float = 0.05           # voxel edge of the 3D map [m]
    field_resolution: float = 0.05     # cell of the 2D grid and its distance field [m]
    band_min: float = 0.1              # eq 15 height band: voxel centres in [band_min,
    band_max: float = 0.5              #   band_max] are projected [m]; the floor is left out
    sigma1_deg: float = 90.0           # eq 15 sigma_1; 90 = orthogonal projection [deg]
    sigma2_deg: float = 0.0            # eq 15 sigma_2, direction of the oblique shift [deg]
    prob_hit: float = 0.7              # P(occupied | return in the voxel)   (eq 14 L(n|z))
    prob_miss: float = 0.4             # P(occupied | ray passed through)
    clamp_min: float = 0.1192          # log-odds clamping as probabilities: OctoMap's -2.0 and
    clamp_max: float = 0.971           #   3.5 in log-odds (often quoted as 0.12 / 0.97)
    occupancy_threshold: float = 0.5   # occupied when P >= this (eq 14 prior: unknown = 0.5)
    map_height: float = 1.0            # voxels above this height are not stored [m]
    clear_no_return: bool = True       # a pixel without return clears its ray to range_max
    unknown_policy: str = "free"       # "free" | "occupied" for never-observed ground cells
    neighbour_margin: float = 0.1      # returns within radius + this of a neighbour are dropped
    pixel_stride: int = 1              # use every n-th pixel row and column (speed knob)
    field_max_distance: float = 3.0    # distances beyond read as this [m] (the planner caps
                                       #   dist at D = 2 m); lets a frame rebuild only the
                                       #   field near what changed. 0 = uncapped, full rebuild
    block_bits: int = 4                # 3D map blocks are 2^bits voxels per edge

    def __post_init__(self):
        if not (self.resolution > 0 and self.field_resolution > 0):
            raise ValueError("mapping resolution and field_resolution must be > 0")
        if not 0.0 <= self.band_min < self.band_max <= self.map_height:
            raise ValueError("mapping needs 0 <= band_min < band_max <= map_height")
        if not 0.0 < self.sigma1_deg < 180.0:
            raise ValueError("mapping sigma1_deg must be in (0, 180)")
        probs = (self.prob_hit, self.prob_miss, self.clamp_min, self.clamp_max,
                 self.occupancy_threshold)
        if not all(0.0 < p < 1.0 for p in probs):
            raise ValueError("mapping probabilities must be in (0, 1)")
        if not (self.prob_miss < 0.5 < self.prob_hit and self.clamp_min < self.clamp_max):
            raise ValueError("mapping needs prob_miss < 0.5 < prob_hit, clamp_min < clamp_max")
        if self.unknown_policy not in UNKNOWN_POLICIES:
            raise ValueError(f"mapping unknown_policy must be one of {UNKNOWN_POLICIES}")
        if self.neighbour_margin < 0 or self.pixel_stride < 1 or not 2 <= self.block_bits <= 6:
            raise ValueError("mapping neighbour_margin >= 0, pixel_stride >= 1, block_bits 2..6")
        if self.field_max_distance < 0:
            raise ValueError("mapping field_max_distance must be >= 0 (0 = uncapped)")


def grid_shape(bounds, cell: float) -> tuple[int, int]:
    """(rows, cols) of a grid covering the bounds, as world_sim.geometry.rasterize makes it."""
    return (math.ceil((bounds.ymax - bounds.ymin) / cell),
            math.ceil((bounds.xmax - bounds.xmin) / cell))


class CameraMapper:
    """One AGV's map, fed one depth frame per control cycle.

    `prior_occupied` (bool, grid_shape(bounds, field_resolution)) is OR-ed into the camera map,
    e.g. a floor plan from world_sim.geometry.rasterize at the same resolution.
    """

    def __init__(self, params: MapParams, bounds, robot_radius: float = 0.2,
                 prior_occupied: np.ndarray | None = None):
        self.params = params
        self.bounds = bounds
        self.robot_radius = float(robot_radius)
        res = params.resolution
        key_min = (math.floor(bounds.xmin / res), math.floor(bounds.ymin / res), 0)
        key_max = (math.ceil(bounds.xmax / res) - 1, math.ceil(bounds.ymax / res) - 1,
                   max(0, math.ceil(params.map_height / res) - 1))
        self.map = OccupancyMap3D(res, params.prob_hit, params.prob_miss, params.clamp_min,
                                  params.clamp_max, params.occupancy_threshold,
                                  key_min, key_max, params.block_bits)
        self.origin2d = (float(bounds.xmin), float(bounds.ymin))
        shape = grid_shape(bounds, params.field_resolution)
        self.flat = FlatGrid(self.origin2d, shape, params.field_resolution, res,
                             (params.band_min, params.band_max), params.sigma1_deg,
                             params.sigma2_deg)
        if prior_occupied is not None and np.shape(prior_occupied) != shape:
            raise ValueError(f"prior_occupied must have shape {shape}")
        self.prior = None if prior_occupied is None else np.asarray(prior_occupied, bool)
        self._field: DistanceField | None = None
        self._dist: np.ndarray | None = None       # the field's arrays, updated by window
        self._occ: np.ndarray | None = None
        self._rays_for: tuple | None = None
        self._rays: np.ndarray | None = None
        self.frames = 0            # frames inserted
        self.rejected = 0          # frames refused (bad intrinsics / shape)
        self.masked_points = 0     # returns dropped as neighbours (ghost masking)

    # ---- per frame -----------------------------------------------------------------------
    def update(self, depth: np.ndarray, intrinsics: dict, pose, neighbours_xyr=None) -> bool:
        """Insert one frame taken at robot pose (x, y, theta). neighbours_xyr: (K, 3) x, y,
        radius of the other AGVs as reported over the radio. False (and counted) when the frame
        does not fit its intrinsics; the map is then unchanged."""
        p = self.params
        if check_intrinsics(intrinsics) is not None or not isinstance(depth, np.ndarray) \
                or depth.shape != (int(intrinsics["height"]), int(intrinsics["width"])) \
                or np.shape(pose) != (3,) or not np.all(np.isfinite(np.asarray(pose, float))):
            self.rejected += 1
            return False
        origin = camera_origin(intrinsics, pose)
        dirs = self._pixel_rays(intrinsics) @ camera_rotation(float(pose[2]),
                                                              intrinsics["pitch_deg"]).T
        z = depth[::p.pixel_stride, ::p.pixel_stride].ravel() * float(intrinsics["depth_scale"])
        ret = z > 0.0
        points = origin + dirs[ret] * z[ret, None]
        keep = self._not_neighbour(points, neighbours_xyr)
        self.masked_points += int(len(keep) - keep.sum())
        ends = points
        if p.clear_no_return and not ret.all():
            far = dirs[~ret]
            far = far * (float(intrinsics["range_max"]) / np.linalg.norm(far, axis=1))[:, None]
            ends = np.concatenate([points, origin + far])
        change = self.map.insert_rays(origin, ends, points[keep])
        occ_changed, known_changed = self.flat.apply(change)
        if occ_changed or (known_changed and p.unknown_policy == "occupied"):
            self._field = None
        self.frames += 1
        return True

    def occupancy(self, rows=slice(None), cols=slice(None)) -> np.ndarray:
        """The 2D occupancy grid (rows = y) the distance field is built from (or a window)."""
        occ = self.flat.occupied_count[rows, cols] > 0
        if self.params.unknown_policy == "occupied":
            occ |= self.flat.known_count[rows, cols] == 0
        return occ if self.prior is None else occ | self.prior[rows, cols]

    def field(self) -> DistanceField:
        """The obstacle distance field; rebuilt only after a frame changed the 2D grid, and
        then (with field_max_distance > 0) only around the cells that changed."""
        if self._field is not None:
            return self._field
        p = self.params
        box = self.flat.take_dirty(p.unknown_policy == "occupied")
        if self._dist is None or p.field_max_distance <= 0 or box is None:
            f = DistanceField.from_occupancy(self.occupancy(), self.origin2d,
                                             p.field_resolution)
            if p.field_max_distance > 0:
                np.minimum(f.dist, np.float32(p.field_max_distance), out=f.dist)
            self._dist, self._occ = f.dist, f.occupied
        else:
            self._update_window(box)
        self._field = DistanceField(self.origin2d, p.field_resolution, self._dist.copy(),
                                    self._occ.copy())
        return self._field

    # ---- internals -----------------------------------------------------------------------
    def _update_window(self, box) -> None:
        """Recompute the capped field on the changed box grown by the cap.

        A cell farther than the cap from every changed cell keeps its capped value; a cell
        within it whose nearest obstacle is within the cap finds that obstacle inside the box
        grown by twice the cap, so a distance transform of that window is exact there."""
        p = self.params
        h, w = self._dist.shape
        m = int(np.ceil(p.field_max_distance / p.field_resolution)) + 1
        r0, r1, c0, c1 = box
        ir0, ir1, ic0, ic1 = max(r0 - m, 0), min(r1 + m, h - 1), max(c0 - m, 0), min(c1 + m, w - 1)
        or0, or1, oc0, oc1 = max(ir0 - m, 0), min(ir1 + m, h - 1), max(ic0 - m, 0), \
            min(ic1 + m, w - 1)
        occ = self.occupancy(slice(or0, or1 + 1), slice(oc0, oc1 + 1))
        # the world's border is solid (as DistanceField.from_occupancy pads it); a window edge
        # inside the world is not: cv2 treats beyond the image as free
        pad = ((int(or0 == 0), int(or1 == h - 1)), (int(oc0 == 0), int(oc1 == w - 1)))
        free = np.pad(~occ, pad, constant_values=False).astype(np.uint8)
        d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        d = d[pad[0][0]:d.shape[0] - pad[0][1], pad[1][0]:d.shape[1] - pad[1][1]]
        d = np.minimum(d * np.float32(p.field_resolution), np.float32(p.field_max_distance))
        self._dist[ir0:ir1 + 1, ic0:ic1 + 1] = d[ir0 - or0:ir1 - or0 + 1, ic0 - oc0:ic1 - oc0 + 1]
        self._occ[ir0:ir1 + 1, ic0:ic1 + 1] = occ[ir0 - or0:ir1 - or0 + 1,
                                                  ic0 - oc0:ic1 - oc0 + 1]

    def _pixel_rays(self, intr: dict) -> np.ndarray:
        key = tuple(float(intr[k]) for k in ("fx", "fy", "cx", "cy", "width", "height"))
        if key != self._rays_for:
            self._rays = pixel_rays(intr, self.params.pixel_stride)
            self._rays_for = key
        return self._rays

    def _not_neighbour(self, points: np.ndarray, neighbours_xyr) -> np.ndarray:
        """Mask of returns that are not on a radio-reported neighbour (ghost suppression)."""
        keep = np.ones(len(points), bool)
        if neighbours_xyr is None or not len(neighbours_xyr) or not len(points):
            return keep
        nb = np.asarray(neighbours_xyr, float).reshape(-1, 3)
        nb = nb[np.all(np.isfinite(nb), axis=1)]
        for x, y, r in nb:
            reach = r + self.params.neighbour_margin
            keep &= (points[:, 0] - x) ** 2 + (points[:, 1] - y) ** 2 > reach * reach
        return keep
