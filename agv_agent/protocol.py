"""The wire protocol: every key expression and every message schema, in one place (DESIGN §3).

Both the world and the agents import this module; no other module builds a key string by hand.
Payloads are msgpack maps that carry the schema version under "ver" (not "v", which is the
linear velocity of `cmd` and `state`, DESIGN §3). `decode` never raises on bad input: a payload that fails validation (not msgpack, wrong type, missing field, NaN/inf,
out-of-range, oversized) is dropped, counted in a `DropCounter`, and `None` is returned.
"""
from __future__ import annotations

import itertools
import math
from collections import Counter
from dataclasses import dataclass, field

import msgpack

from agv_agent import latency

SCHEMA_VERSION = 1
VERSION_KEY = "ver"
DEFAULT_NS = "agv"
NEAR_MARGIN = 2.0                      # m beyond r_c that `sense.near` covers
# How the world's config queryable refuses an id it does not know. Any other error reply (Zenoh
# answers "Timeout" when a busy world is slow to reply) is transient: the agent asks again.
CONFIG_REFUSAL = "config refused: "
MAX_PAYLOAD = 4 * 1024 * 1024          # bytes; a sense frame is ~10 kB, anything huge is hostile
_MAX_ID_LEN = 64
MODES = ("driving", "yielding", "retreating", "arrived", "stopped")
FAULT_KINDS = ("blackout", "drop", "loss", "delay", "partition", "kill_agent", "kill_world",
               "clear")


class ProtocolError(ValueError):
    """A message does not match its schema. Only raised by `validate`/`encode`."""


# --------------------------------------------------------------------------------------------
# Key expressions
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Keys:
    """Key expressions of one fleet namespace (`--ns`, default `agv`)."""

    ns: str = DEFAULT_NS

    def sense(self, agent: str) -> str:
        return f"{self.ns}/sim/{agent}/sense"

    def cmd(self, agent: str) -> str:
        return f"{self.ns}/sim/{agent}/cmd"

    def config(self, agent: str) -> str:
        return f"{self.ns}/sim/{agent}/config"

    def state(self, agent: str) -> str:
        return f"{self.ns}/fleet/{agent}/state"

    def plan(self, agent: str) -> str:
        return f"{self.ns}/fleet/{agent}/plan"

    def stats(self, agent: str) -> str:
        return f"{self.ns}/fleet/{agent}/stats"

    def alive(self, name: str) -> str:
        return f"{self.ns}/alive/{name}"

    @property
    def links(self) -> str:
        return f"{self.ns}/sim/links"

    @property
    def events(self) -> str:
        return f"{self.ns}/sim/events"

    @property
    def truth(self) -> str:
        return f"{self.ns}/sim/truth"

    @property
    def faults(self) -> str:
        return f"{self.ns}/sim/faults"

    # wildcards
    @property
    def all(self) -> str:
        return f"{self.ns}/**"

    @property
    def all_states(self) -> str:
        return f"{self.ns}/fleet/*/state"

    @property
    def all_stats(self) -> str:
        return f"{self.ns}/fleet/*/stats"

    @property
    def all_cmds(self) -> str:
        return f"{self.ns}/sim/*/cmd"

    @property
    def all_alive(self) -> str:
        return f"{self.ns}/alive/*"

    def agent_of(self, key: str) -> str | None:
        """The agent id in `{ns}/fleet/{id}/...`, `{ns}/sim/{id}/...` or `{ns}/alive/{id}`."""
        parts = str(key).split("/")
        if len(parts) >= 3 and parts[0] == self.ns:
            if parts[1] in ("fleet", "sim") and len(parts) == 4:
                return parts[2]
            if parts[1] == "alive" and len(parts) == 3:
                return parts[2]
        return None

    def message_type(self, key: str) -> str | None:
        """Which schema a key carries (for the recorder and the replay), or None."""
        parts = str(key).split("/")
        if not parts or parts[0] != self.ns:
            return None
        if len(parts) == 4 and parts[1] in ("sim", "fleet"):
            return parts[3] if parts[3] in SCHEMAS else None
        if len(parts) == 3 and parts[1] == "sim":
            return parts[2] if parts[2] in SCHEMAS else None
        return None


def valid_agent_id(agent: str) -> bool:
    """Ids become key-expression chunks: no separators, wildcards or control characters."""
    return (isinstance(agent, str) and 0 < len(agent) <= _MAX_ID_LEN
            and all(c.isalnum() or c in "-_" for c in agent))


# --------------------------------------------------------------------------------------------
# Schemas
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class F:
    """One field. kind: int | float | str | bool | bytes | floats | ints | table | strs | map |
    any. `n` fixes the length of floats/ints; `cols` makes floats a list of rows of that width;
    `values` is the schema of a map's values (keys are strings); lo/hi bound numbers."""

    kind: str
    required: bool = True
    lo: float | None = None
    hi: float | None = None
    n: int | None = None
    cols: int | None = None
    values: F | None = None
    choices: tuple | None = None
    max_len: int = 100_000


_BIG = 1e6            # metres, m/s: anything beyond this is not a warehouse
_TICK = F("int", lo=0, hi=2**62)
_TIME = F("float", lo=0.0, hi=1e9)
_ID = F("str", max_len=_MAX_ID_LEN)
_SPEED = F("float", lo=-100.0, hi=100.0)
_ID_ITEM = F("str", max_len=_MAX_ID_LEN)

SCHEMAS: dict[str, dict[str, F]] = {
    # world -> agent, every control period
    "sense": {
        "tick": _TICK, "t": _TIME,
        "enc": F("ints", n=2, lo=-2**62, hi=2**62),             # cumulative ticks left, right
        "depth": F("bytes", required=False, max_len=MAX_PAYLOAD),  # 16-bit PNG
        "intrinsics": F("map", required=False, values=F("float", lo=-_BIG, hi=_BIG)),
        "fix": F("floats", required=False, n=3, lo=-_BIG, hi=_BIG),
        # link row for this agent: sender id -> [loss probability, delay ms]
        "hear": F("map", values=F("floats", n=2, lo=0.0, hi=1e6), max_len=4096),
        "halted": F("bool", required=False),                    # collided / braked by the world
        # agents within r_c + a margin (radio permitting or not): whose states to subscribe to,
        # before they come into range; absent with --radio real (subscribe to everyone)
        "near": F("strs", required=False, max_len=4096),
    },
    # agent -> world
    "cmd": {"tick": _TICK, "v": _SPEED, "w": _SPEED},
    # agent -> agents
    "state": {
        "id": _ID, "tick": _TICK, "t": _TIME,
        "pose": F("floats", n=3, lo=-_BIG, hi=_BIG),
        "v": _SPEED, "w": _SPEED,
        "vd": F("floats", n=4, lo=-100.0, hi=100.0),
        "radius": F("float", lo=0.01, hi=10.0),
        "priority": F("int", lo=-2**31, hi=2**31),
        "mode": F("str", choices=MODES),
        "goal": F("floats", n=2, lo=-_BIG, hi=_BIG),
        "plan_ms": F("float", required=False, lo=0.0, hi=1e6),
        "stamp_ns": F("int", required=False, lo=0, hi=2**63),   # wall clock at publish
        # published before the run starts, to open routes to every peer; never planned with
        "hello": F("bool", required=False),
    },
    # agent -> viewers
    "plan": {
        "id": _ID, "tick": _TICK, "t": _TIME,
        "traj": F("floats", cols=3, lo=-_BIG, hi=_BIG),
        "mpc": F("floats", required=False, cols=3, lo=-_BIG, hi=_BIG),
        "samples": F("floats", required=False, cols=2, lo=-100.0, hi=100.0),
        "scores": F("map", required=False, values=F("floats", lo=-1e12, hi=1e12)),
        "rejected": F("map", required=False, values=F("int", lo=0, hi=2**31)),
    },
    # agent -> recorder / launcher: counters and timings
    "stats": {
        "id": _ID, "tick": _TICK, "t": _TIME,
        "counters": F("map", values=F("float", lo=-1e15, hi=1e15)),
        # counts of state latencies in agv_agent.latency's bins, so a fleet can pool them
        "latency_hist": F("ints", required=False, n=latency.N_BINS, lo=0, hi=2**62),
        "final": F("bool", required=False),
    },
    "links": {
        "tick": _TICK, "t": _TIME,
        # receiver id -> sender id -> [loss, delay ms]; absent means cannot hear
        "hear": F("map", values=F("map", values=F("floats", n=2, lo=0.0, hi=1e6))),
    },
    "events": {
        "tick": _TICK, "t": _TIME,
        "kind": F("str", max_len=64),
        "a": F("str", required=False, max_len=_MAX_ID_LEN),
        "b": F("str", required=False, max_len=_MAX_ID_LEN),
        "xy": F("floats", required=False, n=2, lo=-_BIG, hi=_BIG),
        "detail": F("any", required=False),
    },
    "truth": {
        "tick": _TICK, "t": _TIME,
        "agents": F("map", values=F("floats", n=5, lo=-_BIG, hi=_BIG)),   # x, y, th, v, w
        # positions at every physics substep of the last period, for exact separations
        "sub": F("map", required=False, values=F("floats", cols=3, lo=-_BIG, hi=_BIG)),
        "status": F("map", required=False, values=F("str", max_len=32)),
    },
    "faults": {
        "kind": F("str", choices=FAULT_KINDS),
        "agents": F("strs", required=False, max_len=4096),
        "at": F("float", required=False, lo=0.0, hi=1e9),
        "duration": F("float", required=False, lo=0.0, hi=1e9),
        "probability": F("float", required=False, lo=0.0, hi=1.0),
        "delay_ms": F("float", required=False, lo=0.0, hi=1e6),
        "groups": F("any", required=False),
        "pairs": F("any", required=False),
        "restart": F("bool", required=False),
    },
    "config": {"agent": F("map"), "world": F("map")},
}


def _numbers(values, integers: bool, spec: F, path: str) -> None:
    """Validate a flat list of numbers (hot: trajectories, truth, link tables). Every pass is a
    C-level builtin: a Python loop over the items cost a fleet agent ~10 % of its cycle."""
    if not values:
        return
    types = set(map(type, values))
    if not types <= (_INT_ONLY if integers else _NUMBER_TYPES):
        if integers and float in types:
            raise ProtocolError(f"{path}: expected integers")
        bad = next(iter(types - _NUMBER_TYPES))
        raise ProtocolError(f"{path}: expected numbers, got {bad.__name__}")
    # the sum is finite iff every item is (inf and nan propagate; an overflow needs items far
    # beyond any range in the schema)
    if not math.isfinite(sum(values)):
        raise ProtocolError(f"{path}: not finite")
    lo, hi = min(values), max(values)
    if (spec.lo is not None and lo < spec.lo) or (spec.hi is not None and hi > spec.hi):
        raise ProtocolError(f"{path}: values out of range [{spec.lo}, {spec.hi}]")


_NUMBER_TYPES = frozenset((int, float))
_INT_ONLY = frozenset((int,))
_STR_ONLY = frozenset((str,))
_ROW_TYPES = frozenset((list, tuple))


def _check(spec: F, value, path: str):
    k = spec.kind
    if k == "any":
        return _free_form(value, path)
    if k == "bool":
        if not isinstance(value, bool):
            raise ProtocolError(f"{path}: expected bool")
        return value
    if k in ("int", "float"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProtocolError(f"{path}: expected number")
        if k == "int" and not isinstance(value, int):
            raise ProtocolError(f"{path}: expected integer")
        if k == "float":
            value = float(value)
            if not math.isfinite(value):
                raise ProtocolError(f"{path}: not finite")
        if (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi):
            raise ProtocolError(f"{path}: {value} out of range [{spec.lo}, {spec.hi}]")
        return value
    if k == "str":
        if not isinstance(value, str) or len(value) > spec.max_len:
            raise ProtocolError(f"{path}: expected string of at most {spec.max_len} chars")
        if spec.choices is not None and value not in spec.choices:
            raise ProtocolError(f"{path}: {value!r} not one of {spec.choices}")
        return value
    if k == "bytes":
        if not isinstance(value, (bytes, bytearray)) or len(value) > spec.max_len:
            raise ProtocolError(f"{path}: expected bytes")
        return bytes(value)
    if k in ("floats", "ints", "strs"):
        if not isinstance(value, (list, tuple)) or len(value) > spec.max_len:
            raise ProtocolError(f"{path}: expected list")
        if spec.n is not None and len(value) != spec.n:
            raise ProtocolError(f"{path}: expected {spec.n} items, got {len(value)}")
        if k == "strs":
            if set(map(type, value)) <= _STR_ONLY \
                    and max(map(len, value), default=0) <= _ID_ITEM.max_len:
                return list(value)
            return [_check(_ID_ITEM, x, f"{path}[{i}]") for i, x in enumerate(value)]
        if spec.cols is not None:
            if not set(map(type, value)) <= _ROW_TYPES or set(map(len, value)) - {spec.cols}:
                raise ProtocolError(f"{path}: expected rows of {spec.cols} numbers")
            _numbers(list(itertools.chain.from_iterable(value)), k == "ints", spec, path)
            return [list(r) for r in value]
        _numbers(value, k == "ints", spec, path)
        return list(value)
    if k == "map":
        if not isinstance(value, dict) or len(value) > spec.max_len:
            raise ProtocolError(f"{path}: expected map")
        if spec.values is not None and spec.values.kind in ("floats", "ints"):
            out = _number_map(spec.values, value, path)
            if out is not None:
                return out
        out = {}
        for key, val in value.items():
            if not isinstance(key, str) or len(key) > _MAX_ID_LEN:
                raise ProtocolError(f"{path}: bad key")
            out[key] = _check(spec.values, val, f"{path}.{key}") if spec.values \
                else _free_form(val, f"{path}.{key}")
        return out
    raise ProtocolError(f"{path}: unknown schema kind {k}")  # pragma: no cover - schema bug


def _number_map(vs: F, value: dict, path: str) -> dict | None:
    """A map of number lists checked in one pass over all its numbers (hot: every sense's link
    row, the link table's rows, the truth's substeps; item by item they cost the world 16 %
    of its CPU). None when anything is off: the item-by-item pass then names what."""
    if not set(map(type, value)) <= _STR_ONLY or max(map(len, value), default=0) > _MAX_ID_LEN:
        return None
    rows = list(value.values())
    if not set(map(type, rows)) <= _ROW_TYPES:
        return None
    lens = set(map(len, rows))
    if max(lens, default=0) > vs.max_len or (vs.n is not None and lens - {vs.n}):
        return None
    flat = list(itertools.chain.from_iterable(rows))
    if vs.cols is not None:
        if not set(map(type, flat)) <= _ROW_TYPES or set(map(len, flat)) - {vs.cols}:
            return None
        flat = list(itertools.chain.from_iterable(flat))
    try:
        _numbers(flat, vs.kind == "ints", vs, path)
    except ProtocolError:
        return None
    if vs.cols is not None:
        return {key: [list(r) for r in val] for key, val in value.items()}
    return {key: list(val) for key, val in value.items()}


_MAX_DEPTH = 16     # nesting of a free-form field (config sections, event details)


def _free_form(value, path: str, depth: int = 0):
    """A field without a schema (the config's sections, an event's detail) may hold any
    msgpack tree, but no NaN or infinity anywhere and no deeper than _MAX_DEPTH: every
    number in it ends up in someone's arithmetic."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ProtocolError(f"{path}: not finite")
    elif isinstance(value, (list, tuple, dict)):
        if depth >= _MAX_DEPTH:
            raise ProtocolError(f"{path}: nested deeper than {_MAX_DEPTH}")
        items = value.values() if isinstance(value, dict) else value
        for i, v in enumerate(items):
            if isinstance(v, (float, list, tuple, dict)):
                _free_form(v, f"{path}[{i}]", depth + 1)
    return value


def validate(msg_type: str, obj) -> dict:
    """Check `obj` against the schema of `msg_type`; return the cleaned copy or raise."""
    schema = SCHEMAS[msg_type]
    if not isinstance(obj, dict):
        raise ProtocolError(f"{msg_type}: payload is not a map")
    if obj.get(VERSION_KEY) != SCHEMA_VERSION:
        raise ProtocolError(f"{msg_type}: schema version {obj.get(VERSION_KEY)!r}, "
                            f"expected {SCHEMA_VERSION}")
    out = {VERSION_KEY: SCHEMA_VERSION}
    for name, spec in schema.items():
        if name not in obj or obj[name] is None:
            if spec.required:
                raise ProtocolError(f"{msg_type}.{name}: missing")
            continue
        out[name] = _check(spec, obj[name], f"{msg_type}.{name}")
    if "id" in schema and not valid_agent_id(out["id"]):
        raise ProtocolError(f"{msg_type}.id: not a valid agent id")
    return out


def encode(msg_type: str, **fields) -> bytes:
    """Build, validate and pack a message. Raises ProtocolError: a bug in the sender."""
    msg = validate(msg_type, {VERSION_KEY: SCHEMA_VERSION, **fields})
    return msgpack.packb(msg, use_bin_type=True)


def unpack(payload: bytes):
    """msgpack -> Python, with limits so a hostile payload cannot exhaust memory."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError("payload too large")
    return msgpack.unpackb(payload, raw=False, strict_map_key=True, use_list=True,
                           max_bin_len=MAX_PAYLOAD, max_str_len=MAX_PAYLOAD,
                           max_array_len=200_000, max_map_len=100_000, max_ext_len=0)


@dataclass
class DropCounter:
    """Counts dropped messages per key type and reason; shared by one process's handlers."""

    dropped: Counter = field(default_factory=Counter)
    last_error: str = ""

    def total(self) -> int:
        return sum(self.dropped.values())


def decode(msg_type: str, payload: bytes, drops: DropCounter | None = None) -> dict | None:
    """Unpack and validate; on any failure count it in `drops` and return None. Never raises."""
    try:
        return validate(msg_type, unpack(bytes(payload)))
    except Exception as exc:  # noqa: BLE001 - hostile input may raise anything inside msgpack
        if drops is not None:
            drops.dropped[msg_type] += 1
            drops.last_error = f"{type(exc).__name__}: {exc}"[:200]
        return None


def encode_join(versions: dict) -> bytes:
    """The payload of an agent's config query: its protocol and Zenoh versions. Not versioned
    like the messages (no "ver"): a world of any protocol must be able to read it."""
    return msgpack.packb({"protocol": int(versions["protocol"]), "zenoh": str(versions["zenoh"])},
                         use_bin_type=True)


def decode_join(payload: bytes, drops: DropCounter | None = None) -> tuple[int, str] | None:
    """(protocol, zenoh) of a config query's payload, or None (counted) if it is not one."""
    try:
        obj = unpack(bytes(payload))
        proto, zen = obj["protocol"], obj["zenoh"]
        if isinstance(proto, bool) or not isinstance(proto, int) or not 0 <= proto < 2**31 \
                or not isinstance(zen, str) or not 0 < len(zen) <= 64 or not zen.isprintable():
            raise ProtocolError("join: bad protocol or zenoh version")
        return proto, zen
    except Exception as exc:  # noqa: BLE001 - hostile input may raise anything inside msgpack
        if drops is not None:
            drops.dropped["join"] += 1
            drops.last_error = f"{type(exc).__name__}: {exc}"[:200]
        return None


def schema_version_of(payload: bytes) -> int | None:
    """The "ver" a message claims, whatever its schema: what a reader that cannot decode it
    says about it."""
    try:
        ver = unpack(bytes(payload)).get(VERSION_KEY)
    except Exception:  # noqa: BLE001 - any garbage: no version
        return None
    return ver if isinstance(ver, int) and not isinstance(ver, bool) else None


def json_schema(msg_type: str) -> dict:
    """A JSON Schema of a message type (the MCAP recorder registers one per channel)."""

    def conv(spec: F) -> dict:
        k = spec.kind
        num = {}
        if spec.lo is not None:
            num["minimum"] = spec.lo
        if spec.hi is not None:
            num["maximum"] = spec.hi
        if k == "any":
            return {}
        if k == "bool":
            return {"type": "boolean"}
        if k == "int":
            return {"type": "integer", **num}
        if k == "float":
            return {"type": "number", **num}
        if k == "str":
            s = {"type": "string", "maxLength": spec.max_len}
            if spec.choices:
                s["enum"] = list(spec.choices)
            return s
        if k == "bytes":
            return {"type": "string", "contentEncoding": "base64"}
        if k in ("floats", "ints", "strs"):
            item = {"floats": {"type": "number", **num}, "ints": {"type": "integer", **num},
                    "strs": {"type": "string"}}[k]
            if spec.cols is not None:
                item = {"type": "array", "items": {"type": "number", **num},
                        "minItems": spec.cols, "maxItems": spec.cols}
            arr = {"type": "array", "items": item}
            if spec.n is not None:
                arr.update(minItems=spec.n, maxItems=spec.n)
            return arr
        if k == "map":
            return {"type": "object",
                    "additionalProperties": conv(spec.values) if spec.values else {}}
        raise ValueError(k)  # pragma: no cover

    schema = SCHEMAS[msg_type]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": f"agv.{msg_type}.v{SCHEMA_VERSION}",
        "type": "object",
        "properties": {VERSION_KEY: {"const": SCHEMA_VERSION},
                       **{name: conv(spec) for name, spec in schema.items()}},
        "required": [VERSION_KEY] + [n for n, s in schema.items() if s.required],
    }
