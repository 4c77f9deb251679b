"""docs/protocol.md, written from agv_agent/protocol.py: every key expression and every message
schema (types and bounds from the msgspec schemas, meanings from the fields' comments)."""
from __future__ import annotations

import inspect

import msgspec

from agv_agent import protocol
from agv_agent.protocol import SCHEMAS, Keys
from agv_tools.field_comments import field_comments

# Keys method or property -> (publisher -> subscribers, what it carries). Who talks to whom is
# not in the code's types, so it is said here; a key without an entry fails the generation.
KEY_ROLES = {
    "sense": ("world → agent", "`sense`: one control period's sensor data"),
    "cmd": ("agent → world", "`cmd`: the wheel command for that tick"),
    "config": ("queryable on the world", "`config`: an agent's start, goal and parameters "
                                         "(the query's payload is the join below)"),
    "state": ("agent → agents, recorder", "`state`: pose, velocity, V_d, priority, mode"),
    "plan": ("agent → viewers", "`plan`: chosen trajectory, MPC prediction, scores on request"),
    "stats": ("agent → launcher, recorder", "`stats`: counters and timings, once a second"),
    "map": ("agent → viewers", "`map`: the AGV's 2D map, only while someone subscribes"),
    "alive": ("every process", "liveliness token (no payload): presence"),
    "links": ("world → agents, recorder", "`links`: who can hear whom now"),
    "events": ("world → all", "`events`: collisions, arrivals, faults, run start and end"),
    "truth": ("world → recorder, viewers", "`truth`: true poses (agents never use it)"),
    "faults": ("operator → world", "`faults`: fault injection"),
}
# the fields most messages share, said once
COMMON = {"ver": "schema version", "tick": "the world's control tick",
          "t": "sim time [s]", "id": "the sending agent"}
WILDCARDS = ("all", "all_states", "all_stats", "all_cmds", "all_alive")


def _key_names() -> list[str]:
    """Every key of `Keys`, in the order of KEY_ROLES (a new one last)."""
    names = [n for n, _ in inspect.getmembers(Keys)
             if not n.startswith("_") and n not in ("ns", "agent_of", "message_type")]
    order = [*KEY_ROLES, *WILDCARDS]
    return sorted(names, key=lambda n: order.index(n) if n in order else len(order))


def key_template(name: str) -> str:
    """`Keys.name` with `{ns}` and `{id}` in place of a namespace and an id."""
    member = getattr(Keys("{ns}"), name)
    return member("{id}") if callable(member) else member


def _bounds(s: dict) -> str:
    lo, hi = s.get("minimum"), s.get("maximum")
    if lo is None and hi is None:
        return ""
    return f" in [{_n(lo)}, {_n(hi)}]"


def _n(x) -> str:
    if x is None:
        return "…"
    if isinstance(x, float) and x.is_integer():
        x = int(x)
    if isinstance(x, int) and abs(x) >= 1e5 and str(abs(x)).rstrip("0") == "1":
        return f"{'-' if x < 0 else ''}1e{len(str(abs(x))) - 1}"
    if isinstance(x, int) and abs(x) >= 2**31:
        sign = "-" if x < 0 else ""
        p = abs(x).bit_length() - 1
        return f"{sign}2^{p}" if abs(x) == 2**p else f"{sign}2^{p + 1}-1"
    return f"{x:g}" if isinstance(x, float) else str(x)


def type_text(s: dict) -> str:
    """A JSON Schema (as msgspec writes it) in a few words."""
    if not s:
        return "any (plain values, lists, string-keyed maps; no NaN)"
    if "enum" in s:
        return " \\| ".join(f"`{v!r}`" if isinstance(v, str) else f"`{v}`" for v in s["enum"])
    t = s.get("type")
    if t == "integer":
        return "int" + _bounds(s)
    if t == "number":
        return "float" + _bounds(s)
    if t == "boolean":
        return "bool"
    if t == "string":
        if s.get("contentEncoding") == "base64":
            n = int(s["maxLength"]) * 3 // 4          # the schema bounds the base64 text
            return f"bytes (≤ {n >> 20} MiB)" if n >= 1 << 20 else f"bytes (≤ {n} B)"
        return f"str (≤ {s['maxLength']})" if "maxLength" in s else "str"
    if t == "array":
        n_lo, n_hi = s.get("minItems"), s.get("maxItems")
        n = f"{n_lo}" if n_lo is not None and n_lo == n_hi else f"≤ {n_hi}"
        return f"list of {n} × {type_text(s['items'])}"
    if t == "object":
        return f"map str → {type_text(s.get('additionalProperties', {}))}"
    return str(s)


def schema_table(msg_type: str) -> list[str]:
    cls = SCHEMAS[msg_type]
    schema = msgspec.json.schema(cls)
    body = schema["$defs"][schema["$ref"].rsplit("/", 1)[1]]
    required = set(body.get("required", ()))
    notes = field_comments(cls)
    lines = ["| field | type | required | meaning |", "|---|---|---|---|"]
    for name in cls.__annotations__:           # wire order
        meaning = notes.get(name) or COMMON.get(name, "")
        lines.append(f"| `{name}` | {type_text(body['properties'][name])} | "
                     f"{'yes' if name in required else 'no'} | {meaning} |")
    return lines


def render() -> str:
    names = _key_names()
    missing = [n for n in names if n not in KEY_ROLES and n not in WILDCARDS]
    if missing:
        raise ValueError(f"agv_tools/protocol_doc.py: KEY_ROLES has no entry for Keys."
                         f"{missing[0]}: say who publishes it and what it carries")
    out = [
        "# Wire protocol",
        "",
        "<!-- Generated by `agv-fleet docs` from agv_agent/protocol.py: edit the code, then "
        "rerun it. -->",
        "",
        "Every process talks over Zenoh. Payloads are msgpack maps carrying the schema version "
        f"under `\"{protocol.VERSION_KEY}\"` (now {protocol.SCHEMA_VERSION}). A payload that "
        "fails its schema (not msgpack, a wrong type, a missing field, NaN or infinity, out of "
        f"range, larger than {protocol.MAX_PAYLOAD // (1024 * 1024)} MiB) is dropped and "
        "counted, never raised. The key prefix `{ns}` is the fleet namespace (`--ns`, default "
        f"`{protocol.DEFAULT_NS}`); `{{id}}` is an agent id (letters, digits, `-`, `_`; "
        "at most 64 characters). How the processes use these keys: "
        "[architecture.md](architecture.md#keys-and-messages).",
        "",
        "## Keys",
        "",
        "| key | from → to | carries |",
        "|---|---|---|",
    ]
    for n in names:
        if n in KEY_ROLES:
            who, what = KEY_ROLES[n]
            out.append(f"| `{key_template(n)}` | {who} | {what} |")
    out += ["", "Subscriptions use the wildcards "
            + ", ".join(f"`{key_template(n)}`" for n in WILDCARDS if n in names) + ".", ""]
    out += ["## Messages", "",
            "Fields are listed in wire order. An optional field is absent when not set (a nil "
            "is dropped like any bad value); readers ignore fields they do not know, so a new "
            "optional field is compatible, anything else is a new `SCHEMA_VERSION`.", ""]
    for msg_type, cls in SCHEMAS.items():
        doc = " ".join((cls.__doc__ or "").split()) if cls.__doc__ != dict.__doc__ else ""
        out += [f"### `{msg_type}`", ""]
        if doc:
            out += [doc, ""]
        out += [*schema_table(msg_type), ""]
    out += [
        "### The join (payload of a `config` query)",
        "",
        "Not versioned like the messages, so that a world of any protocol can read it: "
        "`{\"protocol\": int, \"zenoh\": str}`, the agent's wire protocol and Zenoh version. "
        f"A world that refuses an id replies with an error starting `{protocol.CONFIG_REFUSAL}`.",
        "",
        "## Enumerations",
        "",
        "- `state.mode`: " + ", ".join(f"`{m}`" for m in protocol.MODES),
        "- `faults.kind`: " + ", ".join(f"`{k}`" for k in protocol.FAULT_KINDS),
        "",
    ]
    return "\n".join(out)
