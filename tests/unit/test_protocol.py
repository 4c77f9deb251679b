"""Every message round-trips; malformed payloads are dropped and counted, never raised."""
import math

import msgpack
import numpy as np
import pytest

from agv_agent import latency, protocol
from agv_agent.protocol import SCHEMA_VERSION, VERSION_KEY, DropCounter, Keys

GOOD = {
    "sense": dict(tick=3, t=0.3, enc=[10, -4], hear={"agv2": [0.0, 0.0]}, fix=[1.0, 2.0, 0.1],
                  depth=b"\x89PNG", intrinsics={"fx": 50.0}, halted=False),
    "cmd": dict(tick=3, v=0.5, w=-0.2),
    "state": dict(id="agv1", tick=3, t=0.3, pose=[1.0, 2.0, 0.5], v=0.4, w=0.0,
                  vd=[0.3, 0.5, -0.3, 0.3], radius=0.2, priority=1, mode="driving",
                  goal=[0.0, 0.0], plan_ms=1.2),
    "plan": dict(id="agv1", tick=3, t=0.3, traj=[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]],
                 scores={"heading": [0.1, 0.2]}, rejected={"v_a": 3}),
    "map": dict(id="agv1", tick=3, t=0.3, resolution=0.05, origin=[-1.0, -2.0], width=2,
                height=1, cells=b"\x89PNG"),
    "stats": dict(id="agv1", tick=3, t=0.3, counters={"cycles": 3.0},
                  latency_hist=[0] * latency.N_BINS),
    "links": dict(tick=1, t=0.1, hear={"agv1": {"agv2": [0.3, 100.0]}}),
    "events": dict(tick=1, t=0.1, kind="collision", a="agv1", b="obstacle", xy=[1.0, 1.0]),
    "truth": dict(tick=1, t=0.1, agents={"agv1": [0.0, 0.0, 0.0, 0.0, 0.0]},
                  sub={"agv1": [[0.0, 0.0, 0.0]]}),
    "faults": dict(kind="blackout", agents=["agv1"], duration=2.0),
    "config": dict(agent={"id": "agv1"}, world={"seed": 0}),
}


def test_every_schema_has_an_example():
    assert set(GOOD) == set(protocol.SCHEMAS)


@pytest.mark.parametrize("msg_type", sorted(GOOD))
def test_round_trip(msg_type):
    payload = protocol.encode(msg_type, **GOOD[msg_type])
    out = protocol.decode(msg_type, payload)
    assert out is not None and out[VERSION_KEY] == SCHEMA_VERSION
    for k, v in GOOD[msg_type].items():
        assert out[k] == v


@pytest.mark.parametrize("msg_type", sorted(GOOD))
def test_json_schema_is_an_object_schema(msg_type):
    s = protocol.json_schema(msg_type)
    assert s["type"] == "object" and VERSION_KEY in s["required"]


def _bad_payloads(msg_type):
    good = protocol.encode(msg_type, **GOOD[msg_type])
    rng = np.random.default_rng(0)
    yield b""
    yield good[: len(good) // 2]                              # truncated
    yield bytes(rng.integers(0, 256, 200, dtype=np.uint8))    # random bytes
    yield msgpack.packb([1, 2, 3])                            # not a map
    yield msgpack.packb({**GOOD[msg_type], VERSION_KEY: 99})          # wrong version
    fields = {**GOOD[msg_type], VERSION_KEY: SCHEMA_VERSION}
    first = next(iter(GOOD[msg_type]))
    yield msgpack.packb({k: v for k, v in fields.items() if k != first})  # missing field
    yield msgpack.packb({**fields, first: [{"nested": "wrong type"}]})


@pytest.mark.parametrize("msg_type", sorted(GOOD))
def test_malformed_is_dropped_and_counted(msg_type):
    drops = DropCounter()
    bad = list(_bad_payloads(msg_type))
    for payload in bad:
        assert protocol.decode(msg_type, payload, drops) is None
    assert drops.dropped[msg_type] == len(bad)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 1e300])
def test_non_finite_and_out_of_range_numbers_are_rejected(value):
    fields = dict(GOOD["cmd"], v=value)
    payload = msgpack.packb({VERSION_KEY: SCHEMA_VERSION, **fields})
    drops = DropCounter()
    assert protocol.decode("cmd", payload, drops) is None
    assert drops.total() == 1


def test_state_with_hostile_id_is_rejected():
    for bad_id in ["agv/1", "*", "a" * 100, ""]:
        payload = msgpack.packb({VERSION_KEY: SCHEMA_VERSION, **dict(GOOD["state"], id=bad_id)})
        assert protocol.decode("state", payload) is None


def test_oversized_payload_is_rejected_before_unpacking():
    drops = DropCounter()
    assert protocol.decode("sense", b"\x00" * (protocol.MAX_PAYLOAD + 1), drops) is None
    assert drops.total() == 1


def test_encode_refuses_invalid_message():
    with pytest.raises(protocol.ProtocolError):
        protocol.encode("cmd", tick=1, v=math.nan, w=0.0)


def test_keys_are_built_and_parsed_in_one_place():
    k = Keys("fleetA")
    assert k.state("agv1") == "fleetA/fleet/agv1/state"
    assert k.agent_of(k.cmd("agv7")) == "agv7"
    assert k.agent_of(k.alive("world")) == "world"
    assert k.message_type(k.sense("agv1")) == "sense"
    assert k.message_type(k.truth) == "truth"
    assert k.message_type("other/sim/truth") is None


def test_a_latency_histogram_of_the_wrong_size_or_sign_is_dropped():
    drops = DropCounter()
    for hist in ([1, 2, 3], [-1] * latency.N_BINS, [0.5] * latency.N_BINS):
        payload = msgpack.packb({**GOOD["stats"], "latency_hist": hist,
                                 VERSION_KEY: SCHEMA_VERSION})
        assert protocol.decode("stats", payload, drops) is None
    assert drops.total() == 3


@pytest.mark.parametrize("msg_type, field, value", [
    ("config", "world", {"seed": 0, "robot": {"v_max": float("nan")}}),
    ("config", "agent", {"id": "agv1", "start": [0.0, float("inf"), 0.0]}),
    ("events", "detail", {"reason": "x", "t": [float("-inf")]}),
    ("faults", "groups", [["agv1"], [float("nan")]]),
])
def test_free_form_fields_reject_non_finite_numbers_anywhere(msg_type, field, value):
    drops = DropCounter()
    payload = msgpack.packb({**GOOD[msg_type], field: value, VERSION_KEY: SCHEMA_VERSION})
    assert protocol.decode(msg_type, payload, drops) is None
    assert drops.total() == 1


def test_free_form_fields_reject_absurd_nesting():
    deep = [0.0]
    for _ in range(100):
        deep = [deep]
    payload = msgpack.packb({**GOOD["events"], "detail": deep, VERSION_KEY: SCHEMA_VERSION})
    assert protocol.decode("events", payload, DropCounter()) is None


@pytest.mark.parametrize("bad", [
    {"agv1": [0.1, 5.0], "agv2": [0.1, float("nan")]},
    {"agv1": [0.1, 5.0], "agv2": [0.1]},
    {"agv1": [0.1, 5.0], "agv2": [0.1, -1.0]},
    {"agv1": [0.1, 5.0], "agv2": "x"},
    {"agv1": [0.1, 5.0], "agv2": [True, 1.0]},
])
def test_a_bad_link_row_is_named(bad):
    msg = {VERSION_KEY: SCHEMA_VERSION, "tick": 1, "t": 0.1, "enc": [0, 0], "hear": bad}
    with pytest.raises(protocol.ProtocolError, match=r"^sense: .* at `\$\.hear\[\.\.\.\]"):
        protocol.validate("sense", msg)
    assert protocol.decode("sense", msgpack.packb(msg)) is None


def test_validated_messages_are_fresh_lists_with_float_fields_as_floats():
    hear = {"agv1": (0.1, 5), "agv2": [0.0, 0.0]}
    sub = {"agv1": [(1.0, 2.0, 0.5), [1.1, 2.0, 0.5]]}
    sense = protocol.validate("sense", {VERSION_KEY: SCHEMA_VERSION, "tick": 1, "t": 0.1,
                                        "enc": [0, 0], "hear": hear, "near": ("agv1", "agv2")})
    assert sense["hear"] == {"agv1": [0.1, 5.0], "agv2": [0.0, 0.0]}
    assert type(sense["hear"]["agv1"][1]) is float
    assert sense["near"] == ["agv1", "agv2"] and sense["hear"]["agv2"] is not hear["agv2"]
    truth = protocol.validate("truth", {VERSION_KEY: SCHEMA_VERSION, "tick": 1, "t": 0.1,
                                        "agents": {"agv1": [1, 2, 0, 0, 0]}, "sub": sub})
    assert truth["sub"] == {"agv1": [[1.0, 2.0, 0.5], [1.1, 2.0, 0.5]]}
    with pytest.raises(protocol.ProtocolError, match=r"length >= 3 - at `\$\.sub"):
        protocol.validate("truth", {**truth, "sub": {"agv1": [[1.0, 2.0]]}})
    with pytest.raises(protocol.ProtocolError, match=r"at `\$\.near\[1\]`"):
        protocol.validate("sense", {**sense, "near": ["agv1", "x" * 1000]})
