"""The msgspec schemas read the bytes the hand-written validators put on the wire, and write the
same bytes: tests/fixtures/wire-v1.mcap was recorded by a fleet of the older code."""
import json
from collections import Counter
from pathlib import Path

import msgpack
import pytest
from agv_tools.mcap_log import McapLog
from agv_tools.summarize_cli import summarize
from agv_tools.summary_builder import without_timing

from agv_agent import protocol
from agv_agent.protocol import DropCounter

FIXTURES = Path(__file__).resolve().parent.parent / "fixtures"
LOG = FIXTURES / "wire-v1.mcap"


def messages():
    return [m for m in McapLog(LOG).messages() if m.msg_type is not None]


def test_the_old_log_holds_every_kind_of_message_it_should():
    counts = Counter(m.msg_type for m in messages())
    assert set(counts) == {"sense", "cmd", "state", "plan", "stats", "links", "events", "truth"}
    assert sum(counts.values()) > 300
    plans = [protocol.decode("plan", m.data) for m in messages() if m.msg_type == "plan"]
    assert all(p.get("scores") for p in plans)           # recorded with --plan-scores
    senses = [protocol.decode("sense", m.data) for m in messages() if m.msg_type == "sense"]
    assert any(s.get("depth") for s in senses)


def test_every_old_message_decodes_to_what_an_independent_decoder_reads():
    drops = DropCounter()
    for m in messages():
        new = protocol.decode(m.msg_type, m.data, drops)
        assert new is not None, (m.key, drops.last_error)
        raw = msgpack.unpackb(m.data, raw=False)
        known = {k: v for k, v in raw.items() if k in protocol.SCHEMAS[m.msg_type].__annotations__}
        assert new == known, m.key          # == is numeric: 5 == 5.0 where a float is due
    assert drops.total() == 0


def test_the_encoder_writes_the_old_bytes_byte_for_byte():
    for m in messages():
        raw = msgpack.unpackb(m.data, raw=False)
        fields = {k: v for k, v in raw.items() if k != protocol.VERSION_KEY}
        assert protocol.encode(m.msg_type, **fields) == m.data, m.key


def common(new, old):
    """`new` restricted to the keys `old` has, recursively: a summary of today's code may hold
    fields the recording's code did not write yet."""
    if isinstance(new, dict) and isinstance(old, dict):
        return {k: common(new[k], old[k]) for k in old}
    return new


def test_the_old_log_summarises_as_its_own_run_did():
    recorded = without_timing(json.loads((FIXTURES / "wire-v1.summary.json").read_text()))
    assert common(without_timing(summarize(LOG)), recorded) == recorded


@pytest.mark.parametrize("hostile", [
    {"detail": msgpack.ExtType(1, b"x")},                       # an extension type
    {"detail": {1: "an integer key"}},
    {"detail": {"t": msgpack.Timestamp(0)}},                    # decodes to a datetime
    {"a": None},                                                # nil for an optional field
])
def test_values_no_schema_allows_are_dropped_and_counted(hostile):
    event = {protocol.VERSION_KEY: 1, "tick": 1, "t": 0.1, "kind": "collision", **hostile}
    drops = DropCounter()
    assert protocol.decode("events", msgpack.packb(event, strict_types=False), drops) is None
    assert drops.dropped["events"] == 1
