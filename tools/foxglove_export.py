"""Foxglove sinks of the scene (agv_tools.foxglove_scene): an MCAP file, a live WebSocket
server, or both, written by the `foxglove-sdk` package (its schemas, its protocol).

  agv-fleet export FLEET.mcap --foxglove -o OUT.mcap     a recorded log, in sim time
  agv-fleet run ... --foxglove-mcap OUT.mcap             the recorder writes it as well
  agv-fleet run ... --foxglove [PORT]                    live, ws://127.0.0.1:PORT (8765)

Every channel is declared up front from the fleet's ids, so a viewer that connects before the
run starts sees them all. Log times are sim time [ns].
"""
from __future__ import annotations

import json
import queue
import sys
import threading
from pathlib import Path

import foxglove
from agv_tools.foxglove_scene import FoxgloveScene, SceneParams, json_schemas, topics
from foxglove import channels as fc

from agv_agent import protocol

DEFAULT_PORT = 8765
SCENE_TYPES = ("events", "truth", "state", "plan", "links", "map", "sense")


class FoxgloveSink:
    """One foxglove.Context with a channel per topic; feed() converts and logs. Not
    thread-safe (LiveFoxglove serialises through its queue)."""

    def __init__(self, agents, mcap_path: Path | None = None, port: int | None = None,
                 host: str = "127.0.0.1", ns: str = protocol.DEFAULT_NS,
                 params: SceneParams | None = None):
        self.ctx = foxglove.Context()
        self.scene = FoxgloveScene(ns, params)
        self.channels: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        schemas = json_schemas()
        # channels before sinks: a sink sees every channel from its first message on
        for topic, kind in topics(sorted(agents)).items():
            if kind.startswith("json:"):
                name = kind[5:]
                self.channels[topic] = foxglove.Channel(
                    topic, message_encoding="json", context=self.ctx,
                    schema=foxglove.Schema(name=name, encoding="jsonschema",
                                           data=json.dumps(schemas[name]).encode()))
            else:
                self.channels[topic] = getattr(fc, f"{kind}Channel")(topic, context=self.ctx)
        self.writer = None
        self.server = None
        if port is not None:         # first: a taken port fails before any file is made
            self.server = foxglove.start_server(name="agv-fleet", host=host, port=port,
                                                context=self.ctx)
        if mcap_path is not None:
            Path(mcap_path).parent.mkdir(parents=True, exist_ok=True)
            self.writer = foxglove.open_mcap(str(mcap_path), allow_overwrite=True,
                                             context=self.ctx)
        self.skipped = 0     # messages for an agent the sink was not told of

    @property
    def port(self) -> int | None:
        return None if self.server is None else self.server.port

    def feed(self, key: str, msg_type: str, msg: dict, log_time_ns: int | None = None) -> None:
        if msg_type not in SCENE_TYPES:
            return
        for topic, out in self.scene.feed(key, msg_type, msg):
            ch = self.channels.get(topic)
            if ch is None:
                self.skipped += 1
                continue
            t_ns = log_time_ns if log_time_ns is not None else round(self.scene.t * 1e9)
            ch.log(json.dumps(out).encode() if isinstance(out, dict) else out, log_time=t_ns)
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        if self.server is not None:
            self.server.stop()
            self.server = None


class LiveFoxglove:
    """A FoxgloveSink fed from Zenoh callback threads: feed() only queues (dropping, counted,
    when full); one thread converts and logs."""

    def __init__(self, agents, mcap_path: Path | None = None, port: int | None = None,
                 ns: str = protocol.DEFAULT_NS, queue_size: int = 20_000):
        self.sink = FoxgloveSink(agents, mcap_path, port, ns=ns)
        self.dropped = 0
        self.error: str | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=queue_size)
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="foxglove-live", daemon=True)
        self._thread.start()

    def feed(self, key: str, msg_type: str, msg: dict) -> None:
        if self._closed or msg_type not in SCENE_TYPES:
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
                self.sink.feed(*item)
            except Exception as exc:  # noqa: BLE001 - a viewer problem must not stop the run
                self.error = f"{type(exc).__name__}: {exc}"

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._queue.put(None)
        self._thread.join()
        self.sink.close()
        if self.error or self.dropped:
            print(f"foxglove: {self.dropped} messages dropped"
                  + (f", last error {self.error}" if self.error else ""), file=sys.stderr)


def export(src: Path, dst: Path, ns: str = protocol.DEFAULT_NS,
           params: SceneParams | None = None) -> dict:
    """A recorded log -> an MCAP of Foxglove's well-known schemas; returns what it wrote."""
    from agv_tools.mcap_log import McapLog, agents_in

    log = McapLog(src)
    sink = FoxgloveSink(agents_in(log, ns), mcap_path=dst, ns=ns, params=params)
    drops = protocol.DropCounter()
    n = 0
    try:
        for m, msg in log.decoded(drops):
            sink.feed(m.key, m.msg_type, msg, m.log_time_ns)
            n += 1
    finally:
        sink.close()
    return {"messages_read": n, "invalid_skipped": drops.total(),
            "undecodable_maps": sink.scene.bad_maps, "undecodable_frames": sink.scene.bad_frames,
            "written": dict(sorted(sink.counts.items())), "truncated_input": log.truncated}
