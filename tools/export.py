"""`agv-fleet export`: a recorded log in the formats other tools read.

  agv-fleet export FLEET.mcap -o OUT.mcap              JSON messages, the log's JSON Schemas
  agv-fleet export FLEET.mcap --foxglove -o OUT.mcap   Foxglove's well-known schemas: frames,
                                                       3D scene, maps, depth images, log
  agv-fleet export FLEET.mcap --ros2 -o OUT.mcap       rosbag2 MCAP: ROS 2 standard messages
                                                       in CDR (-o DIR: a bag directory)

A truncated log (a recorder killed mid-run) exports what it holds, and the command says so on
stderr and as "truncated_input" in the JSON it prints. Exit 2 on bad input.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from agv_agent import protocol


def add_arguments(p) -> None:
    p.add_argument("input", help="an .mcap log (msgpack messages), or a run folder holding one")
    p.add_argument("-o", "--output", required=True, help="the .mcap to write")
    fmt = p.add_mutually_exclusive_group()
    fmt.add_argument("--foxglove", action="store_true",
                     help="Foxglove's well-known schemas (SceneUpdate, FrameTransforms, Grid, "
                          "CompressedImage, CameraCalibration, Log)")
    fmt.add_argument("--ros2", action="store_true",
                     help="a rosbag2 MCAP of ROS 2 standard messages (CDR, ros2msg schemas)")
    p.add_argument("--drop-bytes", action="store_true",
                   help="JSON export: leave bytes fields (depth PNG) out instead of base64")
    p.add_argument("--ns", default=protocol.DEFAULT_NS, help="key prefix of the log")


def main(args) -> int:
    src = Path(args.input)
    if src.is_dir():
        src = src / "fleet.mcap"
    if not src.is_file():
        print(f"error: {src}: no such file (give an .mcap log or a run folder holding "
              "fleet.mcap)", file=sys.stderr)
        return 2
    dst = Path(args.output)
    if args.foxglove:
        from agv_tools.foxglove_export import export
        result = export(src, dst, args.ns)
    elif args.ros2:
        from agv_tools.ros2_export import export
        result = export(src, dst, args.ns)
    else:
        from agv_tools.json_export import export
        result = export(src, dst, args.drop_bytes, args.ns)
    if result.get("truncated_input"):
        n = result.get("messages_read", result.get("messages"))
        print(f"warning: {src}: the log is truncated; exported the {n} messages before the "
              "damage", file=sys.stderr)
    print(json.dumps({"output": str(dst), **result}))
    return 0
