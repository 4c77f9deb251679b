"""The planners by name: the one list the scenario loader, `--planner`, `eval --planners` and
`--help` read, and how a user's own `module:Class` planner is found.

A planner is a class built as `cls(params, robot, floor)`: `params` the [planner] table as a
`PlannerParams`, `robot` the AGV's `RobotParams`, `floor` a `FloorPlan` (the static obstacles
the agent was configured with, and which map it plans on). Once per control cycle the agent
calls `plan(ctx: PlanContext) -> Plan`; the planner keeps `params` as `self.p`. A class may
declare `critic_names` (the critics its [planner] `critics` and `weights` keys may name; none
by default), `default_critics`, and `reverses = False` when it plans forward driving only (a
robot with v_min < 0 is then refused). Entries are "module:Class" strings, imported only when a
planner of that kind is built or checked, so reading a scenario imports no planner.
"""
from __future__ import annotations

import importlib
import os
import sys
from dataclasses import dataclass

PLANNERS = {
    "improved": "agv_agent.planner.dwa:ImprovedPlanner",
    "baseline": "agv_agent.planner.dwa:BaselinePlanner",
    "orca": "agv_agent.planner.orca:OrcaPlanner",
}
DEFAULT_PLANNER = "improved"


class PlannerConfigError(ValueError):
    """A planner name, class or critic that does not exist. `key` is the key at fault (e.g.
    `critics[2]`); str() is the message after it, naming the choices."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key
        self.message = message


@dataclass(frozen=True)
class FloorPlan:
    """What the agent knows of the floor before it drives: the world's bounds, its static
    obstacles as the config's tables (`type` cylinder: center, radius; box: center, size, yaw)
    and the map it plans on ("prior": the floor plan; "camera": its own map)."""

    bounds: tuple[float, float, float, float] = (-1e3, -1e3, 1e3, 1e3)
    obstacles: tuple[dict, ...] = ()
    map_kind: str = "prior"


def names() -> list[str]:
    return list(PLANNERS)


def choices_text() -> str:
    return f"{', '.join(PLANNERS)}, or module:Class"


def planner_class(kind: str):
    """The class of a registered name or of a `module:Class` spec. Raises PlannerConfigError.

    A user module is looked up on sys.path with the working directory first in line after
    the interpreter's own entries, as `python -m` does, so `--planner mine:Planner` finds
    ./mine.py with no install."""
    if not isinstance(kind, str) or not kind:
        raise PlannerConfigError("kind", f"expected a planner name ({choices_text()}), "
                                         f"got {kind!r}")
    spec = PLANNERS.get(kind, kind)
    module_name, colon, cls_name = spec.partition(":")
    if not colon:
        raise PlannerConfigError("kind", f"unknown planner {kind!r} (choices: "
                                         f"{choices_text()})")
    if not module_name or not cls_name:
        raise PlannerConfigError("kind", f"{kind!r}: expected module:Class, e.g. "
                                         f"my_planners:Straight")
    cwd = os.getcwd()
    if cwd not in sys.path:
        sys.path.append(cwd)
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:  # noqa: BLE001 (a user's module may fail in any way on import)
        raise PlannerConfigError("kind", f"{kind!r}: cannot import {module_name!r} "
                                         f"({type(exc).__name__}: {exc}); choices: "
                                         f"{choices_text()}") from None
    cls = getattr(module, cls_name, None)
    if not isinstance(cls, type) or not callable(getattr(cls, "plan", None)):
        found = getattr(module, "__file__", module_name)
        raise PlannerConfigError("kind", f"{kind!r}: {found} has no planner class "
                                         f"{cls_name!r} (a class with a plan(ctx) method)")
    return cls


def check_planner(kind: str, params) -> type:
    """The planner class, after checking that the [planner] critics and weights name critics
    that planner has. Raises PlannerConfigError naming the key and the choices."""
    cls = planner_class(kind)
    have = tuple(getattr(cls, "critic_names", ()))
    critics = tuple(params.critics)
    for i, name in enumerate(critics):
        if not have:
            raise PlannerConfigError(f"critics[{i}]", f"the {kind} planner takes no critics")
        if name not in have:
            raise PlannerConfigError(f"critics[{i}]", f"{kind} has no critic {name!r} "
                                                      f"(choices: {', '.join(have)})")
        if name in critics[:i]:
            raise PlannerConfigError(f"critics[{i}]", f"{name!r} is listed twice")
    used = critics or tuple(getattr(cls, "default_critics", ()))
    weighted = tuple(getattr(cls, "weighted_critics", have))
    for name in params.weights:
        if name not in used or name not in weighted:
            choices = [c for c in used if c in weighted]
            raise PlannerConfigError(
                f"weights.{name}", f"no critic {name!r} with a score in this {kind} planner "
                                   f"(choices: {', '.join(choices) or 'none'})")
    return cls


def check_robot(kind: str, robot) -> None:
    """Refuse a robot the planner cannot drive: reversing (v_min < 0) for a planner that
    declares `reverses = False`. Raises PlannerConfigError naming the robot key."""
    if robot.v_min < 0.0 and not getattr(planner_class(kind), "reverses", True):
        raise PlannerConfigError("v_min", f"the {kind} planner drives forward only; set v_min "
                                          f"= 0 (given {robot.v_min})")


def make(kind: str, params, robot, floor: FloorPlan | None = None):
    """A checked planner of `kind` (a registered name or module:Class)."""
    cls = check_planner(kind, params)
    planner = cls(params, robot, floor or FloorPlan())
    if not hasattr(planner, "p"):      # the agent reads replan_every and the margins there
        planner.p = params
    return planner
