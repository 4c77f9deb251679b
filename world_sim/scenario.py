"""Scenario files: TOML in, a validated `Scenario` out, or one clear error line
(docs/architecture.md#scenarios).

Every error names the file and the key path, e.g.
    paper.toml: agents[1].start: inside obstacle obstacles[3] (gap -0.12 m)
Built-in scenarios live beside this module in `scenarios/*.toml` and are addressed by name.
"""
from __future__ import annotations

import dataclasses
import importlib
import math
import sys
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from agv_agent.kinds import DEFAULT_KINDS, MAP_KINDS, TRACKER_KINDS
from agv_agent.obstacles import Bounds, Box, Cylinder, obstacle_table
from agv_agent.params import ParamError, from_table, to_table
from agv_agent.planner.registry import PlannerConfigError, check_planner, check_robot
from agv_agent.protocol import FAULT_KINDS, valid_agent_id
from agv_agent.robot import RobotParams

RADIO_KINDS = ("sim", "real")

# section -> (module, class) of the parameter dataclass whose fields are that section's keys.
# Imported lazily so that loading a scenario does not import OSQP or OpenCV.
SECTIONS = {
    "planner": ("agv_agent.planner", "PlannerParams"),
    "tracker": ("agv_agent.tracker", "MpcParams"),
    "mapping": ("agv_agent.mapping.camera_mapper", "MapParams"),
    "camera": ("world_sim.camera", "CameraParams"),
    "localisation": ("world_sim.localisation", "FixParams"),
}
# Each of these sections also takes a `kind` key that selects the implementation; the
# planner's are the registry's names (agv_agent.planner.registry) or a `module:Class`.
SECTION_KINDS = {"planner": None, "tracker": TRACKER_KINDS, "mapping": MAP_KINDS}


class ScenarioError(ValueError):
    """Bad scenario input. str() is the one line shown to the user."""


def section_class(name: str):
    module, cls = SECTIONS[name]
    return getattr(importlib.import_module(module), cls)


@dataclass(frozen=True)
class AgentSpec:
    id: str
    start: tuple[float, float, float]
    goal: tuple[float, float]
    priority: int
    robot: RobotParams
    kinds: dict[str, str]              # planner / tracker / mapping -> implementation name
    sections: dict[str, Any]           # planner / tracker / mapping / camera -> params object


@dataclass(frozen=True)
class FaultSpec:
    at: float
    duration: float
    kind: str
    agents: tuple[str, ...] = ()
    probability: float = 1.0
    delay_ms: float = 0.0
    groups: tuple[tuple[str, ...], ...] = ()
    pairs: tuple[tuple[str, str], ...] = ()
    restart: bool = False          # kill_agent: start the agent again when the fault ends


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    duration_s: float
    seed: int
    bounds: Bounds
    control_hz: float
    physics_hz: float
    comm_range: float
    radio: str
    obstacles: tuple
    agents: tuple[AgentSpec, ...]
    faults: tuple[FaultSpec, ...] = ()
    source: str = ""
    warnings: tuple[str, ...] = field(default=(), compare=False)

    @property
    def dt(self) -> float:
        return 1.0 / self.control_hz

    def agent(self, agent_id: str) -> AgentSpec:
        for a in self.agents:
            if a.id == agent_id:
                return a
        raise KeyError(agent_id)

    def with_overrides(self, seed: int | None = None, radio: str | None = None,
                       **kinds: str | None) -> Scenario:
        """CLI overrides (`--seed`, `--radio`, `--planner`, `--tracker`, `--map`) for all.
        Raises ScenarioError when the planner does not exist or cannot take an agent's
        [planner] critics."""
        agents = []
        for a in self.agents:
            k = dict(a.kinds)
            for section, kind in kinds.items():
                if kind is not None:
                    k[section] = kind
            if kinds.get("planner") is not None:
                try:
                    check_planner(k["planner"], a.sections["planner"])
                except PlannerConfigError as exc:
                    where = "--planner" if exc.key == "kind" else \
                        f"{self.source}: {a.id}: planner.{exc.key} (with --planner {k['planner']})"
                    raise ScenarioError(f"{where}: {exc.message}") from None
                try:
                    check_robot(k["planner"], a.robot)
                except PlannerConfigError as exc:
                    raise ScenarioError(f"{self.source}: {a.id}: robot.{exc.key} (with "
                                        f"--planner {k['planner']}): {exc.message}") from None
            agents.append(dataclasses.replace(a, kinds=k))
        return dataclasses.replace(
            self, seed=self.seed if seed is None else seed,
            radio=radio or self.radio, agents=tuple(agents))


# --------------------------------------------------------------------------------------------
_TOP_KEYS = {"name", "description", "duration_s", "seed", "world", "robot", "radio",
             "obstacles", "agents", "faults", *SECTIONS}


def _err(source: str, path: str, message: str) -> ScenarioError:
    return ScenarioError(f"{source}: {path}: {message}")


def _num(source, path, value, lo=-math.inf, hi=math.inf, integer=False):
    ok_type = isinstance(value, int) if integer else isinstance(value, (int, float))
    if isinstance(value, bool) or not ok_type:
        kind = "an integer" if integer else "a number"
        raise _err(source, path, f"expected {kind}, got {value!r}")
    if not math.isfinite(value) or not lo <= value <= hi:
        raise _err(source, path, f"{value!r} out of range [{lo}, {hi}]")
    return value if integer else float(value)


def _vec(source, path, value, sizes=(2,)):
    if not isinstance(value, list) or len(value) not in sizes:
        want = " or ".join(str(s) for s in sizes)
        raise _err(source, path, f"expected a list of {want} numbers, got {value!r}")
    return tuple(_num(source, f"{path}[{i}]", v) for i, v in enumerate(value))


def _check_keys(source, path, table, allowed):
    if not isinstance(table, dict):
        raise _err(source, path, f"expected a table, got {table!r}")
    for key in table:
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            raise _err(source, where, f"unknown key (known: {', '.join(sorted(allowed))})")


def _section(source, path, name, table, base_kind, base_params):
    """A [planner]/[tracker]/[mapping]/[camera] table -> (kind, params object)."""
    if table is not None and not isinstance(table, dict):
        raise _err(source, path, f"expected a table, got {table!r}")
    table = dict(table or {})
    kind = base_kind
    if name in SECTION_KINDS and "kind" in table:
        kind = table.pop("kind")
        if SECTION_KINDS[name] is not None and kind not in SECTION_KINDS[name]:
            raise _err(source, f"{path}.kind",
                       f"{kind!r} is not one of {', '.join(SECTION_KINDS[name])}")
    try:
        params = from_table(section_class(name), table, path, base=base_params)
    except ParamError as exc:
        raise _err(source, exc.path, exc.message) from None
    if name == "planner":
        try:
            check_planner(kind, params)
        except PlannerConfigError as exc:
            raise _err(source, f"{path}.{exc.key}", exc.message) from None
    return kind, params


def _obstacle(source, path, t):
    kind = t.get("type")
    if kind == "cylinder":
        _check_keys(source, path, t, {"type", "center", "radius", "height"})
        return Cylinder(_vec(source, f"{path}.center", t.get("center")),
                        _num(source, f"{path}.radius", t.get("radius"), 1e-3, 1e3),
                        _num(source, f"{path}.height", t.get("height", 1.0), 1e-3, 1e3))
    if kind == "box":
        _check_keys(source, path, t, {"type", "center", "size", "yaw", "height"})
        size = _vec(source, f"{path}.size", t.get("size"))
        if min(size) <= 0:
            raise _err(source, f"{path}.size", "must be positive")
        return Box(_vec(source, f"{path}.center", t.get("center")), size,
                   _num(source, f"{path}.yaw", t.get("yaw", 0.0)),
                   _num(source, f"{path}.height", t.get("height", 1.0), 1e-3, 1e3))
    raise _err(source, f"{path}.type", f"expected \"cylinder\" or \"box\", got {kind!r}")


_AGENT_KEYS = {"id", "start", "goal", "priority", *SECTIONS}


def _agent(source, path, t, robot_base: dict, defaults: dict):
    robot_fields = {f.name for f in dataclasses.fields(RobotParams)}
    _check_keys(source, path, t, _AGENT_KEYS | robot_fields)
    agent_id = t.get("id")
    if not valid_agent_id(agent_id):
        raise _err(source, f"{path}.id",
                   f"{agent_id!r} is not a valid id (letters, digits, '-', '_'; 1-64 chars)")
    if "goal" not in t:
        raise _err(source, f"{path}.goal", "missing (every agent needs a goal [x, y])")
    if "start" not in t:
        raise _err(source, f"{path}.start", "missing ([x, y] or [x, y, yaw])")
    start = _vec(source, f"{path}.start", t["start"], sizes=(2, 3))
    goal = _vec(source, f"{path}.goal", t["goal"])
    if len(start) == 2:  # without a yaw the AGV faces its goal
        start = (*start, math.atan2(goal[1] - start[1], goal[0] - start[0]))
    priority = _num(source, f"{path}.priority", t.get("priority", 0), integer=True)
    try:
        robot = from_table(RobotParams, {**robot_base,
                                         **{k: v for k, v in t.items() if k in robot_fields}},
                           "robot")
    except ParamError as exc:
        where = exc.path.replace("robot.", f"{path}.", 1) if any(
            k in t for k in robot_fields) else exc.path
        raise _err(source, where, exc.message) from None
    kinds, sections = {}, {}
    for name in SECTIONS:
        kind, params = _section(source, f"{path}.{name}", name, t.get(name),
                                defaults[name][0], defaults[name][1])
        sections[name] = params
        if name in SECTION_KINDS:
            kinds[name] = kind
    try:
        check_robot(kinds["planner"], robot)
    except PlannerConfigError as exc:
        where = f"{path}.{exc.key}" if exc.key in t else f"robot.{exc.key}"
        raise _err(source, where, exc.message) from None
    return AgentSpec(agent_id, start, goal, priority, robot, kinds, sections)


def _fault(source, path, t, ids):
    _check_keys(source, path, t, {"at", "duration", "kind", "agents", "probability",
                                  "delay_ms", "groups", "pairs", "restart"})
    kind = t.get("kind")
    if kind not in FAULT_KINDS or kind == "clear":
        raise _err(source, f"{path}.kind", f"{kind!r} is not one of "
                   f"{', '.join(k for k in FAULT_KINDS if k != 'clear')}")
    for key in ("agents", "groups", "pairs"):
        value = t.get(key, [])
        if not isinstance(value, list) or (key != "agents" and not all(
                isinstance(v, list) for v in value)):
            want = "a list of agent ids" if key == "agents" else "a list of lists of agent ids"
            raise _err(source, f"{path}.{key}", f"expected {want}, got {value!r}")
    agents = tuple(t.get("agents", ()))
    for i, a in enumerate(agents):
        if not isinstance(a, str) or a not in ids:
            raise _err(source, f"{path}.agents[{i}]", f"no agent {a!r} in this scenario")
    groups = tuple(tuple(g) for g in t.get("groups", ()))
    pairs = tuple(tuple(p) for p in t.get("pairs", ()))
    for gi, g in enumerate(groups):
        for a in g:
            if not isinstance(a, str) or a not in ids:
                raise _err(source, f"{path}.groups[{gi}]", f"no agent {a!r} in this scenario")
    for pi, p in enumerate(pairs):
        if len(p) != 2 or any(not isinstance(a, str) or a not in ids for a in p):
            raise _err(source, f"{path}.pairs[{pi}]", "expected [sender, receiver] agent ids")
    if kind == "partition" and len(groups) < 2:
        raise _err(source, f"{path}.groups", "a partition needs at least two groups")
    if kind == "drop" and not pairs:
        raise _err(source, f"{path}.pairs", "a drop fault needs pairs = [[sender, receiver]]")
    if kind == "kill_agent" and not agents:
        raise _err(source, f"{path}.agents", "a kill_agent fault needs agents = [ids]")
    restart = t.get("restart", False)
    if not isinstance(restart, bool):
        raise _err(source, f"{path}.restart", "expected true or false")
    return FaultSpec(
        at=_num(source, f"{path}.at", t.get("at", 0.0), 0.0),
        duration=_num(source, f"{path}.duration", t.get("duration", 1.0), 0.0),
        kind=kind, agents=agents,
        probability=_num(source, f"{path}.probability", t.get("probability", 1.0), 0.0, 1.0),
        delay_ms=_num(source, f"{path}.delay_ms", t.get("delay_ms", 0.0), 0.0, 1e6),
        groups=groups, pairs=pairs, restart=restart)


def parse_scenario(data: dict, source: str = "<scenario>") -> Scenario:
    _check_keys(source, "", data, _TOP_KEYS)
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise _err(source, "name", "expected a string")
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _err(source, "description", "expected a string")
    duration = _num(source, "duration_s", data.get("duration_s", 120.0), 0.1, 1e6)
    seed = _num(source, "seed", data.get("seed", 0), 0, 2**63 - 1, integer=True)

    world = data.get("world", {})
    _check_keys(source, "world", world, {"bounds", "control_hz", "physics_hz"})
    if "bounds" not in world:
        raise _err(source, "world.bounds", "missing: [xmin, ymin, xmax, ymax]")
    b = _vec(source, "world.bounds", world["bounds"], sizes=(4,))
    if b[2] <= b[0] or b[3] <= b[1]:
        raise _err(source, "world.bounds", "xmax and ymax must exceed xmin and ymin")
    bounds = Bounds(*b)
    control_hz = _num(source, "world.control_hz", world.get("control_hz", 10.0), 1.0, 100.0)
    physics_hz = _num(source, "world.physics_hz", world.get("physics_hz", 50.0), 1.0, 1000.0)
    if abs(physics_hz / control_hz - round(physics_hz / control_hz)) > 1e-9:
        raise _err(source, "world.physics_hz", "must be a whole multiple of control_hz")

    radio = data.get("radio", {})
    _check_keys(source, "radio", radio, {"comm_range", "model"})
    comm_range = _num(source, "radio.comm_range", radio.get("comm_range", 6.0), 0.0)
    radio_kind = radio.get("model", "sim")
    if radio_kind not in RADIO_KINDS:
        raise _err(source, "radio.model", f"{radio_kind!r} is not one of sim, real")

    robot_base = data.get("robot", {})
    try:
        from_table(RobotParams, robot_base, "robot")
    except ParamError as exc:
        raise _err(source, exc.path, exc.message) from None
    defaults = {}
    for name_ in SECTIONS:
        defaults[name_] = _section(source, name_, name_, data.get(name_),
                                   DEFAULT_KINDS.get(name_), None)

    obstacles = []
    raw_obstacles = data.get("obstacles", [])
    if not isinstance(raw_obstacles, list):
        raise _err(source, "obstacles", "expected an array of tables [[obstacles]]")
    for i, t in enumerate(raw_obstacles):
        if not isinstance(t, dict):
            raise _err(source, f"obstacles[{i}]", "expected a table")
        obstacles.append(_obstacle(source, f"obstacles[{i}]", t))

    raw_agents = data.get("agents", [])
    if not isinstance(raw_agents, list) or not raw_agents:
        raise _err(source, "agents", "at least one [[agents]] entry is needed")
    agents = []
    for i, t in enumerate(raw_agents):
        if not isinstance(t, dict):
            raise _err(source, f"agents[{i}]", "expected a table")
        a = _agent(source, f"agents[{i}]", t, robot_base, defaults)
        if any(o.id == a.id for o in agents):
            raise _err(source, f"agents[{i}].id", f"duplicate id {a.id!r}")
        _check_placement(source, f"agents[{i}]", a, bounds, obstacles, agents)
        agents.append(a)

    ids = {a.id for a in agents}
    raw_faults = data.get("faults", [])
    if not isinstance(raw_faults, list):
        raise _err(source, "faults", "expected an array of tables [[faults]]")
    faults = tuple(_fault(source, f"faults[{i}]", t, ids) for i, t in enumerate(raw_faults))

    warnings = []
    for a in agents:
        r_s = a.sections["camera"].range_max
        if comm_range <= 2 * r_s:
            warnings.append(f"{source}: radio.comm_range {comm_range} <= 2 * camera range_max "
                            f"{r_s} of {a.id}: the paper assumes r_c > 2 r_s")
            break
    warnings += _crowded_goals(source, agents)
    return Scenario(name, description, duration, seed, bounds, control_hz, physics_hz,
                    comm_range, radio_kind, tuple(obstacles), tuple(agents), faults,
                    source, tuple(warnings))


def _check_placement(source, path, a: AgentSpec, bounds, obstacles, placed):
    r = a.robot.radius
    for what, (x, y) in (("start", a.start[:2]), ("goal", a.goal)):
        if bounds.gap(x, y, r) < 0:
            raise _err(source, f"{path}.{what}", f"({x}, {y}) is outside world.bounds "
                       f"(or closer than the radius {r} to them)")
        for j, o in enumerate(obstacles):
            g = float(o.gap(x, y, r))
            if g < 0:
                raise _err(source, f"{path}.{what}",
                           f"({x}, {y}) is inside obstacles[{j}] (gap {g:.3f} m)")
    for other in placed:
        d = math.hypot(a.start[0] - other.start[0], a.start[1] - other.start[1])
        if d < r + other.robot.radius:
            raise _err(source, f"{path}.start", f"overlaps the start of {other.id!r}")
        g = math.dist(a.goal, other.goal)
        if g + a.robot.goal_tolerance + other.robot.goal_tolerance < r + other.robot.radius:
            raise _err(source, f"{path}.goal", f"{g:.3f} m from the goal of {other.id!r}: "
                       f"the two AGVs can never both be at their goals; move one goal at "
                       f"least {r + other.robot.radius:.2f} m from the other")


def _crowded_goals(source, agents) -> list[str]:
    """Goals closer than the two footprints: both AGVs can arrive only at the edge of their
    goal tolerance, past each other's safety margins, and the second may never count as
    arrived."""
    out = []
    for i, a in enumerate(agents):
        for b in agents[:i]:
            g = math.dist(a.goal, b.goal)
            if g < a.robot.radius + b.robot.radius:
                out.append(f"{source}: the goals of {b.id} and {a.id} are {g:.2f} m apart, "
                           f"closer than their footprints "
                           f"({a.robot.radius + b.robot.radius:.2f} m): one may never arrive")
    return out


def builtin_names() -> list[str]:
    folder = resources.files("world_sim.scenarios")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def builtin_path(name: str) -> Path:
    return Path(str(resources.files("world_sim.scenarios").joinpath(f"{name}.toml")))


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in name (`paper-random`) or a path to a TOML file."""
    data, path = scenario_data(name_or_path)
    return parse_scenario(data, str(path))


# tables `--set` may change: the fleet-wide parameter sections and the robot
SETTABLE = (*SECTIONS, "robot")


def apply_settings(data: dict, settings) -> dict:
    """`--set TABLE.KEY=VALUE` (repeatable) on a scenario's raw tables: the fleet-wide
    [planner], [tracker], [mapping], [camera], [localisation] and [robot] defaults (an
    agent's own table still wins). VALUE is a TOML value (2, 0.5, true, "arc"); a bare word
    is taken as a string. Returns a new dict; the scenario checks the values when parsed."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in settings or ():
        target, eq, raw = str(item).partition("=")
        table, dot, key = target.strip().partition(".")
        if not (eq and dot and key) or "." in key:
            raise ScenarioError(f"--set {item}: expected TABLE.KEY=VALUE, e.g. "
                                f"planner.replan_every=2")
        if table not in SETTABLE:
            raise ScenarioError(f"--set {item}: no table {table!r} (one of "
                                f"{', '.join(SETTABLE)})")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out.setdefault(table, {})
        if not isinstance(out[table], dict):
            raise ScenarioError(f"--set {item}: [{table}] is not a table in this scenario")
        out[table][key] = value
    return out


def checked_settings(data: dict, settings, source: str) -> dict:
    """`apply_settings`, then the whole scenario checked: a bad value fails here, before any
    file is written or process started, named as `SOURCE with --set ...: TABLE: ...`."""
    if not settings:
        return data
    changed = apply_settings(data, settings)
    parse_scenario(changed, f"{source} with --set {' --set '.join(settings)}")
    return changed


def scenario_data(name_or_path: str) -> tuple[dict, Path]:
    """The raw TOML tables of a built-in name or a file, and the file they came from."""
    path = Path(name_or_path)
    if not path.exists():
        if name_or_path in builtin_names():
            path = builtin_path(name_or_path)
        else:
            raise ScenarioError(
                f"{name_or_path}: no such file or built-in scenario "
                f"(built-ins: {', '.join(builtin_names())}; see `agv-fleet scenarios`)")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{path}: cannot read: {exc}") from None
    return data, path


def agent_config(sc: Scenario, agent_id: str) -> dict:
    """What the world's `config` queryable returns: all an agent needs besides its id."""
    a = sc.agent(agent_id)
    return {
        "agent": {
            "id": a.id, "start": list(a.start), "goal": list(a.goal), "priority": a.priority,
            "robot": to_table(a.robot), "kinds": dict(a.kinds),
            "sections": {k: to_table(v) for k, v in a.sections.items()},
        },
        "world": {
            "scenario": sc.name, "seed": sc.seed, "duration_s": sc.duration_s,
            "bounds": [sc.bounds.xmin, sc.bounds.ymin, sc.bounds.xmax, sc.bounds.ymax],
            "control_hz": sc.control_hz, "comm_range": sc.comm_range, "radio": sc.radio,
            "obstacles": [obstacle_table(o) for o in sc.obstacles],
            "agents": {o.id: list(o.start) for o in sc.agents},
        },
    }


def obstacles_from_tables(tables) -> list:
    """The shapes of obstacle tables of unknown origin (a log's `start` event), each checked
    as a scenario's [[obstacles]] entry is."""
    return [_obstacle("<config>", f"obstacles[{i}]", t) for i, t in enumerate(tables)]


def warn(sc: Scenario, stream=sys.stderr) -> None:
    for w in sc.warnings:
        print(f"warning: {w}", file=stream)
