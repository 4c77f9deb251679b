"""An AGV's recorded 2D map -> the `map_server` format: PGM image + YAML.

  agv-fleet export-map RUN_DIR --agent agv1 -o maps/agv1           the last map
  agv-fleet export-map FLEET.mcap --agent agv1 -o maps/agv1 --at 12 the last map at t <= 12 s

writes maps/agv1.pgm and maps/agv1.yaml (as `map_saver -f maps/agv1` does): trinary mode,
occupied 0, free 254, unknown 205, thresholds 0.65 / 0.196, origin = the map's lower-left corner.
The log holds maps when something subscribed to them during the run (`agv-fleet run` records
everything, so every recorded run does). Exit 2 on bad input, with one line saying why.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from agv_agent import map_codec, protocol

PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.196


class MapExportError(ValueError):
    """Bad input: the message says which file and what to do."""


# ------------------------------------------------------------------ pure conversion
def pgm_pixels(cells: np.ndarray) -> np.ndarray:
    """Map cells (row 0 at the origin's y) -> map_server pixels (row 0 at the top, max y)."""
    px = np.full(cells.shape, PGM_UNKNOWN, np.uint8)
    px[cells == map_codec.FREE] = PGM_FREE
    px[cells == map_codec.OCCUPIED] = PGM_OCCUPIED
    return px[::-1].copy()


def cells_from_pgm(px: np.ndarray) -> np.ndarray:
    """The inverse of pgm_pixels, as map_server reads a trinary map (negate 0)."""
    p = (255.0 - px[::-1].astype(float)) / 255.0
    cells = np.full(px.shape, map_codec.UNKNOWN, np.uint8)
    cells[p > OCCUPIED_THRESH] = map_codec.OCCUPIED
    cells[p < FREE_THRESH] = map_codec.FREE
    return cells


def map_yaml(image: str, resolution: float, origin) -> str:
    return (f"image: {image}\nmode: trinary\nresolution: {resolution!r}\n"
            f"origin: [{float(origin[0])!r}, {float(origin[1])!r}, 0.0]\nnegate: 0\n"
            f"occupied_thresh: {OCCUPIED_THRESH}\nfree_thresh: {FREE_THRESH}\n")


def pick(maps: list[map_codec.GridMap], at: float | None) -> map_codec.GridMap | None:
    """The last map (in log order) with t <= at (any t without `at`)."""
    chosen = None
    for m in maps:
        if at is None or m.t <= at:
            chosen = m
    return chosen


# ------------------------------------------------------------------ I/O
def log_path(arg: str) -> Path:
    p = Path(arg)
    if p.is_dir():
        p = p / "fleet.mcap"
    if not p.is_file():
        raise MapExportError(f"{p}: no such file (give a run folder holding fleet.mcap, or an "
                             ".mcap log)")
    return p


def read_maps(path: Path, ns: str = protocol.DEFAULT_NS) -> tuple[dict, bool]:
    """agent -> its maps in log order, and whether the log was truncated."""
    from agv_tools.mcap_log import McapLog

    log = McapLog(path)
    maps: dict[str, list] = {}
    keys = protocol.Keys(ns)
    for m, msg in log.decoded():
        if m.msg_type == "map" and keys.agent_of(m.key) == msg["id"]:
            gm = map_codec.decode_map(msg)
            if gm is not None:
                maps.setdefault(gm.agent, []).append(gm)
    return maps, log.truncated


def export_map(src: Path, agent: str, out: Path, at: float | None = None,
               ns: str = protocol.DEFAULT_NS) -> dict:
    maps, truncated = read_maps(src, ns)
    if not maps:
        raise MapExportError(f"{src}: no map messages in the log (it was recorded without "
                             f"anything subscribed to {protocol.Keys(ns).map('ID')})")
    if agent not in maps:
        raise MapExportError(f"{src}: no maps of agent {agent!r} (the log has maps of "
                             f"{', '.join(sorted(maps))})")
    gm = pick(maps[agent], at)
    if gm is None:
        raise MapExportError(f"{src}: no map of {agent} at or before t = {at} s (the first is "
                             f"at t = {maps[agent][0].t} s)")
    out.parent.mkdir(parents=True, exist_ok=True)
    pgm, yml = out.with_name(out.name + ".pgm"), out.with_name(out.name + ".yaml")
    ok, buf = cv2.imencode(".pgm", pgm_pixels(gm.cells))
    if not ok:
        raise RuntimeError("cv2.imencode failed on a PGM")
    pgm.write_bytes(buf.tobytes())
    yml.write_text(map_yaml(pgm.name, gm.resolution, gm.origin))
    occ = int((gm.cells == map_codec.OCCUPIED).sum())
    known = int((gm.cells != map_codec.UNKNOWN).sum())
    return {"pgm": str(pgm), "yaml": str(yml), "agent": agent, "t": gm.t, "tick": gm.tick,
            "width": int(gm.cells.shape[1]), "height": int(gm.cells.shape[0]),
            "resolution": gm.resolution, "origin": list(gm.origin), "occupied_cells": occ,
            "known_cells": known, "maps_in_log": len(maps[agent]), "truncated_input": truncated}


def add_arguments(p) -> None:
    p.add_argument("input", help="a run folder (holding fleet.mcap) or an .mcap log")
    p.add_argument("--agent", required=True, help="whose map, e.g. agv1")
    p.add_argument("-o", "--output", required=True, metavar="PREFIX",
                   help="writes PREFIX.pgm and PREFIX.yaml (e.g. maps/agv1)")
    p.add_argument("--at", type=float, metavar="T",
                   help="the last map at or before sim time T [s] (default: the last one)")
    p.add_argument("--ns", default=protocol.DEFAULT_NS, help="key prefix of the log")


def main(args) -> int:
    try:
        result = export_map(log_path(args.input), args.agent, Path(args.output), args.at,
                            args.ns)
    except MapExportError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if result["truncated_input"]:
        print(f"warning: {args.input}: the log is truncated; exported the last map it holds",
              file=sys.stderr)
    print(json.dumps(result))
    return 0
