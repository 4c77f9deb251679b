"""What the `kind` key of a config section may select, in one place: the scenario loader
checks it, the agent builds it and the command lines offer it. The planners' names are their
registry's (agv_agent.planner.registry)."""
from __future__ import annotations

from agv_agent.planner.registry import DEFAULT_PLANNER

TRACKER_KINDS = ("mpc", "none")    # the MPC of agv_agent.tracker, or the planner's (v, w) as is
MAP_KINDS = ("camera", "prior")    # the AGV's own camera map, or the floor plan it is given
DEFAULT_KINDS = {"planner": DEFAULT_PLANNER, "tracker": "mpc", "mapping": "camera"}
