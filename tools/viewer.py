"""Fleet traffic to rerun: `agv-fleet view IN.mcap -o OUT.rrd`, and live (`run --rerun DEST`).

Both go through `FleetLogger.feed(key, msg_type, msg)` with decoded bus messages, on an explicit
`rr.RecordingStream` (never rerun's global one). The timeline is sim time ("sim", a duration),
set from each message's `t`. Entities:

  world/bounds, world/obstacles          static, from the `start` event
  world/{id}/goal                        static
  world/{id}/body, world/{id}/heading    true pose (truth), labelled with the AGV's mode
  world/{id}/trail                       true path so far
  world/{id}/estimate                    the AGV's own pose estimate (state)
  world/{id}/vd_region                   where it can be within reach_time_s, from its V_d
                                         (the region neighbours within r_s must keep out of)
  world/{id}/dwa, world/{id}/mpc         chosen DWA trajectory, MPC prediction (plan)
  world/links                            pairs in radio range (green: both ways, orange: one)
  world/collisions                       where collisions happened
  plots/{v,w,separation}/{id}            v [m/s], omega [rad/s], gap to the nearest AGV [m]
  events                                 every world event as a text log
  maps/{id}                              the AGV's 2D map (map messages), north up: free
                                         white, occupied black, unknown grey
  cameras/{id}/depth                     its depth image (sense), every depth_every_s

The 3D view looks at the floor (z up); lines are drawn just above it.
"""
from __future__ import annotations

import math
import queue
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from agv_agent import map_codec, protocol
from agv_agent.depth_codec import decode_depth
from agv_agent.planner.multi_agv import ReachRegion
from agv_agent.planner.types import NeighbourState
from agv_agent.obstacles import Box, Cylinder
from world_sim.scenario import obstacles_from_tables

APP_ID = "agv-fleet"
TIMELINE = "sim"
_PALETTE = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
            (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207)]


@dataclass(frozen=True)
class ViewerParams:
    reach_time_s: float = 1.0      # horizon of the drawn V_d region [s] (the planner's reach_time)
    trail_every_s: float = 0.5     # sim seconds between updates of the path trail
    plan_every: int = 1            # draw every Nth plan of an AGV (live views on busy fleets: 2+)
    body_height: float = 0.3       # [m], the AGV cylinder drawn
    line_z: float = 0.02           # [m] lines float this far above the floor
    live_queue_size: int = 20_000  # LiveView: messages buffered before it drops
    depth_every_s: float = 0.5     # sim seconds between an AGV's depth images drawn


def blueprint(agents=()) -> rrb.Blueprint:
    """The layout; with the fleet's ids, a tab per AGV's map and depth image as well."""
    side = [rrb.TimeSeriesView(origin="/plots/v", name="v [m/s]"),
            rrb.TimeSeriesView(origin="/plots/w", name="ω [rad/s]"),
            rrb.TimeSeriesView(origin="/plots/separation", name="gap to nearest AGV [m]"),
            rrb.TextLogView(origin="/events", name="events")]
    if agents:
        side.insert(0, rrb.Tabs(*[rrb.Horizontal(
            rrb.Spatial2DView(origin=f"/maps/{a}", name=f"{a} map"),
            rrb.Spatial2DView(origin=f"/cameras/{a}", name=f"{a} depth"), name=a)
            for a in agents]))
    return rrb.Blueprint(rrb.Horizontal(
        rrb.Spatial3DView(origin="/world", name="fleet"), rrb.Vertical(*side),
        column_shares=[3, 2]), collapse_panels=False)


def map_image(cells: np.ndarray) -> np.ndarray:
    """Map cells (row 0 at the origin's y) -> a grey image, north up."""
    img = np.full(cells.shape, 128, np.uint8)
    img[cells == map_codec.FREE] = 255
    img[cells == map_codec.OCCUPIED] = 0
    return img[::-1].copy()


def _xyz(xy, z: float) -> np.ndarray:
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.column_stack([xy, np.full(len(xy), z)])


def region_outline(state: dict, reach_time_s: float, n_arc: int = 16) -> np.ndarray:
    """Closed outline (K, 2) of the region an AGV can reach within reach_time_s from its state:
    the planner's own ReachRegion (the sector that the paper's V_d triangle circumscribes)."""
    nb = NeighbourState(id=state["id"], pose=tuple(state["pose"]), v=state["v"], w=state["w"],
                        vd=tuple(state["vd"]), radius=state["radius"],
                        priority=state["priority"], mode=state["mode"],
                        goal=tuple(state["goal"]))
    reg = ReachRegion.from_neighbour(nb, stale_after_s=math.inf, v_max=0.0)
    c, h, r = (float(np.ravel(a)[0]) for a in reg.shape_at([reach_time_s]))
    ang = np.linspace(c - h, c + h, n_arc)
    arc = np.column_stack([reg.x + r * np.cos(ang), reg.y + r * np.sin(ang)])
    if h >= math.pi - 1e-9:
        return np.vstack([arc, arc[:1]])
    apex = np.array([[reg.x, reg.y]])
    return np.vstack([apex, arc, apex])


class FleetLogger:
    """Turns decoded bus messages into rerun entities on one recording. Not thread-safe: one
    caller at a time (LiveView serialises through its queue)."""

    def __init__(self, rec: rr.RecordingStream, ns: str = protocol.DEFAULT_NS,
                 params: ViewerParams | None = None):
        self.rec = rec
        self.keys = protocol.Keys(ns)
        self.p = params or ViewerParams()
        self.t = 0.0
        self.radius: dict[str, float] = {}
        self.colour: dict[str, tuple] = {}
        self.pose: dict[str, tuple] = {}         # true poses, last truth
        self.mode: dict[str, str] = {}
        self.trail: dict[str, list] = {}
        self.next_trail_t = 0.0
        self.plans_seen: dict[str, int] = {}
        self.collisions: list = []
        self.min_sep = math.inf
        self.logged = 0
        self.next_depth_t: dict[str, float] = {}

    def _col(self, agent: str) -> tuple:
        c = self.colour.get(agent)
        if c is None:
            c = self.colour[agent] = _PALETTE[len(self.colour) % len(_PALETTE)]
        return c

    def _log(self, path: str, *entity, static: bool = False) -> None:
        self.rec.log(path, *entity, static=static)
        self.logged += 1

    def feed(self, key: str | None, msg_type: str, msg: dict) -> None:
        t = msg.get("t")
        if isinstance(t, (int, float)):
            self.t = float(t)
        self.rec.set_time(TIMELINE, duration=self.t)
        if msg_type == "sense":
            self._on_sense(self.keys.agent_of(key or ""), msg)
            return
        handler = getattr(self, f"_on_{msg_type}", None)
        if handler is not None:
            handler(msg)

    # ------------------------------------------------------------------ handlers
    def _on_events(self, e: dict) -> None:
        kind = e["kind"]
        if kind == "start":
            self._start(e.get("detail") or {})
        if kind == "collision" and e.get("xy"):
            self.collisions.append(e["xy"])
            self._log("world/collisions", rr.Points3D(
                _xyz(self.collisions, 0.1), radii=0.12, colors=(230, 20, 20),
                labels=[f"{c}" for c in range(1, len(self.collisions) + 1)]))
        level = {"collision": rr.TextLogLevel.ERROR, "run_end": rr.TextLogLevel.INFO}.get(
            kind, rr.TextLogLevel.WARN if "fault" in kind else rr.TextLogLevel.INFO)
        who = " ".join(str(e[k]) for k in ("a", "b") if e.get(k))
        detail = e.get("detail")
        text = f"{kind} {who}".strip()
        if kind != "start" and detail:
            text += f" {detail}"
        self._log("events", rr.TextLog(text[:500], level=level))

    def _start(self, d: dict) -> None:
        rec = self.rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        z = self.p.line_z
        if d.get("bounds"):
            x0, y0, x1, y1 = d["bounds"]
            self._log("world/bounds", rr.LineStrips3D(
                [_xyz([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], z)],
                colors=(40, 40, 40), radii=0.02), static=True)
        cyl, boxes = [], []
        for o in obstacles_from_tables(d.get("obstacles", [])):
            (cyl if isinstance(o, Cylinder) else boxes).append(o)
        if cyl:
            self._log("world/obstacles/cylinders", rr.Cylinders3D(
                lengths=[o.height for o in cyl], radii=[o.radius for o in cyl],
                centers=[[*o.center, 0.5 * o.height] for o in cyl], colors=(120, 120, 120)),
                static=True)
        if boxes:
            self._log("world/obstacles/boxes", rr.Boxes3D(
                sizes=[[*o.size, o.height] for o in boxes],
                centers=[[*o.center, 0.5 * o.height] for o in boxes],
                rotation_axis_angles=[rr.RotationAxisAngle([0, 0, 1], radians=o.yaw)
                                      for o in boxes],
                colors=(120, 120, 120), fill_mode="solid"), static=True)
        for agent, info in sorted((d.get("agents_info") or {}).items()):
            self.radius[agent] = float(info["radius"])
            self.trail[agent] = []
            c = self._col(agent)
            self._log(f"world/{agent}/goal", rr.Points3D(
                _xyz([info["goal"]], z), radii=0.08, colors=c, labels=[f"{agent} goal"]),
                static=True)

    def _on_truth(self, m: dict) -> None:
        z, h = self.p.line_z, self.p.body_height
        for agent, (x, y, th, _v, _w) in m["agents"].items():
            self.pose[agent] = (x, y, th)
            c = self._col(agent)
            r = self.radius.get(agent, 0.2)
            status = (m.get("status") or {}).get(agent) or self.mode.get(agent, "")
            self._log(f"world/{agent}/body", rr.Cylinders3D(
                lengths=[h], radii=[r], centers=[[x, y, 0.5 * h]], colors=c,
                labels=[f"{agent} {status}".strip()]))
            self._log(f"world/{agent}/heading", rr.Arrows3D(
                origins=[[x, y, h + z]], vectors=[[1.5 * r * math.cos(th),
                                                   1.5 * r * math.sin(th), 0.0]],
                colors=c, radii=0.02))
            self.trail.setdefault(agent, []).append((x, y))
        if self.t >= self.next_trail_t:
            self.next_trail_t = self.t + self.p.trail_every_s
            for agent, pts in self.trail.items():
                if len(pts) >= 2:
                    self._log(f"world/{agent}/trail", rr.LineStrips3D(
                        [_xyz(pts, z)], colors=self._col(agent), radii=0.015))
        ids = sorted(self.pose.keys() & m["agents"].keys())
        if len(ids) >= 2:
            xy = np.array([self.pose[i][:2] for i in ids])
            rad = np.array([self.radius.get(i, 0.2) for i in ids])
            gap = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) \
                - rad[:, None] - rad[None, :]
            np.fill_diagonal(gap, np.inf)
            nearest = gap.min(axis=1)
            for i, g in zip(ids, nearest, strict=True):
                self._log(f"plots/separation/{i}", rr.Scalars([float(g)]))
            self.min_sep = min(self.min_sep, float(nearest.min()))

    def _on_state(self, s: dict) -> None:
        if s.get("hello"):
            return
        agent, z = s["id"], self.p.line_z
        self.mode[agent] = s["mode"]
        c = self._col(agent)
        self._log(f"world/{agent}/estimate", rr.Points3D(
            _xyz([s["pose"][:2]], 2 * z), radii=0.03, colors=(0, 0, 0)))
        self._log(f"world/{agent}/vd_region", rr.LineStrips3D(
            [_xyz(region_outline(s, self.p.reach_time_s), z)], colors=c, radii=0.008))
        self._log(f"plots/v/{agent}", rr.Scalars([s["v"]]))
        self._log(f"plots/w/{agent}", rr.Scalars([s["w"]]))

    def _on_plan(self, p: dict) -> None:
        agent, z = p["id"], self.p.line_z
        n = self.plans_seen.get(agent, 0)
        self.plans_seen[agent] = n + 1
        if n % max(1, self.p.plan_every):
            return
        c = self._col(agent)
        traj = np.asarray(p["traj"], dtype=float).reshape(-1, 3)
        if len(traj):
            self._log(f"world/{agent}/dwa", rr.LineStrips3D(
                [_xyz(traj[:, :2], 1.5 * z)], colors=c, radii=0.02))
        if p.get("mpc"):
            mpc = np.asarray(p["mpc"], dtype=float).reshape(-1, 3)
            self._log(f"world/{agent}/mpc", rr.LineStrips3D(
                [_xyz(mpc[:, :2], 2.5 * z)], colors=(20, 20, 20), radii=0.01))

    def _on_map(self, m: dict) -> None:
        gm = map_codec.decode_map(m)
        if gm is not None:
            self._log(f"maps/{gm.agent}", rr.Image(map_image(gm.cells)))

    def _on_sense(self, agent: str | None, s: dict) -> None:
        if agent is None or s.get("depth") is None or self.t < self.next_depth_t.get(agent, 0):
            return
        depth = decode_depth(s["depth"])
        if depth is not None:
            self.next_depth_t[agent] = self.t + self.p.depth_every_s
            scale = float((s.get("intrinsics") or {}).get("depth_scale", 0.001))
            self._log(f"cameras/{agent}/depth", rr.DepthImage(depth, meter=1.0 / scale))

    def _on_links(self, m: dict) -> None:
        hear = m["hear"]
        pairs: dict[tuple, int] = {}
        for rx, row in hear.items():
            for tx in row:
                if tx != rx:
                    pair = tuple(sorted((rx, tx)))
                    pairs[pair] = pairs.get(pair, 0) + 1
        strips, colours = [], []
        for (a, b), n in sorted(pairs.items()):
            if a in self.pose and b in self.pose:
                strips.append(_xyz([self.pose[a][:2], self.pose[b][:2]], self.p.line_z))
                colours.append((40, 170, 60) if n >= 2 else (240, 150, 30))
        self._log("world/links", rr.LineStrips3D(strips, colors=colours or None, radii=0.006))


# ---------------------------------------------------------------------------- live
class LiveView:
    """Stream a running fleet to rerun. dest: a .rrd path, 'spawn' (start a viewer), 'connect'
    (the default local viewer) or a rerun+http:// URL. `feed` is called from Zenoh callback
    threads: it only queues (dropping, counted, when full); one thread does the logging."""

    def __init__(self, dest: str, ns: str = protocol.DEFAULT_NS,
                 params: ViewerParams | None = None, agents=()):
        self.params = params or ViewerParams()
        self.rec = rr.RecordingStream(APP_ID)
        bp = blueprint(agents)
        if dest == "spawn":
            self.rec.spawn(default_blueprint=bp)
        elif dest == "connect":
            self.rec.connect_grpc(default_blueprint=bp)
        elif dest.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            self.rec.connect_grpc(dest, default_blueprint=bp)
        else:
            Path(dest).parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(dest, default_blueprint=bp)
        self.logger = FleetLogger(self.rec, ns, self.params)
        self.dropped = 0
        self.error: str | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=self.params.live_queue_size)
        self._thread = threading.Thread(target=self._run, name="rerun-live", daemon=True)
        self._closed = False
        self._thread.start()

    def feed(self, key: str, msg_type: str, msg: dict) -> None:
        if self._closed:
            return
        try:
            self._queue.put_nowait((key, msg_type, msg))
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            try:
                self.logger.feed(*item)
            except Exception as exc:  # noqa: BLE001 - a viewer problem must not stop the run
                self.error = f"{type(exc).__name__}: {exc}"

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        self.rec.flush()
        self.rec.disconnect()
        if self.error or self.dropped:
            print(f"rerun live view: {self.dropped} messages dropped"
                  + (f", last error {self.error}" if self.error else ""), file=sys.stderr)


# ---------------------------------------------------------------------------- view
def convert(src: Path, dst: Path, ns: str = protocol.DEFAULT_NS,
            params: ViewerParams | None = None, t_from: float | None = None,
            t_to: float | None = None) -> dict:
    """An MCAP log to an .rrd file; returns counts."""
    from agv_tools.mcap_log import McapLog, agents_in

    log = McapLog(src)
    rec = rr.RecordingStream(APP_ID)
    rec.save(str(dst), default_blueprint=blueprint(agents_in(log, ns)))
    logger = FleetLogger(rec, ns, params)
    n = 0
    for m, msg in log.decoded():
        t = m.t
        if m.msg_type != "events" and ((t_from is not None and t < t_from)
                                       or (t_to is not None and t > t_to)):
            continue
        logger.feed(m.key, m.msg_type, msg)
        n += 1
    rec.flush()
    rec.disconnect()
    return {"messages": n, "entities_logged": logger.logged, "truncated_input": log.truncated,
            "min_separation_m": None if math.isinf(logger.min_sep) else round(logger.min_sep, 4)}


def render_snapshot(src: Path, png: Path, at: float | None = None,
                    params: ViewerParams | None = None) -> dict:
    """The viewer's picture without the viewer: a matplotlib PNG of the same entities at sim
    time `at` (default: the middle of the run) - map, trails, poses with headings, DWA and MPC
    paths, V_d regions, radio links, collisions - beside the v, omega and separation plots."""
    from agv_tools.mcap_log import McapLog
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle, Polygon

    p = params or ViewerParams()
    msgs = list(McapLog(src).decoded())
    t_end = max((m.t for m, _ in msgs), default=0.0)
    at = 0.5 * t_end if at is None else at
    start: dict = {}
    series: dict[str, dict[str, list]] = {}
    trail: dict[str, list] = {}
    now: dict[str, dict] = {}         # latest truth pose / state / plan at `at`, per agent
    links, collisions = {}, []
    for m, msg in msgs:
        kind = m.msg_type
        if kind == "events":
            if msg["kind"] == "start":
                start = msg.get("detail") or {}
            elif msg["kind"] == "collision" and msg.get("xy") and msg["t"] <= at:
                collisions.append(msg["xy"])
            continue
        if kind == "state" and not msg.get("hello"):
            s = series.setdefault(msg["id"], {"t": [], "v": [], "w": []})
            s["t"].append(msg["t"]), s["v"].append(msg["v"]), s["w"].append(msg["w"])
        if m.t > at:
            continue
        if kind == "truth":
            for a, pose in msg["agents"].items():
                trail.setdefault(a, []).append(pose[:2])
                now.setdefault(a, {})["pose"] = pose[:3]
        elif kind in ("state", "plan") and not msg.get("hello"):
            now.setdefault(msg["id"], {})[kind] = msg
        elif kind == "links":
            links = msg["hear"]
    info = start.get("agents_info") or {}
    fig = Figure(figsize=(13, 7), dpi=100)      # not pyplot: its global state is not thread-safe
    grid = fig.add_gridspec(3, 2, width_ratios=[1.35, 1])
    ax = fig.add_subplot(grid[:, 0])
    if start.get("bounds"):
        x0, y0, x1, y1 = start["bounds"]
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.2", lw=1.5)
    for o in obstacles_from_tables(start.get("obstacles", [])):
        if isinstance(o, Cylinder):
            ax.add_patch(Circle(o.center, o.radius, fc="0.6", ec="0.35"))
        elif isinstance(o, Box):
            ax.add_patch(Polygon(o.corners(), closed=True, fc="0.6", ec="0.35"))
    colour = {a: np.array(_PALETTE[i % len(_PALETTE)]) / 255 for i, a in enumerate(sorted(
        set(info) | set(now)))}
    for rx, row in links.items():
        for tx in row:
            if tx in now and rx in now and "pose" in now[tx] and "pose" in now[rx]:
                both = rx in (links.get(tx) or {})
                (xa, ya), (xb, yb) = now[rx]["pose"][:2], now[tx]["pose"][:2]
                ax.plot([xa, xb], [ya, yb], color="tab:green" if both else "tab:orange",
                        lw=0.8, alpha=0.6, zorder=1)
    for a, c in colour.items():
        if a in trail:
            xy = np.asarray(trail[a])
            ax.plot(xy[:, 0], xy[:, 1], color=c, lw=1.2, alpha=0.7)
        if a in info:
            ax.plot(*info[a]["goal"], "*", color=c, ms=14, mec="black")
        st = now.get(a, {})
        if "state" in st:
            reg = region_outline(st["state"], p.reach_time_s)
            ax.add_patch(Polygon(reg, closed=True, fc=(*c, 0.15), ec=c, lw=0.8))
        if "plan" in st:
            traj = np.asarray(st["plan"]["traj"]).reshape(-1, 3)
            ax.plot(traj[:, 0], traj[:, 1], color=c, lw=2.5)
            if st["plan"].get("mpc"):
                mpc = np.asarray(st["plan"]["mpc"]).reshape(-1, 3)
                ax.plot(mpc[:, 0], mpc[:, 1], "--", color="black", lw=1.0)
        if "pose" in st:
            x, y, th = st["pose"]
            r = float(info.get(a, {}).get("radius", 0.2))
            ax.add_patch(Circle((x, y), r, fc=c, ec="black", zorder=3))
            ax.arrow(x, y, 1.6 * r * math.cos(th), 1.6 * r * math.sin(th), width=0.02,
                     color="black", zorder=4)
            mode = st.get("state", {}).get("mode", "")
            ax.annotate(f"{a} {mode}", (x, y), xytext=(6, 6), textcoords="offset points",
                        fontsize=8)
    for xy in collisions:
        ax.plot(*xy, "X", color="red", ms=14, mec="black")
    ax.plot([], [], color="0.3", lw=2.5, label="DWA trajectory")
    ax.plot([], [], "--", color="black", lw=1.0, label="MPC prediction")
    ax.plot([], [], color="tab:green", lw=0.8, label="radio link")
    ax.add_patch(Polygon([[0, 0]], fc=(0.5, 0.5, 0.5, 0.15), ec="0.5", label="V_d region"))
    ax.legend(loc="upper right", fontsize=8)
    ax.set_aspect("equal")
    ax.grid(True, alpha=0.3)
    ax.set_title(f"{start.get('scenario', src.name)}  t = {at:.1f} s")
    for row, (name, label) in enumerate((("v", "v [m/s]"), ("w", "ω [rad/s]"))):
        axs = fig.add_subplot(grid[row, 1])
        for a, s in sorted(series.items()):
            axs.plot(s["t"], s[name], color=colour.get(a), lw=1, label=a)
        axs.axvline(at, color="black", lw=0.8)
        axs.set_ylabel(label)
        axs.grid(True, alpha=0.3)
    axs.legend(fontsize=7, ncol=4)
    sep = fig.add_subplot(grid[2, 1])
    gaps = _separation_series(msgs, info)
    for k, (a, (ts, g)) in enumerate(sorted(gaps.items())):
        # two AGVs nearest to each other share one curve: widths keep both visible
        sep.plot(ts, g, color=colour.get(a), lw=3.0 - 0.8 * (k % 3))
    sep.axhline(0.0, color="red", lw=0.8)
    sep.axvline(at, color="black", lw=0.8)
    sep.set_ylabel("gap to nearest AGV [m]")
    sep.set_xlabel("sim time [s]")
    sep.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(png)
    return {"snapshot": str(png), "at": round(at, 2)}


def _separation_series(msgs, info) -> dict:
    out: dict[str, tuple[list, list]] = {}
    for m, msg in msgs:
        if m.msg_type != "truth" or len(msg["agents"]) < 2:
            continue
        ids = sorted(msg["agents"])
        xy = np.array([msg["agents"][i][:2] for i in ids])
        rad = np.array([float(info.get(i, {}).get("radius", 0.2)) for i in ids])
        gap = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) \
            - rad[:, None] - rad[None, :]
        np.fill_diagonal(gap, np.inf)
        for i, g in zip(ids, gap.min(axis=1), strict=True):
            ts, gs = out.setdefault(i, ([], []))
            ts.append(msg["t"])
            gs.append(float(g))
    return out


def add_arguments(p) -> None:
    p.add_argument("input", help="an .mcap log")
    p.add_argument("-o", "--output", help="the .rrd to write (default: IN with .rrd)")
    p.add_argument("--from", dest="t_from", type=float, help="from this sim time [s]")
    p.add_argument("--to", dest="t_to", type=float, help="up to this sim time [s]")
    p.add_argument("--ns", default=protocol.DEFAULT_NS, help="key prefix of the log")
    p.add_argument("--reach-time", type=float, default=ViewerParams.reach_time_s,
                   help="horizon of the drawn V_d regions [s] (default 1)")
    p.add_argument("--snapshot", metavar="PNG",
                   help="also draw the same data at one instant as a PNG (matplotlib)")
    p.add_argument("--at", type=float, help="sim time of --snapshot [s] (default: mid-run)")


def main(args) -> int:
    import json

    src = Path(args.input)
    if not src.exists():
        print(f"error: {src}: no such file", file=sys.stderr)
        return 2
    dst = Path(args.output) if args.output else src.with_suffix(".rrd")
    result = convert(src, dst, args.ns, ViewerParams(reach_time_s=args.reach_time),
                     args.t_from, args.t_to)
    if args.snapshot:
        result.update(render_snapshot(src, Path(args.snapshot), args.at,
                                      ViewerParams(reach_time_s=args.reach_time)))
    print(json.dumps({"output": str(dst), **result}))
    return 0
