"""docs/scenarios.md, written from the scenario loader and the parameter dataclasses: every
scenario key with its type, unit, default and paper symbol (units and symbols as the fields'
comments give them)."""
from __future__ import annotations

import dataclasses
import re
import typing

from agv_agent.planner.registry import DEFAULT_PLANNER, choices_text
from agv_agent.protocol import FAULT_KINDS
from agv_agent.robot import RobotParams
from agv_tools.field_comments import field_comments
from world_sim.scenario import (DEFAULT_KINDS, MAP_KINDS, RADIO_KINDS, SECTION_KINDS, SECTIONS,
                                TRACKER_KINDS, section_class)

_UNIT = re.compile(r"\s*\[([A-Za-z/^0-9 ,]{1,16})\]")
_EQ = re.compile(r"\beqs? ?\d+(?:\s*[-/]\s*\d+)?")
_GREEK = ("alpha", "beta", "gamma", "lambda", "sigma", "tau", "xi", "omega", "theta")
# a symbol opening the comment: `r in eq 2`, `D: ...`, `P, prediction steps`, `tau of ...`
_SYM = r"(?:[A-Za-z]|" + "|".join(_GREEK) + r")(?:_[A-Za-z0-9]+)?'?"
_LEAD = re.compile(r"^(?P<sym>" + _SYM + r")(?= in eq| of |: |, )")
_AFTER_EQ = re.compile(r"\beq \d+,? (?P<sym>[a-z]+_\d|(?:" + "|".join(_GREEK) + r"))\b")
# a unit from the key's name when the comment gives none
_NAME_UNITS = (("_deg", "deg"), ("_hz", "Hz"), ("_ms", "ms"), ("_s", "s"), ("_m", "m"))


def unit_of(comment: str) -> tuple[str, str]:
    """(unit, comment without it): the `[unit]` in the comment, when it has one (`[x, y]` is
    not one; a comment with a unit per item keeps them)."""
    found = [m for m in _UNIT.finditer(comment)
             if "," not in m.group(1) or m.group(1) == "m, rad"]
    if len(found) > 1:
        return "", comment
    for m in found:
        text = m.group(1)
        return text, (comment[:m.start()] + comment[m.end():]).strip()
    return "", comment


def paper_of(comment: str) -> str:
    """The paper's symbol and equation a comment names, e.g. `r (eq 2)`."""
    eqs = _EQ.findall(comment)
    sym = _LEAD.match(comment) or _AFTER_EQ.search(comment)
    parts = [f"`{sym['sym']}`"] if sym else []
    parts += [", ".join(dict.fromkeys(eqs))] if eqs else []
    return " ".join(parts[:1]) + (f" ({parts[1]})" if len(parts) == 2 else "") \
        if parts and sym else (parts[0] if parts else "")


def type_text(tp) -> str:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if tp in (int, float, bool, str):
        return {"int": "integer", "float": "number", "bool": "boolean", "str": "string"}[
            tp.__name__]
    if origin is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {type_text(args[0])}"
        return f"[{', '.join(type_text(a) for a in args)}]"
    if origin is dict:
        return f"table of {type_text(args[1])}"
    if origin is typing.Literal:
        return " \\| ".join(repr(a) for a in args)
    if type(None) in args:        # `float | None`: the value, or left out
        rest = [a for a in args if a is not type(None)]
        return f"{' or '.join(type_text(a) for a in rest)} (optional)"
    return str(tp).replace("typing.", "")


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        v = f.default
    elif f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
    else:
        return "(required)"
    return f"`{_value_text(v)}`"


def _value_text(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple):
        return "[" + ", ".join(_default_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{}" if not v else str(v)
    return _default_value(v)


def _default_value(v) -> str:
    return f'"{v}"' if isinstance(v, str) else f"{v:g}" if isinstance(v, float) else str(v)


def dataclass_table(cls, skip=()) -> list[str]:
    hints = typing.get_type_hints(cls)
    notes = field_comments(cls)
    lines = ["| key | type | unit | default | paper | meaning |", "|---|---|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        if f.name in skip:
            continue
        unit, text = unit_of(notes.get(f.name, ""))
        if not unit:
            unit = next((u for end, u in _NAME_UNITS if f.name.endswith(end)), "")
        text = text.replace("|", "\\|")
        lines.append(f"| `{f.name}` | {type_text(hints[f.name])} | {unit} | "
                     f"{_default(f)} | {paper_of(notes.get(f.name, ''))} | {text} |")
    return lines


_KIND_CHOICES = {"tracker": TRACKER_KINDS, "mapping": MAP_KINDS}

def md_table(header: tuple[str, ...], rows) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(r) + " |" for r in rows)]


_HEAD = ("key", "type", "unit", "default", "meaning")
FAULTS = (
    ("`kind`", "string", "", "required", "what fails (above)"),
    ("`at`", "number", "s", "`0`", "sim time it starts"),
    ("`duration`", "number", "s", "`1`", "how long it lasts"),
    ("`agents`", "list of ids", "", "`[]` (every AGV)",
     "blackout, delay, loss: the AGVs whose radio it hits; kill_agent: the AGVs to kill"),
    ("`probability`", "number", "", "`1`", "loss: the probability that a message is lost"),
    ("`delay_ms`", "number", "ms", "`0`", "delay: added to every message"),
    ("`groups`", "list of lists of ids", "", "`[]`",
     "partition: at least two groups that hear only each other"),
    ("`pairs`", "list of [sender, receiver]", "", "`[]`",
     "drop: the directed links that lose everything"),
    ("`restart`", "boolean", "", "`false`",
     "kill_agent: start the agent again when the fault ends"),
)


def structure_rows() -> tuple:
    radio = " \\| ".join(f'"{k}"' for k in RADIO_KINDS)
    return (
        ("`name`", "string", "", "the file's stem", "the scenario's name in results"),
        ("`description`", "string", "", '`""`', "one line for `agv-fleet scenarios`"),
        ("`duration_s`", "number", "s", "`120`",
         "the run ends when every AGV arrived, or at this sim time"),
        ("`seed`", "integer", "", "`0`",
         "every random choice of the run flows from it (`--seed` overrides)"),
        ("`world.bounds`", "[xmin, ymin, xmax, ymax]", "m", "required",
         "the floor; outside is solid"),
        ("`world.control_hz`", "number", "Hz", "`10`", "control (and sense) rate, 1-100"),
        ("`world.physics_hz`", "number", "Hz", "`50`",
         "physics rate, a whole multiple of `control_hz`"),
        ("`radio.comm_range`", "number", "m", "`6`",
         "`r_c`, the radio range (the paper assumes `r_c > 2 r_s`: a warning otherwise)"),
        ("`radio.model`", radio, "", '`"sim"`',
         "`sim`: the range-limited radio; `real`: no filter (`--radio`)"),
        ('`[[obstacles]]` `type = "cylinder"`', "`center` [x, y], `radius`, `height`", "m",
         "`height = 1`", "a pillar"),
        ('`[[obstacles]]` `type = "box"`',
         "`center` [x, y], `size` [length, width], `yaw`, `height`", "m, rad",
         "`yaw = 0`, `height = 1`", "a wall, rack or box"),
        ("`[[agents]]` `id`", "string", "", "required",
         "letters, digits, `-`, `_`; 1-64 characters"),
        ("`[[agents]]` `start`", "[x, y] or [x, y, yaw]", "m, rad", "required",
         "without a yaw the AGV faces its goal"),
        ("`[[agents]]` `goal`", "[x, y]", "m", "required", ""),
        ("`[[agents]]` `priority`", "integer", "", "`0`",
         "task priority: a larger number goes first"),
    )


def render() -> str:
    sections = ", ".join(f"`[{s}]`" for s in SECTIONS)
    out = [
        "# Scenario files",
        "",
        "<!-- Generated by `agv-fleet docs` from world_sim/scenario.py and the parameter "
        "dataclasses: edit the code, then rerun it. -->",
        "",
        "A scenario is a TOML file; the built-ins (`agv-fleet scenarios`) are addressed by "
        "name. Unknown keys and bad values are errors that name the file and the key path, "
        "exit code 2. Units and paper symbols below are those the code's comments give; "
        "equation numbers are the paper's.",
        "",
        "## Structure",
        "",
        *md_table(_HEAD, structure_rows()),
        "",
        f"An `[[agents]]` entry may also set any `[robot]` key and any {sections} key "
        "(as a table of its own, e.g. `[agents.planner]`), which then wins over the "
        "scenario-wide table for that AGV.",
        "",
        "## `[[faults]]`",
        "",
        "Scheduled in sim time; `agv-fleet inject` sends the same faults to a running fleet. "
        "Kinds: " + ", ".join(f"`{k}`" for k in FAULT_KINDS if k != "clear") + ".",
        "",
        *md_table(_HEAD, FAULTS),
        "",
        "## `[robot]`",
        "",
        "Every AGV's body, drive and limits (`RobotParams`).",
        "",
        *dataclass_table(RobotParams),
        "",
    ]
    for name in SECTIONS:
        cls = section_class(name)
        out += [f"## `[{name}]`", "", f"`{cls.__module__}.{cls.__name__}`.", ""]
        if name in SECTION_KINDS:
            choices = (choices_text() if name == "planner"
                       else ", ".join(f'"{k}"' for k in _KIND_CHOICES[name]))
            default = DEFAULT_PLANNER if name == "planner" else DEFAULT_KINDS[name]
            out += [f"`kind`: which implementation, one of {choices} (default `\"{default}\"`)"
                    + ("; see [planner-plugins.md](planner-plugins.md)." if name == "planner"
                       else "."), ""]
        out += [*dataclass_table(cls, skip=("kind",)), ""]
    return "\n".join(out)
