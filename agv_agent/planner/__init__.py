"""DWA local planners: the classic one (Section 2, eq 9-13) and the paper's improved multi-AGV
one (Section 4, eq 16-17, V_d exchange, priority rules).

    from agv_agent.planner import make_planner, PlannerParams
    planner = make_planner("improved", PlannerParams(), robot)   # any registry name, or
                                                                 # "module:Class" (registry.py)
    plan = planner.plan(ctx)                                     # once per control cycle

Structure (Nav2 DWB style): `window.py` samples V_m ∩ V_d (eq 9-10); `dwa.DwaCore` rolls the
samples out (eq 8), asks a list of critics (`critics.py`, `multi_agv.py`) for raw scores and
illegal masks, normalises each score by its sum over the admissible samples (sigma, eq 13),
weights and sums; `priority.py` holds the special-case rules.

The paper's equations in this code, and every deviation with its reason: docs/planner.md.
"""
import importlib

# name -> the module that defines it, imported on first use: the registry and the params are
# read by every command's parser and the scenario loader, which need no planner code (loading
# dwa.py and its compiled kernels up front cost each `agv-fleet` command 1.7 s)
_EXPORTS = {"make_planner": "dwa", "BaselinePlanner": "dwa", "ImprovedPlanner": "dwa",
            "DwaCore": "dwa", "PlannerParams": "params"}
__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"agv_agent.planner.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module 'agv_agent.planner' has no attribute {name!r}")
