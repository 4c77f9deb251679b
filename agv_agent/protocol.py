"""The wire protocol: every key expression and every message schema, in one place
(docs/architecture.md#keys-and-messages).

Both the world and the agents import this module; no other module builds a key string by hand.
Payloads are msgpack maps that carry the schema version under "ver" (not "v", which is the
linear velocity of `cmd` and `state`). The schemas are msgspec types with bounds.
`decode` never raises on bad input: a payload that fails validation (not msgpack, wrong type,
missing field, NaN/inf, out-of-range, oversized) is dropped, counted in a `DropCounter`, and
`None` is returned.
"""
from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Annotated, Any, Literal, NotRequired, TypedDict

import msgspec
from msgspec import Meta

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

    def map(self, agent: str) -> str:
        return f"{self.ns}/fleet/{agent}/map"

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
# One TypedDict per message type: msgspec decodes a payload into a plain dict and checks every
# bound in the same C pass (a hand-written Python pass cost an agent ~10 % of its cycle and the
# world 16 % of its CPU). Field order is the wire order of the keys. Optional fields are
# NotRequired: absent on the wire when not set, and a nil there is dropped like any bad value.
_BIG = 1e6            # metres, m/s: anything beyond this is not a warehouse
_MAX_ITEMS = 100_000  # items of any list, map or string without a tighter bound
_Key = Annotated[str, Meta(max_length=_MAX_ID_LEN)]


def _num(kind: type, lo: float | None = None, hi: float | None = None):
    return Annotated[kind, Meta(ge=lo, le=hi)]


def _list(item, n: int | None = None, max_len: int = _MAX_ITEMS):
    return Annotated[list[item], Meta(min_length=n, max_length=n if n is not None else max_len)]


def _map(value, max_len: int = _MAX_ITEMS):
    return Annotated[dict[_Key, value], Meta(max_length=max_len)]


_Id = Annotated[str, Meta(max_length=_MAX_ID_LEN)]
_Tick = _num(int, 0, 2**62)
_Time = _num(float, 0.0, 1e9)
_Speed = _num(float, -100.0, 100.0)
_Coord = _num(float, -_BIG, _BIG)
_LinkRow = _list(_num(float, 0.0, 1e6), n=2)       # [loss probability, delay ms]
_Rows3 = _list(_list(_Coord, n=3))                 # (x, y, theta) rows
_Ver = Literal[1]                                   # SCHEMA_VERSION, as a type
_Free = Any                                         # any msgpack tree; checked by _free_form


class Sense(TypedDict):
    """world -> agent, every control period."""

    ver: _Ver
    tick: _Tick
    t: _Time
    enc: _list(_num(int, -2**62, 2**62), n=2)             # cumulative ticks left, right
    depth: NotRequired[Annotated[bytes, Meta(max_length=MAX_PAYLOAD)]]   # 16-bit PNG
    intrinsics: NotRequired[_map(_Coord)]  # pinhole fx, fy, cx, cy, size, range, mounting
    fix: NotRequired[_list(_Coord, n=3)]                # localisation fix x, y, theta, when due
    hear: _map(_LinkRow, max_len=4096)    # link row for this agent: sender id -> [loss, delay]
    halted: NotRequired[bool]                               # collided / braked by the world
    # agents within r_c + a margin (radio permitting or not): whose states to subscribe to,
    # before they come into range; absent with --radio real (subscribe to everyone)
    near: NotRequired[_list(_Id, max_len=4096)]


class Cmd(TypedDict):
    """agent -> world."""

    ver: _Ver
    tick: _Tick
    v: _Speed                                           # linear velocity [m/s]
    w: _Speed  # angular velocity, positive turns left [rad/s]


class State(TypedDict):
    """agent -> agents."""

    ver: _Ver
    id: _Id
    tick: _Tick
    t: _Time
    pose: _list(_Coord, n=3)                            # x, y, theta [m, rad], from odometry
    v: _Speed                                           # linear velocity [m/s]
    w: _Speed                                           # angular velocity [rad/s]
    vd: _list(_Speed, n=4)                              # V_d: v_lo, v_hi, w_lo, w_hi reachable next
    radius: _num(float, 0.01, 10.0)                     # footprint disc [m]
    priority: _num(int, -2**31, 2**31)                  # task priority: larger goes first
    mode: Literal[MODES]                                # what the AGV is doing
    goal: _list(_Coord, n=2)                            # x, y [m]
    plan_ms: NotRequired[_num(float, 0.0, 1e6)]         # time of the last plan [ms]
    # making room for a higher AGV, this one acts with that AGV's precedence (priority
    # inheritance): those in its way make room for it in turn
    acts_for: NotRequired[_Id]
    acts_priority: NotRequired[_num(int, -2**31, 2**31)]  # that precedence
    stamp_ns: NotRequired[_num(int, 0, 2**63 - 1)]              # wall clock at publish
    # published before the run starts, to open routes to every peer; never planned with
    hello: NotRequired[bool]


class Plan(TypedDict):
    """agent -> viewers."""

    ver: _Ver
    id: _Id
    tick: _Tick
    t: _Time
    traj: _Rows3                                        # the chosen DWA trajectory
    mpc: NotRequired[_Rows3]                            # the MPC's predicted poses
    samples: NotRequired[_list(_list(_Speed, n=2))]     # every (v, w) sample
    scores: NotRequired[_map(_list(_num(float, -1e12, 1e12)))]  # critic -> scores
    rejected: NotRequired[_map(_num(int, 0, 2**31))]    # reason -> samples cut


class Map(TypedDict):
    """agent -> viewers: the 2D map, at a low rate and only while someone subscribes.
    `cells` is a PNG of uint8 (height, width), row 0 at origin y, column 0 at origin x:
    0 free, 100 occupied, 255 unknown (nav_msgs/OccupancyGrid's values as uint8)."""

    ver: _Ver
    id: _Id
    tick: _Tick
    t: _Time
    resolution: _num(float, 1e-4, 100.0)                # cell size [m]
    origin: _list(_Coord, n=2)              # world x, y of cell (0, 0)'s corner
    width: _num(int, 1, 1 << 15)                        # cells
    height: _num(int, 1, 1 << 15)                       # cells
    cells: Annotated[bytes, Meta(max_length=MAX_PAYLOAD)]  # PNG of uint8 (height, width)


class Stats(TypedDict):
    """agent -> recorder / launcher: counters and timings."""

    ver: _Ver
    id: _Id
    tick: _Tick
    t: _Time
    counters: _map(_num(float, -1e15, 1e15))            # name -> value (times in ms)
    # counts of state latencies in agv_agent.latency's bins, so a fleet can pool them
    latency_hist: NotRequired[_list(_num(int, 0, 2**62), n=latency.N_BINS)]
    final: NotRequired[bool]                            # the last report, sent at exit


class Links(TypedDict):
    ver: _Ver
    tick: _Tick
    t: _Time
    # receiver id -> sender id -> [loss, delay ms]; absent means cannot hear
    hear: _map(_map(_LinkRow))


class Events(TypedDict):
    ver: _Ver
    tick: _Tick
    t: _Time
    kind: Annotated[str, Meta(max_length=64)]           # collision, arrived, run_end, ...
    a: NotRequired[_Id]                                 # the agent it is about
    b: NotRequired[_Id]                                 # the other: an agent, "obstacle" or "wall"
    xy: NotRequired[_list(_Coord, n=2)]                 # where [m]
    detail: NotRequired[_Free]                          # kind-specific details


class Truth(TypedDict):
    ver: _Ver
    tick: _Tick
    t: _Time
    agents: _map(_list(_Coord, n=5))                         # x, y, th, v, w
    # positions at every physics substep of the last period, for exact separations
    sub: NotRequired[_map(_Rows3)]
    status: NotRequired[_map(Annotated[str, Meta(max_length=32)])]  # agent -> driving, arrived, ...


class Faults(TypedDict):
    ver: _Ver
    kind: Literal[FAULT_KINDS]                          # clear ends every active fault
    agents: NotRequired[_list(_Id, max_len=4096)]       # the agents it applies to
    at: NotRequired[_num(float, 0.0, 1e9)]              # sim time to start [s]; absent: now
    duration: NotRequired[_num(float, 0.0, 1e9)]        # [s]
    probability: NotRequired[_num(float, 0.0, 1.0)]     # loss probability
    delay_ms: NotRequired[_num(float, 0.0, 1e6)]        # added delay [ms]
    groups: NotRequired[_Free]                          # partition: groups hearing only each other
    pairs: NotRequired[_Free]                           # drop: [sender, receiver] pairs
    restart: NotRequired[bool]                          # kill_agent: restart when it ends


class Config(TypedDict):
    """The world's reply to an agent's config query."""

    ver: _Ver
    agent: _map(_Free)                                  # id, start, goal, priority, robot, sections
    world: _map(_Free)                                  # scenario, seed, bounds, radio, obstacles


SCHEMAS: dict[str, type] = {
    "sense": Sense, "cmd": Cmd, "state": State, "plan": Plan, "map": Map, "stats": Stats,
    "links": Links,
    "events": Events, "truth": Truth, "faults": Faults, "config": Config,
}
# the fields whose values may be any tree: _free_form checks them after the typed pass
_FREE_FIELDS = {"events": ("detail",), "faults": ("groups", "pairs"),
                "config": ("agent", "world")}
_DECODERS = {name: msgspec.msgpack.Decoder(t) for name, t in SCHEMAS.items()}
_FIELDS = {name: tuple(t.__annotations__) for name, t in SCHEMAS.items()}
_ENCODER = msgspec.msgpack.Encoder()
_ANY = msgspec.msgpack.Decoder()
_MAX_DEPTH = 16     # nesting of a free-form field (config sections, event details)
_FREE_TYPES = (str, int, float, bool, bytes, type(None))


def _free_form(value, path: str, depth: int = 0, finite: bool = True,
               max_depth: int = _MAX_DEPTH) -> None:
    """A free-form field may hold any msgpack tree of plain values, string-keyed maps and
    lists, but no NaN or infinity anywhere (every number in it ends up in someone's
    arithmetic), no extension types, and no deeper than _MAX_DEPTH."""
    if isinstance(value, float):
        if finite and not math.isfinite(value):
            raise ProtocolError(f"{path}: not finite")
    elif isinstance(value, (list, dict)):
        if depth >= max_depth:
            raise ProtocolError(f"{path}: nested deeper than {max_depth}")
        if isinstance(value, dict):
            if not all(type(k) is str for k in value):
                raise ProtocolError(f"{path}: a map key is not a string")
            items = value.values()
        else:
            items = value
        for i, v in enumerate(items):
            _free_form(v, f"{path}[{i}]", depth + 1, finite, max_depth)
    elif not isinstance(value, _FREE_TYPES):
        raise ProtocolError(f"{path}: {type(value).__name__} is not a plain value")


def _checked(msg_type: str, msg: dict) -> dict:
    """What the typed pass cannot say: free-form trees, and ids fit for key expressions."""
    for name in _FREE_FIELDS.get(msg_type, ()):
        if name in msg:
            _free_form(msg[name], f"{msg_type}.{name}")
    if "id" in msg and not valid_agent_id(msg["id"]):
        raise ProtocolError(f"{msg_type}.id: not a valid agent id")
    return msg


def validate(msg_type: str, obj) -> dict:
    """Check the Python message `obj` against the schema of `msg_type`; return the cleaned
    copy (numbers of float fields as floats, lists as lists) or raise ProtocolError."""
    try:
        return _checked(msg_type, msgspec.convert(obj, SCHEMAS[msg_type]))
    except msgspec.ValidationError as exc:
        raise ProtocolError(f"{msg_type}: {exc}") from None


def encode(msg_type: str, **fields) -> bytes:
    """Pack a message, keys in schema order, fields that are None left out; the bytes are then
    decoded with the schema, so a message that would be dropped is never sent. Raises
    ProtocolError: a bug in the sender."""
    msg = {VERSION_KEY: SCHEMA_VERSION}
    for name in _FIELDS[msg_type][1:]:
        value = fields.get(name)
        if value is not None:
            msg[name] = value
    try:
        payload = _ENCODER.encode(msg)
        _checked(msg_type, _DECODERS[msg_type].decode(payload))
    except (msgspec.ValidationError, msgspec.EncodeError, TypeError, OverflowError) as exc:
        raise ProtocolError(f"{msg_type}: {exc}") from None
    return payload


def unpack(payload: bytes):
    """msgpack -> Python without a schema (a reader that does not know the type): plain values,
    lists and string-keyed maps only, as JSON could hold them (NaN aside). Raises on anything
    else."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError("payload too large")
    obj = _ANY.decode(payload)
    _free_form(obj, "payload", finite=False, max_depth=64)
    return obj


class _Stamped(TypedDict, total=False):
    t: float


_STAMP = msgspec.msgpack.Decoder(_Stamped)


def sim_time(payload: bytes) -> float | None:
    """The sim time `t` a payload of any type claims, without decoding the rest of it; None
    when it is not a map with a number under `t`. Never raises."""
    try:
        return _STAMP.decode(payload).get("t")
    except Exception:  # noqa: BLE001 - hostile input may raise anything
        return None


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
        if len(payload) > MAX_PAYLOAD:
            raise ProtocolError("payload too large")
        return _checked(msg_type, _DECODERS[msg_type].decode(payload))
    except Exception as exc:  # noqa: BLE001 - hostile input may raise anything
        if drops is not None:
            drops.dropped[msg_type] += 1
            drops.last_error = f"{type(exc).__name__}: {exc}"[:200]
        return None


def encode_join(versions: dict) -> bytes:
    """The payload of an agent's config query: its protocol and Zenoh versions. Not versioned
    like the messages (no "ver"): a world of any protocol must be able to read it."""
    return _ENCODER.encode({"protocol": int(versions["protocol"]),
                            "zenoh": str(versions["zenoh"])})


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
    """A JSON Schema of a message type, from its msgspec type (the MCAP recorder registers one
    per channel)."""
    schema = msgspec.json.schema(SCHEMAS[msg_type])
    body = schema["$defs"][schema["$ref"].rsplit("/", 1)[1]]
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": f"agv.{msg_type}.v{SCHEMA_VERSION}",
            **{k: v for k, v in body.items() if k != "title"},
            **({"$defs": schema["$defs"]} if len(schema["$defs"]) > 1 else {})}
