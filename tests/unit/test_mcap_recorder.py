"""The MCAP recorder and reader without a network: what goes in comes out, per key, in order;
periodic flushes survive a kill; truncated files read and recover; a full queue drops, counted."""
import json
import shutil
import threading
import time

import pytest
from agv_tools.mcap_log import McapLog, McapRecorder, RecorderParams, recover
from mcap.reader import make_reader

from agv_agent import protocol
from agv_agent.protocol import Keys

K = Keys()


def state(agent: str, tick: int) -> bytes:
    return protocol.encode("state", id=agent, tick=tick, t=0.1 * tick, pose=[0.1 * tick, 0, 0],
                           v=0.5, w=0.0, vd=[0.4, 0.6, -0.1, 0.1], radius=0.2, priority=1,
                           mode="driving", goal=[5.0, 0.0])


def sense(agent: str, tick: int) -> bytes:
    return protocol.encode("sense", tick=tick, t=0.1 * tick, enc=[tick, tick],
                           depth=bytes(range(256)) * 40, hear={"agv2": [0.0, 1.0]})


def feed(rec, ticks: int, agents=("agv1", "agv2")) -> dict:
    sent = {}
    for tick in range(ticks):
        for a in agents:
            for key, payload in ((K.sense(a), sense(a, tick)), (K.state(a), state(a, tick))):
                assert rec.on_sample(key, payload)
                sent[key] = sent.get(key, 0) + 1
    return sent


def wait_until(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not met in time"
        time.sleep(0.01)


def test_every_message_comes_back_per_key_with_sim_log_time_and_schemas(tmp_path):
    path = tmp_path / "a.mcap"
    rec = McapRecorder(path)
    sent = feed(rec, 30)
    rec.on_sample(K.faults, protocol.encode("faults", kind="clear"))      # no `t`
    rec.on_sample(K.truth, b"\xc1 not msgpack")                            # hostile
    rec.close()
    assert rec.dropped == 0 and rec.error is None
    log = McapLog(path)
    msgs = list(log.messages())
    assert not log.truncated
    counts = {}
    for m in msgs:
        counts[m.key] = counts.get(m.key, 0) + 1
    assert counts == {**sent, K.faults: 1, K.truth: 1}
    # file order is arrival order; sequence numbers increase
    assert [m.sequence for m in msgs] == sorted(m.sequence for m in msgs)
    last_sense = [m for m in msgs if m.key == K.sense("agv2")][-1]
    assert last_sense.log_time_ns == round(2.9e9)                          # sim time of t
    assert msgs[-2].log_time_ns == msgs[-1].log_time_ns == round(2.9e9)   # last one seen
    assert abs(msgs[0].publish_time_ns - time.time_ns()) < 60e9           # receipt, wall
    assert protocol.decode("sense", last_sense.data)["depth"] == bytes(range(256)) * 40
    with open(path, "rb") as f:                                            # a complete MCAP
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == sum(sent.values()) + 2
        chans = {c.topic: c for c in summary.channels.values()}
        assert chans[K.state("agv1")].message_encoding == "msgpack"
        schema = summary.schemas[chans[K.state("agv1")].schema_id]
        assert schema.encoding == "jsonschema" and schema.name == "agv.state"
        assert json.loads(schema.data) == protocol.json_schema("state")
        assert len({c.schema_id for c in chans.values()}) == 4   # one per message type


def test_on_sample_from_many_threads_loses_nothing(tmp_path):
    rec = McapRecorder(tmp_path / "t.mcap")
    per_thread = 500

    def work(agent):
        for i in range(per_thread):
            rec.on_sample(K.state(agent), state(agent, i))

    threads = [threading.Thread(target=work, args=(f"agv{i}",)) for i in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    rec.close()
    counts = McapLog(tmp_path / "t.mcap").counts()
    assert counts == {K.state(f"agv{i}"): per_thread for i in range(4)}
    seqs = [m.sequence for m in McapLog(tmp_path / "t.mcap").messages()]
    assert len(set(seqs)) == len(seqs)


def test_a_snapshot_after_a_flush_holds_everything_before_it(tmp_path):
    """What a SIGKILL leaves: the bytes on disk at that moment, without the summary."""
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path)
    sent = feed(rec, 20)
    assert rec.sync(timeout=10)
    shutil.copy(path, tmp_path / "killed.mcap")
    feed(rec, 5)                         # more traffic after the last flush: may be lost
    rec.close()
    log = McapLog(tmp_path / "killed.mcap")
    assert log.counts() == sent
    assert log.truncated                 # no summary, no footer: the reader says so
    result = recover(tmp_path / "killed.mcap", tmp_path / "fixed.mcap")
    assert result["messages"] == sum(sent.values()) and result["truncated"]
    fixed = McapLog(tmp_path / "fixed.mcap")
    assert fixed.counts() == sent and not fixed.truncated
    with open(tmp_path / "fixed.mcap", "rb") as f:
        assert make_reader(f).get_summary().statistics.message_count == sum(sent.values())


def test_the_writer_flushes_on_its_own_every_interval(tmp_path):
    path = tmp_path / "p.mcap"
    rec = McapRecorder(path, params=RecorderParams(flush_interval_s=0.05))
    sent = feed(rec, 10)

    def on_disk():
        shutil.copy(path, tmp_path / "snap.mcap")
        return McapLog(tmp_path / "snap.mcap").counts() == sent

    wait_until(on_disk)                  # no sync(), no close(): the timer flushed it
    assert rec.flushes >= 1
    rec.close()


def test_by_default_a_flush_comes_at_least_every_second(tmp_path):
    """Issue 7: the defaults (`agv-fleet run`'s recorder, `agv-fleet record` without
    --flush-interval) flush at least every second: what is fed is on disk ~1 s later."""
    from agv_tools.cli import build_parser

    assert RecorderParams().flush_interval_s <= 1.0
    words = ["record", str(tmp_path / "x.mcap")]
    assert build_parser(words).parse_args(words).flush_interval <= 1.0
    path = tmp_path / "d.mcap"
    rec = McapRecorder(path)
    try:
        assert rec.sync(timeout=10)        # the writer is up; nothing is pending
        t0 = time.monotonic()
        sent = feed(rec, 5)

        def on_disk():
            shutil.copy(path, tmp_path / "snap.mcap")
            return McapLog(tmp_path / "snap.mcap").counts() == sent

        wait_until(on_disk, timeout=10.0)  # no sync(), no close(): the timer flushed it
        waited = time.monotonic() - t0
        # 1 s interval + 0.5 s of scheduling slack on a loaded 2-core machine
        assert waited <= 1.5, waited
    finally:
        rec.close()


@pytest.mark.parametrize("fraction", [0.05, 0.3, 0.5, 0.77, 0.99])
def test_a_file_cut_anywhere_reads_as_a_prefix(tmp_path, fraction):
    path = tmp_path / "full.mcap"
    rec = McapRecorder(path, params=RecorderParams(chunk_size=20_000))   # many chunks
    feed(rec, 40)
    rec.close()
    full = list(McapLog(path).messages())
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[:int(len(data) * fraction)])
    log = McapLog(cut)
    part = list(log.messages())
    assert log.truncated
    assert [m.sequence for m in part] == [m.sequence for m in full[:len(part)]]
    assert all(a.data == b.data for a, b in zip(part, full, strict=False))
    if fraction > 0.5:
        assert len(part) > 0


def test_a_full_queue_drops_and_counts_instead_of_blocking(tmp_path):
    rec = McapRecorder(tmp_path / "q.mcap", params=RecorderParams(queue_size=10))
    gate = threading.Event()
    real_add = rec._out.add
    rec._out.add = lambda *a, **kw: (gate.wait(), real_add(*a, **kw))   # a stalled disk
    results = [rec.on_sample(K.state("agv1"), state("agv1", i)) for i in range(30)]
    assert results.count(False) >= 19                 # 10 queued, at most 1 being written
    assert rec.dropped == results.count(False)
    gate.set()
    rec.close()
    assert rec.written == results.count(True)
    assert McapLog(tmp_path / "q.mcap").counts()[K.state("agv1")] == rec.written
    assert rec.on_sample(K.state("agv1"), state("agv1", 99)) is False   # after close


def test_a_full_disk_stops_the_writer_says_why_and_leaves_a_readable_prefix(tmp_path,
                                                                              monkeypatch):
    import agv_tools.mcap_log
    from full_disk import full_disk_open

    monkeypatch.setattr(agv_tools.mcap_log, "open", full_disk_open(15_000), raising=False)
    path = tmp_path / "full.mcap"
    rec = McapRecorder(path, params=RecorderParams(chunk_size=20_000))
    sent = sum(feed(rec, 40).values())
    wait_until(lambda: rec.error is not None)
    assert not rec.on_sample(K.state("agv1"), state("agv1", 99))   # dropped, not queued
    rec.close()                                                      # does not raise
    assert "No space left on device" in rec.error and rec.stats()["error"] == rec.error
    assert 0 < rec.written < sent and rec.dropped >= 1
    log = McapLog(path)
    part = list(log.messages())
    assert log.truncated and len(part) > 0                   # the chunks before the failure
    assert all(protocol.decode(m.msg_type, m.data) is not None for m in part)
    assert path.stat().st_size == 15_000                    # filled to the last byte
