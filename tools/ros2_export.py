"""A recorded log -> a rosbag2 MCAP: `ros2msg` schemas and CDR, written by `rosbags`.

  agv-fleet export FLEET.mcap --ros2 -o OUT.mcap     one rosbag2 storage file
  agv-fleet export FLEET.mcap --ros2 -o OUT_DIR      a rosbag2 directory (metadata.yaml too)

Topics and types: agv_tools.ros2_convert. Bag timestamps are the log's sim time.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

from agv_tools.ros2_convert import DISTRO_STORE, Ros2Converter, topic_type

from agv_agent import protocol


def export(src: Path, dst: Path, ns: str = protocol.DEFAULT_NS) -> dict:
    from agv_tools.mcap_log import McapLog
    from rosbags.rosbag2 import Writer
    from rosbags.rosbag2.enums import StoragePlugin
    from rosbags.typesys import Stores, get_typestore

    typestore = get_typestore(getattr(Stores, DISTRO_STORE))
    conv = Ros2Converter(typestore, ns)
    log = McapLog(src)
    drops = protocol.DropCounter()
    single = dst.suffix == ".mcap"
    dst.parent.mkdir(parents=True, exist_ok=True)
    # rosbags writes a bag directory; a single .mcap is that directory's storage file
    scratch = Path(tempfile.mkdtemp(prefix=".ros2-", dir=dst.parent)) if single else None
    bag = scratch / "bag" if single else dst
    if not single and dst.exists():
        shutil.rmtree(dst)
    counts: dict[str, int] = {}
    n = 0
    try:
        with Writer(bag, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP) as w:
            connections: dict[str, object] = {}
            for m, msg in log.decoded(drops):
                n += 1
                for topic, ros_msg in conv.feed(m.key, m.msg_type, msg, m.t):
                    conn = connections.get(topic)
                    msgtype = topic_type(topic)
                    if conn is None:
                        conn = connections[topic] = w.add_connection(topic, msgtype,
                                                                     typestore=typestore)
                    w.write(conn, m.log_time_ns, typestore.serialize_cdr(ros_msg, msgtype))
                    counts[topic] = counts.get(topic, 0) + 1
        if single:
            shutil.move(str(bag / "bag.mcap"), dst)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    return {"messages_read": n, "invalid_skipped": drops.total(),
            "undecodable_maps": conv.bad_maps, "undecodable_frames": conv.bad_frames,
            "written": dict(sorted(counts.items())), "truncated_input": log.truncated}
