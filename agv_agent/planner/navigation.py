"""Where the heading term aims: a carrot on the map's shortest path to the goal.

Pure goal-bearing DWA stalls when a pillar sits on the straight line to the goal (it does in the
paper's own random scenario: agv1's line runs through the centre of the pillar at [5, 4]). The
navigation function is a coarse grid Dijkstra cost-to-go from the goal over cells whose obstacle
clearance exceeds the robot radius; the carrot is the farthest point of the descending path
within `lookahead` that is in line of sight. In free space it lies on the straight line to the
goal, so the heading term is the classic one there.

On a floor larger than `window` the fine grid covers only a window of that size around the AGV
(an agent's cost must not grow with the fleet's floor). Its border cells are seeded
with a coarse cost-to-go of the whole floor (`coarse_resolution` blocks, each standing for
its most open cell, joined where the sight line between those cells keeps the clearance: see
coarse_grid), and the fine Dijkstra runs from a virtual source joined to them. The window
moves with the AGV; where the AGV's own cell is unreachable in it, the whole floor is
searched, as on a small floor. The coarse grid only ranks the ways out of the window (inside
it the path is the fine grid's), but a wrong ranking sends the AGV at a wall: a max-pooled
coarse grid joined blocks through racks' seen faces and sent AGVs into them.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agv_agent.mapping.grid import DistanceField
from agv_agent.planner.critics import field_lookup

COARSE_REFRESHS = 5     # the coarse grid is rebuilt every this many window refreshes
FALLBACK_CELLS = 5      # with no path point in sight, aim this many cells down the path
_NEIGHBOURS = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


BAND_COST = 2.0         # extra cost factor of a cell within `clearance` of the bare radius


def _wall_penalty(clear: np.ndarray, need: float, band: float = 0.0) -> np.ndarray:
    """Edge weight factor: length, plus a mild push away from walls so the path keeps to the
    middle (up to 1.8x within 0.4 m of need + band), plus BAND_COST inside the band.

    The band is soft: a path grazing obstacles at the bare radius led the DWA (which keeps
    its safety margin) into corners it could not follow, so the path keeps out of the band
    where that costs little; but a lane narrower than the band is still a way, not a wall
    (with a hard band an AGV in a 1 m lane, r = 0.4, was sent round through space its camera
    had not seen, and flipped back when it did)."""
    return 1.0 + 2.0 * np.clip(0.4 - (clear - need - band), 0.0, 0.4) \
        + BAND_COST * (clear - need < band)


def _grid_graph(free: np.ndarray, penalty: np.ndarray, res: float,
                seeds: tuple[np.ndarray, np.ndarray] | None = None,
                edge_ok: np.ndarray | None = None) -> csr_matrix:
    """The 8-connected graph of the free cells, as CSR built straight from the grid.

    Edge u -> v (both free, v one of u's _NEIGHBOURS) weighs res * |step| * mean penalty of u
    and v. Rows are cells in row-major order and each row's edges come in _NEIGHBOURS order,
    so the CSR arrays are the grid's neighbour planes transposed and masked: no COO triplets
    and no sort (building the graph that way cost twice the Dijkstra on a 40 x 20 m floor).
    """
    ny, nx = free.shape
    n = ny * nx
    k = len(_NEIGHBOURS)
    ok = np.empty((k, ny, nx), bool)
    nbr = np.empty((k, ny, nx), np.int32)
    wgt = np.empty((k, ny, nx))
    free_p = np.pad(free, 1, constant_values=False)
    pen_p = np.pad(penalty, 1)
    idx_p = np.pad(np.arange(n, dtype=np.int32).reshape(ny, nx), 1)
    for i, (dr, dc) in enumerate(_NEIGHBOURS):
        there = (slice(1 + dr, 1 + dr + ny), slice(1 + dc, 1 + dc + nx))
        np.logical_and(free, free_p[there], out=ok[i])
        if edge_ok is not None:
            ok[i] &= edge_ok[i]
        nbr[i] = idx_p[there]
        np.add(penalty, pen_p[there], out=wgt[i])
        wgt[i] *= 0.5 * (res * math.hypot(dr, dc))
    indptr = np.zeros(n + 1, np.int64)
    np.cumsum(ok.sum(axis=0, dtype=np.int64).ravel(), out=indptr[1:])
    mask = np.ascontiguousarray(ok.reshape(k, n).T)
    data = np.ascontiguousarray(wgt.reshape(k, n).T)[mask]
    cols = np.ascontiguousarray(nbr.reshape(k, n).T)[mask]
    if seeds is None:
        return csr_matrix((data, cols, indptr), shape=(n, n))
    cells, weights = seeds
    data = np.concatenate([data, weights])
    cols = np.concatenate([cols, np.asarray(cells, np.int32)])
    indptr = np.append(indptr, indptr[-1] + len(cells))
    return csr_matrix((data, cols, indptr), shape=(n + 1, n + 1))


class NavigationFunction:
    """Cost-to-go grid towards one goal, rebuilt when the goal moves or the map is refreshed."""

    @classmethod
    def from_params(cls, params, radius: float, window: float | None = None):
        """From PlannerParams' nav_* keys (the line of sight keeps the DWA's safety_margin);
        window overrides nav_window."""
        return cls(radius, params.nav_resolution, params.nav_refresh_s, params.nav_lookahead,
                   params.nav_clearance, params.safety_margin,
                   params.nav_window if window is None else window,
                   params.nav_coarse_resolution)

    def __init__(self, radius: float, resolution: float = 0.1, refresh_s: float = 2.0,
                 lookahead: float = 3.0, clearance: float = 0.0, sight_margin: float = 0.0,
                 window: float = 0.0, coarse_resolution: float = 0.4):
        self.radius = radius
        self.window = window                          # fine grid's extent [m]; 0 = whole floor
        self.coarse_res = coarse_resolution           # cell of the whole-floor seed grid [m]
        self.box = None                               # (r0, r1, c0, c1) of the fine grid on
                                                      #   the whole floor's nav grid
        self.windowed = False                         # box smaller than the floor
        self.pose = None                              # the AGV's (x, y) at the last update
        self.coarse: dict = {}                        # need -> (coarse cost-to-go, k)
        self.coarse_key, self.coarse_t = None, -math.inf
        self.sight_margin = sight_margin  # line of sight keeps this gap beyond the radius [m]
        self.clearance = clearance      # wanted gap beyond the radius along the path [m]
        self.grids: dict[float, np.ndarray] = {}
        self.downhill: dict[float, np.ndarray] = {}   # need -> next cell of steepest descent
        self.res = resolution
        self.refresh_s = refresh_s
        self.lookahead = lookahead
        self.goal = None
        self.field_id = None
        self.built_at = -math.inf
        self.built_blind = False          # the first grid saw an empty map (see update)
        self.built_t = None               # sim time the grid in use was built (for trace)
        self.refresh_offset_s = 0.0       # set per agent (see update)
        self.cost = None
        self.blocked = np.zeros((0, 3))   # discs the path keeps out of (see update)
        self.blocked_key: tuple = ()

    def update(self, field: DistanceField, goal, t: float, blocked=None, pose=None) -> None:
        """blocked: (K, 3) discs x, y, radius that the path must keep out of as it keeps out
        of map obstacles: AGVs that are stopped for good (a dead process's AGV, braked by the
        world; a collided one). The map does not show them (the camera mapper masks every
        neighbour's returns; a prior map never had them), so without them the path, and the
        carrot on it, ran straight through a dead AGV and the heading term fought the detour.
        A change in them rebuilds at once. pose: the AGV's, where the window goes (and an AGV
        that nears the window's edge rebuilds it round itself at once)."""
        goal = (float(goal[0]), float(goal[1]))
        blocked = np.asarray(blocked if blocked is not None else (), float).reshape(-1, 3)
        # to 5 cm: an AGV standing still drifts by millimetres, and every change rebuilds
        blocked_key = tuple(np.round(blocked * 20.0).ravel().tolist())
        same_goal = self.goal is not None and math.hypot(goal[0] - self.goal[0],
                                                         goal[1] - self.goal[1]) < 1e-6
        self.pose = None if pose is None else (float(pose[0]), float(pose[1]))
        # Camera frames are staggered over the fleet, and half the AGVs plan their first
        # cycle before their first frame: the empty map's straight path aimed the carrot into
        # a block that frame showed, until the refresh (the AGV crept along its start for
        # 4 s). The next map replaces that grid at once, on the same refresh phase; an empty
        # map later on is only floor the camera has not reached yet.
        first_frame = self.built_blind and id(field) != self.field_id
        due = not (same_goal and blocked_key == self.blocked_key and (
            id(field) == self.field_id or t - self.built_at < self.refresh_s)
            and not self._near_window_edge())
        if not (due or first_frame):
            return
        self.blocked, self.blocked_key = blocked, blocked_key
        first = self.built_at == -math.inf
        self.goal, self.field_id = goal, id(field)
        self.built_blind = first and not bool(field.occupied.any())
        if due:
            # The first refresh comes early by this agent's own offset: every AGV of a fleet
            # builds its first grid at t = 0, and without the offset all of them would
            # rebuild (~10-30 ms each) in the same control period every refresh_s, for ever.
            self.built_at = t - (self.refresh_offset_s if first else 0.0)
        self.built_t = t
        self.build(field, goal)

    def build(self, field: DistanceField, goal, whole: bool = False) -> None:
        """Drop the old grids; the first `carrot` builds the one it needs."""
        self.field, self.grids, self.downhill = field, {}, {}
        self.directions: dict[float, tuple] = {}
        self.guide_need = None                        # the grid the last carrot followed
        # The coarse grid only guides the window's border from afar: it is kept for
        # COARSE_REFRESHS refreshes of the (always fresh) window, for the same goal and discs
        key = (goal, self.blocked_key)
        if key != self.coarse_key or self.built_at - self.coarse_t >= \
                COARSE_REFRESHS * self.refresh_s or whole:
            self.coarse, self.coarse_key, self.coarse_t = {}, key, self.built_at
        h0, w0 = field.dist.shape
        nx = int(math.ceil(w0 * field.resolution / self.res))
        ny = int(math.ceil(h0 * field.resolution / self.res))
        self.box = (0, ny, 0, nx)
        if self.window > 0 and not whole and self.pose is not None:
            m = int(math.ceil(self.window / self.res))
            if nx > m or ny > m:
                r = int(math.floor((self.pose[1] - field.origin[1]) / self.res)) - m // 2
                c = int(math.floor((self.pose[0] - field.origin[0]) / self.res)) - m // 2
                r0 = min(max(r, 0), max(ny - m, 0))
                c0 = min(max(c, 0), max(nx - m, 0))
                self.box = (r0, min(r0 + m, ny), c0, min(c0 + m, nx))
        self.windowed = self.box != (0, ny, 0, nx)
        self.full_shape = (ny, nx)
        self.origin = (field.origin[0] + self.box[2] * self.res,
                       field.origin[1] + self.box[0] * self.res)
        self.cost = self.grid(self.radius)

    def _near_window_edge(self) -> bool:
        """The AGV is within the carrot's lookahead (+0.5 m) of a window edge that is not the
        floor's: the path beyond would soon be cut off."""
        if not self.windowed or self.pose is None:
            return False
        r0, r1, c0, c1 = self.box
        ny, nx = self.full_shape
        r, c = self.cell(self.pose)
        m = int(math.ceil((self.lookahead + 0.5) / self.res))
        return ((r0 > 0 and r < m) or (r1 < ny and r >= (r1 - r0) - m)
                or (c0 > 0 and c < m) or (c1 < nx and c >= (c1 - c0) - m))

    def grid(self, need: float) -> np.ndarray:
        if need not in self.grids:
            self.grids[need] = self.dijkstra(self.field, self.goal, need)
        return self.grids[need]

    def descent(self, need: float) -> np.ndarray:
        """Flat index of each cell's steepest-descent neighbour on grid(need), -1 at a minimum.

        Built once per grid, so following the path is a few integer lookups per cycle. Ties
        go to the first neighbour in _NEIGHBOURS order, as a scan in that order would."""
        if need not in self.downhill:
            cost = self.grid(need)
            ny, nx = cost.shape
            padded = np.pad(cost, 1, constant_values=np.inf)
            around = np.stack([padded[1 + dr:1 + dr + ny, 1 + dc:1 + dc + nx]
                               for dr, dc in _NEIGHBOURS])
            k = np.argmin(around, axis=0)
            best = np.take_along_axis(around, k[None], axis=0)[0]
            dr = np.array([d[0] for d in _NEIGHBOURS])[k]
            dc = np.array([d[1] for d in _NEIGHBOURS])[k]
            r, c = np.indices((ny, nx))
            nxt = (r + dr) * nx + (c + dc)
            self.downhill[need] = np.where(best < cost, nxt, -1).ravel()
        return self.downhill[need]

    def _carrots(self, cells: np.ndarray, need: float) -> np.ndarray:
        """carrot() for many start cells at once (flat indices on grid(need), each seen from
        its centre): (M, 2) aim points, NaN where the cell has no way to the goal."""
        cost = self.grid(need)
        ny, nx = cost.shape
        nxt = self.descent(need)
        n = int(self.lookahead / self.res) + 2
        chain = np.empty((len(cells), n + 1), np.int64)
        chain[:, 0] = cells
        for k in range(n):
            step = nxt[chain[:, k]]
            chain[:, k + 1] = np.where(step >= 0, step, chain[:, k])
        rows, cols = np.divmod(chain, nx)
        px = self.origin[0] + (cols + 0.5) * self.res
        py = self.origin[1] + (rows + 0.5) * self.res
        gx, gy = self.goal
        at_goal = np.hypot(px - gx, py - gy) < self.res
        px, py = np.where(at_goal, gx, px), np.where(at_goal, gy, py)
        x0, y0 = px[:, :1], py[:, :1]
        dist = np.hypot(px - x0, py - y0)
        ok = dist <= self.lookahead
        m = max(2, int(self.lookahead / 0.1) + 1)
        s = np.linspace(0.0, 1.0, m)
        sx = x0[..., None] + s * (px - x0)[..., None]
        sy = y0[..., None] + s * (py - y0)[..., None]
        # the sight line keeps what carrot() asks for, seen from the cell's centre
        here = self.gap(self.field, x0[:, 0], y0[:, 0])
        thr = np.maximum(self.radius, np.minimum(self.radius + self.sight_margin, here - 0.005))
        along = np.minimum.accumulate(self.gap(self.field, px, py), axis=1)
        thr = np.maximum(self.radius, np.minimum(thr[:, None], along - 0.005))
        visible = ok & np.all(self.gap(self.field, sx, sy) > thr[..., None], axis=2)
        visible[:, 0] = False
        far = np.where(visible.any(axis=1), (n - np.argmax(visible[:, ::-1], axis=1)),
                       np.minimum(FALLBACK_CELLS, n))
        idx = np.arange(len(cells))
        out = np.stack([px[idx, far], py[idx, far]], axis=1)
        dead = ~np.isfinite(cost.ravel()[cells]) | (np.hypot(out[:, 0] - x0[:, 0],
                                                             out[:, 1] - y0[:, 0]) < 1e-9)
        out[dead] = np.nan
        return out

    def _aim_vectors(self, cells: np.ndarray, need: float) -> np.ndarray:
        """Unit vectors from cell centres to their carrots on grid(need), cached per grid;
        (0, 0) where there is none."""
        cost = self.grid(need)
        cache = self.directions.get(need)
        if cache is None:
            cache = self.directions[need] = (np.zeros((cost.size, 2)),
                                             np.zeros(cost.size, bool))
        vec, done = cache
        todo = np.unique(cells[~done[cells]])
        if len(todo):
            aim = self._carrots(todo, need)
            rows, cols = np.divmod(todo, cost.shape[1])
            d = aim - np.stack([self.origin[0] + (cols + 0.5) * self.res,
                                self.origin[1] + (rows + 0.5) * self.res], axis=1)
            norm = np.hypot(d[:, 0], d[:, 1])
            good = np.isfinite(norm) & (norm > 0)
            vec[todo] = np.where(good[:, None], d / np.where(good, norm, 1.0)[:, None], 0.0)
            done[todo] = True
        return vec[cells]

    def path_heading(self, x, y) -> np.ndarray:
        """The direction [rad] from world points to where the path leads them (the carrot seen
        from there), interpolated between cell centres; NaN where none is known (at the goal,
        off the grid, cut off)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        shape = np.broadcast(x, y).shape
        if self.cost is None or self.guide_need is None:
            return np.full(shape, np.nan)
        x, y = np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel()
        ny, nx = self.cost.shape
        u = (x - self.origin[0]) / self.res - 0.5
        v = (y - self.origin[1]) / self.res - 0.5
        c0, r0 = np.floor(u).astype(np.int64), np.floor(v).astype(np.int64)
        fu, fv = u - c0, v - r0
        total = np.zeros((len(x), 2))
        for dr, dc, wgt in ((0, 0, (1 - fu) * (1 - fv)), (0, 1, fu * (1 - fv)),
                            (1, 0, (1 - fu) * fv), (1, 1, fu * fv)):
            rr = np.clip(r0 + dr, 0, ny - 1)
            cc = np.clip(c0 + dc, 0, nx - 1)
            cells = rr * nx + cc
            total += wgt[:, None] * self._aim_vectors(cells, self.guide_need)
        inside = (u >= -0.5) & (u <= nx - 0.5) & (v >= -0.5) & (v <= ny - 0.5)
        # where the corners disagree (a ridge of the cost-to-go, the goal): no direction
        sure = inside & (np.hypot(total[:, 0], total[:, 1]) > 0.5)
        out = np.where(sure, np.arctan2(total[:, 1], total[:, 0]), np.nan)
        return out.reshape(shape)

    def dijkstra(self, field: DistanceField, goal, need: float) -> np.ndarray:
        r0, r1, c0, c1 = self.box
        ny_all, nx_all = self.full_shape
        xs = field.origin[0] + (np.arange(c0, c1) + 0.5) * self.res
        ys = field.origin[1] + (np.arange(r0, r1) + 0.5) * self.res
        gx, gy = np.meshgrid(xs, ys)
        clear = self.gap(field, gx, gy)
        free = clear > need
        # the goal's cell on the whole floor's grid (clamped into it)
        gr = min(max(int(math.floor((goal[1] - field.origin[1]) / self.res)), 0), ny_all - 1)
        gc = min(max(int(math.floor((goal[0] - field.origin[0]) / self.res)), 0), nx_all - 1)
        penalty = _wall_penalty(clear, need, self.clearance)
        ny, nx = free.shape
        if r0 <= gr < r1 and c0 <= gc < c1:
            free[gr - r0, gc - c0] = True
            graph = _grid_graph(free, penalty, self.res)
            source = int((gr - r0) * nx + (gc - c0))
        else:
            graph = _grid_graph(free, penalty, self.res, self._seeds(field, goal, need, free))
            source = ny * nx
        return dijkstra(graph, directed=True, indices=source)[:ny * nx].reshape(ny, nx)

    def _seeds(self, field: DistanceField, goal, need: float, free: np.ndarray):
        """The window's free border cells (on sides inside the floor) and their coarse
        cost-to-go: the virtual source's edges."""
        r0, r1, c0, c1 = self.box
        ny_all, nx_all = self.full_shape
        nx = free.shape[1]
        rim = np.zeros_like(free)
        rim[0, :] |= r0 > 0
        rim[-1, :] |= r1 < ny_all
        rim[:, 0] |= c0 > 0
        rim[:, -1] |= c1 < nx_all
        rr, cc = np.nonzero(rim & free)
        coarse, k = self.coarse_grid(field, goal, need)
        x = field.origin[0] + (c0 + cc + 0.5) * self.res
        y = field.origin[1] + (r0 + rr + 0.5) * self.res
        cres = k * field.resolution
        ci = np.clip(((y - field.origin[1]) / cres).astype(int), 0, coarse.shape[0] - 1)
        cj = np.clip(((x - field.origin[0]) / cres).astype(int), 0, coarse.shape[1] - 1)
        w = coarse[ci, cj]
        # a border cell in a coarse cell the coarse grid closed: its cheapest open neighbour,
        # one coarse cell on (a fine lane may run along a coarse cell's edge)
        pad = np.pad(coarse, 1, constant_values=np.inf)
        around = np.min([pad[ci + 1 + di, cj + 1 + dj] for di in (-1, 0, 1) for dj in (-1, 0, 1)],
                        axis=0) + cres
        w = np.where(np.isfinite(w), w, around)
        ok = np.isfinite(w)
        # a tiny floor: csgraph may take an explicit zero for no edge
        return (rr[ok] * nx + cc[ok]).astype(np.int32), w[ok] + 1e-6

    def coarse_grid(self, field: DistanceField, goal, need: float):
        """Cost-to-go of the whole floor on k x k blocks of the field's cells, and k.

        A block stands for its most open cell (its clearance is the block's, so a lane
        narrower than a block keeps its blocks open), and two neighbouring blocks are joined
        where the straight line between those cells keeps clearance > need. The line check
        matters with camera maps: they hold only the surfaces the camera saw, so a rack is a
        thin wall with unknown (free) space behind it, and blocks open on both sides of it
        would otherwise be joined straight through it."""
        if need not in self.coarse:
            k = max(1, int(round(self.coarse_res / field.resolution)))
            h, w = field.dist.shape
            hb, wb = -(-h // k), -(-w // k)
            d = np.full((hb * k, wb * k), -np.inf, np.float32)
            d[:h, :w] = field.dist
            blocks = d.reshape(hb, k, wb, k).transpose(0, 2, 1, 3).reshape(hb, wb, k * k)
            best = blocks.argmax(axis=2)
            rr = np.arange(hb)[:, None] * k + best // k          # the most open cell
            cc = np.arange(wb)[None, :] * k + best % k
            clear = np.take_along_axis(blocks, best[..., None], axis=2)[..., 0].astype(float)
            res = field.resolution
            px, py = field.origin[0] + (cc + 0.5) * res, field.origin[1] + (rr + 0.5) * res
            for bx, by, br in self.blocked:
                clear = np.minimum(clear, np.hypot(px - bx, py - by) - br)
            free = clear > need
            gr = min(max(int((goal[1] - field.origin[1]) // (k * res)), 0), hb - 1)
            gc = min(max(int((goal[0] - field.origin[0]) // (k * res)), 0), wb - 1)
            free[gr, gc] = True
            edge_ok = self._sight_lines(field, rr, cc, need)
            penalty = _wall_penalty(clear, need)
            graph = _grid_graph(free, penalty, k * res, edge_ok=edge_ok)
            cost = dijkstra(graph, directed=True, indices=int(gr * wb + gc)).reshape(hb, wb)
            self.coarse[need] = (cost, k)
        return self.coarse[need]

    def _sight_lines(self, field: DistanceField, rr: np.ndarray, cc: np.ndarray,
                     need: float) -> np.ndarray:
        """(8, hb, wb): whether the line from each block's cell (rr, cc) to each neighbour's
        keeps clearance > need, sampled at about every field cell (nearest cell)."""
        hb, wb = rr.shape
        w = field.dist.shape[1]
        # samples at most ~2.8 cells apart: a wall between two of them is within 1.4 cells of
        # one, nearer than any need (>= the radius, several cells)
        n = max(2, int(round(self.coarse_res / field.resolution)) + 1)
        s = np.linspace(0.0, 1.0, n)
        rp = np.pad(rr, 1, mode="edge")
        cp = np.pad(cc, 1, mode="edge")
        ok = np.zeros((len(_NEIGHBOURS), hb, wb), bool)
        flat = field.dist.ravel()
        for i, (dr, dc) in enumerate(_NEIGHBOURS):
            j = _NEIGHBOURS.index((-dr, -dc))
            if j < i:                          # the same line seen from the other end
                ok[i] = np.pad(ok[j], 1)[1 + dr:1 + dr + hb, 1 + dc:1 + dc + wb]
                continue
            r1 = rp[1 + dr:1 + dr + hb, 1 + dc:1 + dc + wb]
            c1 = cp[1 + dr:1 + dr + hb, 1 + dc:1 + dc + wb]
            # points between two grid cells: always on the grid, no bounds check needed
            sr = np.rint(rr[..., None] + s * (r1 - rr)[..., None]).astype(np.int64)
            sc = np.rint(cc[..., None] + s * (c1 - cc)[..., None]).astype(np.int64)
            along = flat.take(sr * w + sc)
            if len(self.blocked):
                x = field.origin[0] + (sc + 0.5) * field.resolution
                y = field.origin[1] + (sr + 0.5) * field.resolution
                for bx, by, br in self.blocked:
                    along = np.minimum(along, np.hypot(x - bx, y - by) - br)
            ok[i] = along.min(axis=2) > need
        return ok

    def gap(self, field: DistanceField, x, y) -> np.ndarray:
        """Distance to the nearest map obstacle or blocked disc at world points."""
        clear = field_lookup(field, x, y)
        for bx, by, br in self.blocked:
            clear = np.minimum(clear, np.hypot(np.asarray(x) - bx, np.asarray(y) - by) - br)
        return clear

    def cell(self, p):
        return (int(math.floor((p[1] - self.origin[1]) / self.res)),
                int(math.floor((p[0] - self.origin[0]) / self.res)))

    def centre(self, rc):
        return np.array([self.origin[0] + (rc[1] + 0.5) * self.res,
                         self.origin[1] + (rc[0] + 0.5) * self.res])

    def start_cell(self, cost, pose):
        """The pose's cell, or the cheapest finite one within 3 cells; None if none."""
        ny, nx = cost.shape
        r, c = self.cell(pose)
        if not (0 <= r < ny and 0 <= c < nx):
            return None
        if not np.isfinite(cost[r, c]):            # start cell blocked: nearest finite cell
            r0, r1, c0, c1 = max(r - 3, 0), min(r + 4, ny), max(c - 3, 0), min(c + 4, nx)
            win = cost[r0:r1, c0:c1]
            if not np.isfinite(win).any():
                return None
            k = np.unravel_index(np.argmin(win), win.shape)
            r, c = r0 + int(k[0]), c0 + int(k[1])
        return r, c

    def path(self, pose, length: float) -> np.ndarray | None:
        """The way from `pose` down the cost-to-go for `length` metres, as (K, 2) cell centres
        starting at the pose itself; None when the goal is unreachable from there."""
        if self.cost is None:
            return None
        need = self.radius
        rc = self.start_cell(self.cost, pose)
        if rc is None:
            return None
        nx = self.grid(need).shape[1]
        nxt = self.descent(need)
        cells = [rc[0] * nx + rc[1]]
        for _ in range(int(length / self.res) + 1):
            i = int(nxt[cells[-1]])
            if i < 0:
                break
            cells.append(i)
        rows, cols = np.divmod(np.array(cells), nx)
        pts = np.stack([self.origin[0] + (cols + 0.5) * self.res,
                        self.origin[1] + (rows + 0.5) * self.res], axis=1)
        return np.vstack([np.asarray(pose[:2], dtype=float)[None, :], pts])

    def carrot(self, pose) -> np.ndarray | None:
        """The aim point for `pose`, or None when the goal is unreachable on this map.

        The path keeps `clearance` beyond the radius where that costs little (_wall_penalty):
        the local planner keeps its safety margin, and a path grazing obstacles at the bare
        radius leads it into corners it cannot follow."""
        if self.cost is None:
            return None
        need = self.radius
        cost = self.cost
        rc = self.start_cell(cost, pose)
        if rc is None and self.windowed:
            # cut off from the window's border seeds (the coarse grid was too hopeful, or the
            # way out leaves the window): search the whole floor, as on a small floor
            self.build(self.field, self.goal, whole=True)
            return self.carrot(pose)
        if rc is None:
            return None
        self.guide_need = need
        r, c = rc
        nx = cost.shape[1]
        nxt = self.descent(need)
        path = [r * nx + c]
        for _ in range(int(self.lookahead / self.res) + 2):
            i = int(nxt[path[-1]])
            if i < 0:
                break
            path.append(i)
        rows, cols = np.divmod(np.array(path), nx)
        pts = np.stack([self.origin[0] + (cols + 0.5) * self.res,
                        self.origin[1] + (rows + 0.5) * self.res], axis=1)   # as centre()
        p0 = np.asarray(pose[:2], dtype=float)
        gl = np.asarray(self.goal)
        if np.hypot(*(pts[-1] - gl)) < self.res and np.hypot(*(gl - p0)) <= self.lookahead:
            pts[-1] = gl
        dist = np.hypot(pts[:, 0] - p0[0], pts[:, 1] - p0[1])
        cand = np.flatnonzero(dist <= self.lookahead)
        # farthest candidate in line of sight (clearance > radius all along the segment)
        n = max(2, int(self.lookahead / 0.1) + 1)
        s = np.linspace(0.0, 1.0, n)[None, :]
        sx = p0[0] + s * (pts[cand, 0:1] - p0[0])
        sy = p0[1] + s * (pts[cand, 1:2] - p0[1])
        # line of sight with the local planner's margin (it cannot drive a straight line that
        # grazes a pillar at the bare radius), but never more than the clearance here: from
        # inside the margin only a carrot very close ahead would be visible, and the end-pose
        # heading term flips for the samples driving past such a carrot
        # ... and never more than the path itself keeps up to that point: in a lane narrower
        # than radius + margin (a 1 m lane for r = 0.4 with a noisy camera wall) the sight
        # line straight down the lane failed the margin, the carrot fell onto the next path
        # cell a few cm away, and the heading term, aiming at it, spun the AGV in place
        here = float(self.gap(self.field, p0[0:1], p0[1:2])[0])
        thr = max(self.radius, min(self.radius + self.sight_margin, here - 0.005))
        along = np.minimum.accumulate(self.gap(self.field, pts[:, 0], pts[:, 1]))
        thr = np.maximum(self.radius, np.minimum(thr, along[cand] - 0.005))
        visible = np.all(self.gap(self.field, sx, sy) > thr[:, None], axis=1)
        if visible.any():
            return pts[cand[np.flatnonzero(visible)[-1]]]
        # nothing in sight (a lane narrower than the sight line's clearance, map noise): the
        # path half a metre on, not its next cell, whose direction is one of eight
        return pts[min(FALLBACK_CELLS, len(pts) - 1)]
