"""Where an AGV's time below full speed went: one cause per control cycle, summed.

A cycle at commanded speed v costs (1 - |v| / v_max) dt seconds over driving it at full speed;
summed over the cycles before the AGV arrives this is its `slow_s` of summary.json (up to the
one-cycle lag of the actual speed behind the command). `trace --causes` (re-running the
brain on a recorded run) and `eval --in-process --causes` (as the fleet runs) hand each
cycle's record (tools.trace.cycle_fields) to `cause`, which names the first of these that
holds:

  rules: <mode>         the priority rules hold or steer it (yielding, retreating, ...)
  turning on the spot   facing far off its path, it turns before it drives
  no admissible sample  nothing legal: it brakes as hard as it may
  only turns allowed    nothing legal drives; it turns to face a way out (among AGVs:
                        `other AGVs' reach`; else `the map`)
  other AGVs' reach     most samples would enter a neighbour's reachable region
  approaching the goal  within the approach radius, it slows to stop on the goal
  the map (eq 11)       most samples cannot brake short of the map at their speed
  traded for <critic>   the critic that pulled it to a slower sample than the heading
                        term's pick weighed most in that choice
  turning towards the aim  a faster sample was admissible, but the heading term's own pick
                        was as slow (a turn towards its path), so no critic traded the
                        speed: beside a wall the AGV creeps, and only vel asks for speed
  speeding up           none of these: the dynamic window (eq 10) still limits the speed
"""
from __future__ import annotations

from collections import Counter

SLOWER = 0.05   # the choice is this much slower than the heading term's pick: a trade [m/s]


def cause(rec: dict) -> str:
    """The cause of one traced cycle's speed below full (see the module docstring)."""
    if rec["mode"] != "driving":
        return f"rules: {rec['mode']}"
    n_ok, n = rec["admissible"]
    if n == 0:
        return "turning on the spot"
    if n_ok == 0:
        return "no admissible sample"
    cut = rec.get("cut") or {}
    p = rec.get("pull") or {}
    if p.get("by") in ("free way", "escape"):
        return "only turns allowed: " + ("other AGVs' reach" if cut.get("agv_reach")
                                         else "the map")
    if cut.get("agv_reach", 0) > n / 2:
        return "other AGVs' reach"
    if rec.get("near_goal"):
        return "approaching the goal"
    if cut.get("admissible", 0) > n / 2:
        return "the map (eq 11)"
    if p and not p["same"] and abs(rec["v"]) < abs(p["against_vw"][0]) - SLOWER:
        others = {k: d for k, d in p["terms"].items() if k != p["against"] and d > 0}
        if others:
            return "traded for " + max(others, key=others.get)
    fastest = rec.get("v_fast")
    if fastest is not None and abs(rec["v"]) < fastest - SLOWER:
        return "turning towards the aim"
    return "speeding up"


def tally(records, v_max: float, dt: float, until: float | None = None) -> dict[str, float]:
    """Seconds below full speed per cause over the cycles before the AGV arrives for good,
    largest first: by its own mode, and before `until` (the world's arrival time, which the
    run's time counts to) when given. An AGV that drove through the goal disc counted as
    arrived there, and its turns back onto the goal point cost the run nothing. `records` are
    trace records of every cycle (each planned or not; a cycle that only tracked the last
    plan takes the cause of the last planned one)."""
    lost: Counter = Counter()
    rows = [r for r in records if "t" in r and (until is None or r["t"] < until - 1e-9)]
    last_drive = max((i for i, r in enumerate(rows) if r["mode"] != "arrived"), default=-1)
    why = "speeding up"
    for r in rows[:last_drive + 1]:
        if r["mode"] == "arrived":
            continue
        if r.get("planned", True):
            why = cause(r)
        lost[why] += max(0.0, 1.0 - abs(r["v"]) / v_max) * dt
    return {k: round(s, 2) for k, s in lost.most_common()}


def combined(tallies) -> dict[str, float]:
    """Several tallies (say, every AGV's of a run) summed per cause, largest first."""
    total: Counter = Counter()
    for lost in tallies:
        total.update(lost)
    return {k: round(s, 2) for k, s in total.most_common()}
