"""Fleet traffic to MCAP and back: one channel per key, msgpack messages, a JSON Schema per type.

Writing (`McapRecorder`): `on_sample(key, payload)` is called from Zenoh callback threads, so it
only stamps the receipt time and a sequence number and puts the sample on a bounded queue; one
writer thread owns the `mcap` Writer. Log time is sim time (the message's `t`, else the last one
seen), publish time is receipt time (wall clock, ns). The writer closes the chunk in progress
(zstd) at least every `flush_interval_s`, so a recorder killed with SIGKILL loses at most that
much: everything before it is complete chunks + message indexes on disk. A full queue drops the
sample and counts it (`dropped`), it never blocks the Zenoh thread. A write that fails (a full
disk, any exception) stops the writer: `error` says why, every later sample is dropped and
counted, and the file is left as it was, a prefix that `McapLog` reads and `recover` completes
(a summary section written after a failed write could index chunks that are not on disk).

Reading (`McapLog`): the file is read as a stream of records in file order (= arrival order),
without the summary section, so a truncated file reads up to its last whole chunk
(`truncated` says so). `recover(src, dst)` rewrites such a file into a complete one.
"""
from __future__ import annotations

import itertools
import json
import queue
import threading
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from agv_agent import protocol
from agv_agent.protocol import Keys

MESSAGE_ENCODING = "msgpack"
SCHEMA_ENCODING = "jsonschema"
PROFILE = ""                     # no well-known MCAP profile fits msgpack + jsonschema
LIBRARY = "agv-fleet"
_STOP = object()                 # queue sentinel: the writer thread ends after it


@dataclass(frozen=True)
class RecorderParams:
    flush_interval_s: float = 1.0    # wall-clock seconds between chunk flushes (max loss on kill)
    chunk_size: int = 4_000_000      # bytes; a chunk closes earlier when it grows past this
    queue_size: int = 200_000        # samples buffered between Zenoh threads and the writer
    compression: str = "zstd"        # zstd | none


def schema_name(msg_type: str) -> str:
    return f"agv.{msg_type}"


def _sim_time_ns(payload: bytes) -> int | None:
    """The message's own sim time `t` in ns, or None (faults, config, non-msgpack: a hostile
    payload is recorded as it came)."""
    t = protocol.sim_time(payload)
    if t is not None and 0 <= t < 1e9:
        return round(t * 1e9)
    return None


class McapWriter:
    """A thin single-threaded wrapper: channels by key, schemas by message type."""

    def __init__(self, stream, ns: str = protocol.DEFAULT_NS, chunk_size: int = 4_000_000,
                 compression: str = "zstd", message_encoding: str = MESSAGE_ENCODING):
        self.keys = Keys(ns)
        comp = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}[compression]
        self._writer = Writer(stream, compression=comp, chunk_size=chunk_size)
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._encoding = message_encoding
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}

    def channel(self, key: str, msg_type: str | None = None) -> int:
        ch = self._channels.get(key)
        if ch is None:
            msg_type = msg_type or self.keys.message_type(key) or "unknown"
            sid = self._schemas.get(msg_type)
            if sid is None:
                schema = protocol.json_schema(msg_type) if msg_type in protocol.SCHEMAS else {}
                sid = self._writer.register_schema(schema_name(msg_type), SCHEMA_ENCODING,
                                                   json.dumps(schema).encode())
                self._schemas[msg_type] = sid
            ch = self._writer.register_channel(key, self._encoding, sid,
                                               metadata={"msg_type": msg_type})
            self._channels[key] = ch
        return ch

    def add(self, key: str, data: bytes, log_time_ns: int, publish_time_ns: int,
            sequence: int, msg_type: str | None = None) -> None:
        self._writer.add_message(self.channel(key, msg_type), log_time=log_time_ns, data=data,
                                 publish_time=publish_time_ns, sequence=sequence)

    def flush(self) -> None:
        """Close the chunk in progress and push it to the OS (survives a SIGKILL)."""
        self._writer.flush()

    def finish(self) -> None:
        self._writer.finish()


class McapRecorder:
    """Records `(key, payload)` samples from any thread; see the module docstring."""

    def __init__(self, path: Path, ns: str = protocol.DEFAULT_NS,
                 params: RecorderParams | None = None):
        self.params = params = params or RecorderParams()
        self.path = Path(path)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._out = McapWriter(self._file, ns, params.chunk_size, params.compression)
        self._queue: queue.Queue = queue.Queue(maxsize=params.queue_size)
        self._seq = itertools.count(1)       # next() is atomic under the GIL
        self._closed = threading.Event()
        self.counts: Counter = Counter()      # written, per key
        self.drops: Counter = Counter()       # dropped (queue full or closed), per key
        self.flushes = 0
        self.error: str | None = None
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._thread.start()

    @property
    def dropped(self) -> int:
        return sum(self.drops.values())

    @property
    def pending(self) -> int:
        """Samples queued, not yet written."""
        return self._queue.qsize()

    @property
    def written(self) -> int:
        return sum(self.counts.values())

    def on_sample(self, key: str, payload: bytes) -> bool:
        """Queue one sample; False (and counted) when it had to be dropped. Never blocks."""
        item = (str(key), bytes(payload), time.time_ns(), next(self._seq))
        if self._closed.is_set() or self.error is not None:
            self.drops[item[0]] += 1
            return False
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.drops[item[0]] += 1
            return False
        return True

    def _run(self) -> None:
        sim_ns = 0
        interval = self.params.flush_interval_s
        next_flush = time.monotonic() + interval
        dirty = False
        try:
            while True:
                timeout = max(0.0, next_flush - time.monotonic()) if dirty else interval
                try:
                    item = self._queue.get(timeout=timeout)
                except queue.Empty:
                    item = None
                if item is _STOP:
                    break
                if isinstance(item, threading.Event):     # sync(): flush now, then signal
                    if dirty:
                        self._out.flush()
                        self._file.flush()
                        self.flushes += 1
                        dirty = False
                    item.set()
                    continue
                if item is not None:
                    key, data, recv_ns, seq = item
                    t = _sim_time_ns(data)
                    if t is not None:
                        sim_ns = t
                    self._out.add(key, data, sim_ns, recv_ns, seq)
                    self.counts[key] += 1
                    dirty = True
                now = time.monotonic()
                if dirty and now >= next_flush:
                    self._out.flush()
                    self._file.flush()
                    self.flushes += 1
                    dirty = False
                if not dirty:
                    next_flush = now + interval
        except Exception as exc:  # noqa: BLE001 - keep the reason for close() to report
            self.error = f"{type(exc).__name__}: {exc}"
        self._drain_as_drops()

    def _drain_as_drops(self) -> None:
        """Anything still queued will never be written: count it (and release sync waiters)."""
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if isinstance(item, threading.Event):
                item.set()
            elif item is not _STOP:
                self.drops[item[0]] += 1

    def sync(self, timeout: float | None = None) -> bool:
        """Block until everything queued so far is written and flushed to the OS."""
        done = threading.Event()
        if self._closed.is_set() or not self._thread.is_alive():
            return False
        try:
            self._queue.put(done, timeout=timeout)
        except queue.Full:
            return False
        return done.wait(timeout)

    def close(self) -> None:
        """Write everything queued, then the summary section (unless a write failed: see the
        module docstring). Never raises: a failure is kept in `error`. Idempotent."""
        if self._closed.is_set():
            return
        self._closed.set()
        if self._thread.is_alive():
            self._queue.put(_STOP)        # behind everything queued: all of it gets written
        self._thread.join()
        self._drain_as_drops()      # samples that raced past the closed check
        for step in (() if self.error else (self._out.finish,)) + (self._file.close,):
            try:
                step()
            except Exception as exc:  # noqa: BLE001 - kept for the caller to report
                self.error = self.error or f"{type(exc).__name__}: {exc}"

    def stats(self) -> dict:
        return {"written": self.written, "dropped": self.dropped, "flushes": self.flushes,
                "keys": len(self.counts), "error": self.error}


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogMessage:
    key: str
    msg_type: str | None        # protocol message type, None for keys outside the protocol
    log_time_ns: int            # sim time
    publish_time_ns: int        # receipt time (wall clock) at the recorder
    sequence: int
    data: bytes
    encoding: str = MESSAGE_ENCODING

    @property
    def t(self) -> float:
        return self.log_time_ns * 1e-9


class McapLog:
    """Messages of an MCAP log in file (arrival) order; tolerant of a truncated tail."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.truncated = False
        self.error: str | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def messages(self) -> Iterator[LogMessage]:
        self.truncated, self.error = False, None
        with open(self.path, "rb") as f:
            records = StreamReader(f, validate_crcs=True, record_size_limit=1 << 30).records
            while True:
                try:
                    rec = next(records)
                except StopIteration:
                    return
                except Exception as exc:  # noqa: BLE001 - McapError, struct.error, ZstdError
                    self.truncated, self.error = True, f"{type(exc).__name__}: {exc}"
                    return
                if isinstance(rec, Message):
                    ch = self.channels.get(rec.channel_id)
                    if ch is None:
                        continue
                    msg_type = ch.metadata.get("msg_type")
                    if not msg_type:
                        sch = self.schemas.get(ch.schema_id)
                        msg_type = sch.name.removeprefix("agv.") if sch else None
                    yield LogMessage(ch.topic, msg_type if msg_type in protocol.SCHEMAS
                                     else None, rec.log_time, rec.publish_time, rec.sequence,
                                     rec.data, ch.message_encoding)
                elif isinstance(rec, Channel):
                    self.channels[rec.id] = rec
                elif isinstance(rec, Schema):
                    self.schemas[rec.id] = rec

    def decoded(self, drops: protocol.DropCounter | None = None
                ) -> Iterator[tuple[LogMessage, dict]]:
        """(message, decoded payload) for every protocol message that validates."""
        for m in self.messages():
            if m.msg_type is None or m.encoding != MESSAGE_ENCODING:
                continue
            msg = protocol.decode(m.msg_type, m.data, drops)
            if msg is not None:
                yield m, msg

    def counts(self) -> Counter:
        return Counter(m.key for m in self.messages())


def agents_in(log, ns: str = protocol.DEFAULT_NS) -> list[str]:
    """The fleet's ids: the start event's, else every id a key names."""
    ids: set[str] = set()
    keys = protocol.Keys(ns)
    for m in log.messages():
        if m.msg_type == "events":
            msg = protocol.decode("events", m.data)
            if msg is not None and msg["kind"] == "start":
                found = (msg.get("detail") or {}).get("agents")
                if found:
                    return sorted(found)
        agent = keys.agent_of(m.key)
        if agent and m.msg_type in ("state", "sense", "plan", "map"):
            ids.add(agent)
    return sorted(ids)


def recover(src: Path, dst: Path, ns: str = protocol.DEFAULT_NS,
            params: RecorderParams | None = None) -> dict:
    """Rewrite a (possibly truncated) log into a complete MCAP file; returns what it did."""
    params = params or RecorderParams()
    log = McapLog(src)
    n = 0
    with open(dst, "wb") as f:
        out = McapWriter(f, ns, params.chunk_size, params.compression)
        for m in log.messages():
            out.add(m.key, m.data, m.log_time_ns, m.publish_time_ns, m.sequence, m.msg_type)
            n += 1
        out.finish()
    return {"messages": n, "truncated": log.truncated, "error": log.error}
