"""Fleet traffic to MCAP: one channel per key, msgpack messages with a JSON Schema per type.

Log time is sim time (from the message's `t`, else the last seen), publish time is receipt time.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from mcap.writer import CompressionType, Writer

from agv_agent import protocol
from agv_agent.protocol import Keys


class McapRecorder:
    def __init__(self, path: Path, ns: str = protocol.DEFAULT_NS):
        self.keys = Keys(ns)
        self._file = open(path, "wb")
        self._writer = Writer(self._file, compression=CompressionType.ZSTD, chunk_size=256_000)
        self._writer.start(profile="", library="agv-fleet")
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._sim_ns = 0
        self._seq = 0
        self.counts: dict[str, int] = {}
        self._closed = False

    def _channel(self, key: str) -> int:
        ch = self._channels.get(key)
        if ch is None:
            msg_type = self.keys.message_type(key) or "unknown"
            sid = self._schemas.get(msg_type)
            if sid is None:
                schema = protocol.json_schema(msg_type) if msg_type in protocol.SCHEMAS else {}
                sid = self._writer.register_schema(f"agv.{msg_type}", "jsonschema",
                                                   json.dumps(schema).encode())
                self._schemas[msg_type] = sid
            ch = self._writer.register_channel(key, "msgpack", sid)
            self._channels[key] = ch
        return ch

    def on_sample(self, key: str, payload: bytes) -> None:
        recv_ns = time.time_ns()
        try:
            t = protocol.unpack(payload).get("t")
            if isinstance(t, (int, float)) and 0 <= t < 1e9:
                self._sim_ns = int(t * 1e9)
        except Exception:  # noqa: BLE001 - record hostile payloads as they came
            pass
        with self._lock:
            if self._closed:
                return
            ch = self._channel(key)
            self._seq += 1
            self._writer.add_message(ch, log_time=self._sim_ns, data=payload,
                                     publish_time=recv_ns, sequence=self._seq)
            self.counts[key] = self.counts.get(key, 0) + 1

    def close(self) -> None:
        with self._lock:
            if not self._closed:
                self._closed = True
                self._writer.finish()
                self._file.close()
