"""An MCAP log with the same channels and JSON Schemas, messages as JSON (`agv-fleet export`).

Foxglove decodes `json` messages with a `jsonschema` schema but not msgpack, so every message is
unpacked and re-encoded as JSON. Bytes fields (the depth PNG of `sense`) become base64 strings,
which is what the schemas already declare (`contentEncoding: base64`); `--drop-bytes` leaves them
out instead (a camera run's export shrinks ~10x). Log and publish times, sequence numbers and
the file order are kept. A message that is not msgpack is skipped and counted.
"""
from __future__ import annotations

import base64
import json
import math
from pathlib import Path

from agv_tools.mcap_log import McapLog, McapWriter, RecorderParams

from agv_agent import protocol

_BYTES = (bytes, bytearray, memoryview)


def to_json_value(obj, drop_bytes: bool = False):
    """msgpack value -> JSON-able value: bytes to base64 (or None when dropped)."""
    if isinstance(obj, _BYTES):
        return None if drop_bytes else base64.b64encode(bytes(obj)).decode("ascii")
    if isinstance(obj, dict):
        return {str(k): to_json_value(v, drop_bytes) for k, v in obj.items()
                if not (drop_bytes and isinstance(v, _BYTES))}
    if isinstance(obj, (list, tuple)):
        return [to_json_value(v, drop_bytes) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):   # not JSON; null keeps the slot
        return None
    return obj


def export(src: Path, dst: Path, drop_bytes: bool = False, ns: str = protocol.DEFAULT_NS,
           params: RecorderParams | None = None) -> dict:
    params = params or RecorderParams()
    log = McapLog(src)
    n = skipped = 0
    with open(dst, "wb") as f:
        out = McapWriter(f, ns, params.chunk_size, params.compression, message_encoding="json")
        for m in log.messages():
            try:
                obj = protocol.unpack(m.data)
            except Exception:  # noqa: BLE001 - whatever was recorded, hostile or not
                skipped += 1
                continue
            data = json.dumps(to_json_value(obj, drop_bytes), separators=(",", ":"),
                              allow_nan=False).encode()
            out.add(m.key, data, m.log_time_ns, m.publish_time_ns, m.sequence, m.msg_type)
            n += 1
        out.finish()
    return {"messages": n, "skipped": skipped, "truncated_input": log.truncated,
            "bytes_fields": "dropped" if drop_bytes else "base64"}
