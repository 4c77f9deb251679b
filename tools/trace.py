"""Re-run one AGV's brain offline on what it received in a recorded run, and say why it acted.

  agv-fleet trace RUN_DIR --agent agv6                    every 2 s of sim time
  agv-fleet trace RUN_DIR --agent agv6 --from 30 --to 60 --every 0.5
  agv-fleet trace RUN_DIR --agent agv6 --json             one JSON object per line
  agv-fleet trace RUN_DIR --agent agv6 --causes           its time below full speed, by cause
  agv-fleet trace RUN_DIR --causes                        the same for every AGV, and the fleet
  agv-fleet trace RUN_DIR --agent agv6 --from 13.6 --to 13.6 --samples dist
                                                          one cycle's (v, w) samples, scored

Each printed cycle: the pose, the mode and command, how many samples were admissible and what
cut the others, where the heading term aimed and how old the path under that aim is (it is
rebuilt at most every nav_refresh_s: a map may already show a wall the aim runs through), the
priority rules' state (whom it yields to, retreats from or makes way for), every neighbour
the planner was handed, with the age of its information, and which critics pulled the chosen
sample away from the one the heading term liked best ("pull: gap +0.63  heading -0.20": each
critic's weighted score of the chosen sample minus that of the heading's pick, in units of
its mean over the admissible samples; the heading's own loss is what the others paid for).

`--causes` gives each cycle before the AGV arrives one cause of the speed it lost (turning
on the spot, held by other AGVs' reach, a priority rule, a critic that traded speed, ...;
tools/slow_causes.py) and sums (1 - |v| / v_max) dt per cause: the summary's `slow_s`, split.
Without --agent it does so for every AGV of the run, one line each, and sums the fleet's.

`--samples [CRITIC]` prints under each cycle its (v, w) samples as a table: a row per turn
rate, a column per speed; each admissible sample shows the total score (or CRITIC's term) times
the number of admissible samples (so its mean is the weight), each cut one the letter of the
constraint that cut it, and the sample driven is in brackets (tools/sample_grid.py). It shows
a stalemate the pull line only hints at: beside a door post every driving sample's dist near
0 and the turns on the spot near 5.

The brain is the agent's own (`AgentBrain`, from the config the world would give it); its
inputs are the log's sense messages for that AGV and everyone's state messages, passed through
its own link layer as the lockstep runtime does (the states of tick k-1 before sense k). A
lockstep run is deterministic, so the trace must reproduce the recorded commands exactly; the
last line says whether it did, which is the check that what you read is what the AGV did. A
realtime run's message timing is not in the log, so its trace may drift from the record.

The scenario is RUN_DIR/scenario.toml (`agv-fleet run` keeps it there), else --scenario,
else the built-in the log names; the seed and the planner/tracker/map kinds come from the log.
Needs the run's fleet.mcap with its sense messages (the default recording has them).
"""
from __future__ import annotations

import json
import math
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from agv_tools import sample_grid, slow_causes
from agv_tools.mcap_log import McapLog

from agv_agent.brain import AgentBrain
from agv_agent.link import LinkLayer
from agv_agent.protocol import Keys


def add_arguments(p) -> None:
    p.add_argument("run_dir", help="a run's output folder (holds fleet.mcap)")
    p.add_argument("--agent", help="the AGV to trace, e.g. agv6 (with --causes, default: "
                                    "every AGV of the run)")
    p.add_argument("--scenario", help="scenario name or TOML (default: RUN_DIR/scenario.toml, "
                                      "else the built-in the log names)")
    p.add_argument("--from", dest="t_from", type=float, default=0.0, metavar="S",
                   help="start printing at sim time S (default 0)")
    p.add_argument("--to", dest="t_to", type=float, default=math.inf, metavar="S",
                   help="stop at sim time S (default: the end)")
    p.add_argument("--every", type=float, default=2.0, help="print every S sim s (default 2)")
    p.add_argument("--ns", default="agv", help="key prefix of the run (default agv)")
    p.add_argument("--json", action="store_true", help="one JSON object per line")
    p.add_argument("--causes", action="store_true",
                   help="instead of cycles, the seconds below full speed per cause "
                        "(tools/slow_causes.py), from --from to --to")
    p.add_argument("--samples", nargs="?", const=sample_grid.TOTAL, metavar="CRITIC",
                   help="under each cycle, its (v, w) samples as a table of the total score "
                        "(or CRITIC's term, e.g. dist) and what cut the others")


# sim times are sums of control periods (13.6 may be 13.600000000000001): the window's ends
# and the print times are compared this loosely [s]
TIME_TOL = 1e-6


class TraceError(Exception):
    """What stops a trace, said so the user knows what to do."""


def load_run(run_dir: Path, agent: str, scenario: str | None, ns: str):
    """(brain config, start event, the agent's senses, states by sender, recorded commands)."""
    from world_sim.scenario import ScenarioError, agent_config, load_scenario

    log_path = _log_path(run_dir)
    keys = Keys(ns)
    start, senses, cmds = None, [], {}
    states: dict[str, list[dict]] = defaultdict(list)
    for m, msg in McapLog(log_path).decoded():
        if m.msg_type == "events" and msg.get("kind") == "start" and start is None:
            start = msg.get("detail") or {}
        elif m.msg_type == "sense" and m.key == keys.sense(agent):
            senses.append(msg)
        elif m.msg_type == "cmd" and m.key == keys.cmd(agent):
            cmds[msg["tick"]] = (msg["v"], msg["w"])
        elif m.msg_type == "state" and not msg.get("hello"):
            states[msg["id"]].append(msg)
    if start is None:
        raise _no_start(log_path, ns)
    info = start.get("agents_info", {})
    if agent not in info:
        raise TraceError(f"no AGV {agent!r} in this run (AGVs: {', '.join(sorted(info))})")
    if not senses:
        raise TraceError(f"{log_path}: no sense messages of {agent} (recorded without them?)")
    path = scenario or (str(run_dir / "scenario.toml") if (run_dir / "scenario.toml").exists()
                        else start.get("scenario"))
    try:
        kinds = info[agent].get("kinds", {})
        sc = load_scenario(path).with_overrides(seed=start.get("seed"), **{
            k: kinds.get(k) for k in ("planner", "tracker", "mapping")})
    except ScenarioError as exc:
        raise TraceError(f"{exc} (pass the run's scenario with --scenario)") from None
    cfg = agent_config(sc, agent)
    cfg["world"]["mode"] = start.get("mode", "lockstep")
    for q in states.values():
        q.sort(key=lambda s: s["tick"])
    return cfg, start, senses, states, cmds


def rules_state(brain: AgentBrain, t: float) -> dict:
    """What the priority rules are doing now (improved planner only)."""
    rules = getattr(brain.planner, "rules", None)
    if rules is None:
        return {}
    out = {}
    if rules.retreat is not None:
        r = rules.retreat
        out["retreat_from"] = {"id": r.other, "since_s": round(t - r.since, 1),
                               "waiting": r.waiting,
                               "to": None if r.target is None else [round(float(x), 2)
                                                                    for x in r.target]}
    if rules.make_way is not None:
        m = rules.make_way
        out["make_way_for"] = {"id": m.other, "since_s": round(t - m.since, 1),
                               "waiting": m.waiting, "to": [round(float(x), 2) for x in m.target]}
    if rules.yield_since:
        out["yield_at_crossing_to"] = {k: round(t - v, 1) for k, v in rules.yield_since.items()}
    live = {k: round(v - t, 1) for k, v in rules.cooldown.items() if v > t}
    if live:
        out["ignoring_for_s"] = live
    return out


def trace(cfg: dict, senses: list[dict], states: dict[str, list[dict]], t_from: float,
          t_to: float, every: float, samples: str | None = None):
    """Yield one record per printed cycle, then a final {"check": ...} record; with
    `samples` (a critic name or sample_grid.TOTAL) each record has the cycle's sample table."""
    brain = AgentBrain(cfg)
    me = cfg["agent"]["id"]
    link = LinkLayer(me, int(cfg["world"]["seed"]), v_max=float(cfg["agent"]["robot"]["v_max"]))
    fed = {tx: 0 for tx in states}
    forget_s = brain.forget_s            # older states the planner does not use (ghosts)
    produced = {}
    next_print = t_from
    for sense in senses:
        tick, t = sense["tick"], sense["t"]
        if t > t_to + TIME_TOL:
            break
        for tx, q in states.items():        # what the lockstep runtime waits for: tick - 1
            i = fed[tx]
            while i < len(q) and q[i]["tick"] <= tick - 1:
                link.receive(q[i])
                i += 1
            fed[tx] = i
        neighbours = link.deliver(tick, t, sense["hear"], brain.dt)
        printed = t + TIME_TOL >= next_print
        out = brain.step(sense, neighbours, want_scores=printed)
        produced[tick] = (out.v, out.w)
        if printed:
            next_print = t + every
            pose = out.state["pose"]
            table = {}
            if samples is not None:
                try:
                    table["samples"] = sample_grid.grid(out.plan, samples) \
                        if "plan_ms" in out.state else None
                except KeyError as exc:
                    raise TraceError(exc.args[0]) from None
            yield {
                **table,
                **cycle_fields(brain, out, t),
                "tick": tick, "pose": [round(x, 3) for x in pose], "w": round(out.w, 3),
                "rules": rules_state(brain, t),
                "aim": _aim(brain, out.state["mode"]),
                "path_age_s": _path_age(brain, t),
                "neighbours": [{"id": nb.id, "priority": nb.priority, "mode": nb.mode,
                                "age_s": round(nb.age_s, 1), "ignored": nb.age_s > forget_s,
                                "distance_m": round(math.hypot(nb.pose[0] - pose[0],
                                                               nb.pose[1] - pose[1]), 2)}
                               for nb in neighbours],
            }
    yield {"check": produced}


def cycle_fields(brain: AgentBrain, out, t: float) -> dict:
    """What a cycle's cause of lost speed is read from (tools/slow_causes.py): the mode, the
    command, whether it planned, the samples admissible and cut, the pull, near the goal, and
    the fastest admissible sample's speed (when the plan kept its choice)."""
    plan, pose = out.plan, out.state["pose"]
    near = getattr(getattr(brain.planner, "p", None), "approach_radius", 0.0)
    rec = {"t": round(t, 2), "mode": out.state["mode"], "v": round(out.v, 3),
           "planned": "plan_ms" in out.state,
           "admissible": [plan.n_admissible, plan.n_samples],
           "cut": {k: n for k, n in plan.rejected.items() if n},
           "near_goal": bool(math.hypot(brain.goal[0] - pose[0],
                                        brain.goal[1] - pose[1]) < near),
           "pull": pull(plan)}
    if plan.choice is not None and plan.samples is not None and plan.choice.admissible.any():
        rec["v_fast"] = round(float(np.abs(plan.samples[plan.choice.admissible, 0]).max()), 3)
    return rec


def pull(plan, against: str = "heading", floor: float = 0.005) -> dict | None:
    """Which critics moved the chosen sample off the one `against` scores best among the
    admissible: per critic, its term for the chosen sample minus its term for that one, times
    the number of admissible samples (so 1.0 is a critic's whole weight at its mean score).
    Terms below `floor` are left out. None when the plan has no choice record (not planned
    this cycle, nothing admissible, or no such critic)."""
    choice = plan.choice
    if choice is None or against not in choice.terms:
        return None
    ok = choice.admissible
    ref = int(np.argmax(np.where(ok, choice.terms[against], -np.inf)))
    n = int(np.count_nonzero(ok))
    i = choice.index
    terms = {name: round(float(n * (t[i] - t[ref])), 3) for name, t in choice.terms.items()}
    terms = dict(sorted(((k, d) for k, d in terms.items() if abs(d) >= floor),
                        key=lambda kv: -kv[1]))
    v, w = (round(float(x), 3) for x in plan.samples[ref])   # filled with the choice
    return {"by": choice.by, "same": ref == i, "against": against, "against_vw": [v, w],
            "terms": terms}


def _aim(brain: AgentBrain, mode: str):
    """Where the heading term pointed in the last plan: the navigation carrot, else the goal
    (a temporary one while making way or retreating)."""
    aim = getattr(brain.planner, "last_aim", None)
    if mode in ("arrived", "stopped"):
        return None
    return None if aim is None else [round(float(aim[0]), 2), round(float(aim[1]), 2)]


def _path_age(brain: AgentBrain, t: float):
    """How old the cost-to-go the carrot lies on is [s]: the map may show more than it did
    (a wall the carrot still aims through until the next refresh); None without one."""
    built = getattr(getattr(brain.planner, "nav", None), "built_t", None)
    return None if built is None else round(t - built, 2)


def compare(produced: dict, recorded: dict) -> dict:
    """How many of the recorded commands the trace reproduced exactly, and the first that not."""
    common = sorted(set(produced) & set(recorded))
    first = next((k for k in common if produced[k] != recorded[k]), None)
    out = {"commands": len(common), "exact": sum(produced[k] == recorded[k] for k in common),
           "first_divergence_tick": first}
    if first is not None:
        out["recorded"], out["traced"] = recorded[first], produced[first]
    return out


def _line(r: dict) -> str:
    x, y, th = r["pose"]
    cut = ", ".join(f"{k} {n}" for k, n in r["cut"].items()) or "-"
    adm = f"{r['admissible'][0]}/{r['admissible'][1]}" if r["planned"] else "held"
    head = (f"t={r['t']:7.1f}  ({x:6.2f}, {y:6.2f}, {th:5.2f})  {r['mode']:<10} "
            f"v {r['v']:5.2f} w {r['w']:5.2f}  admissible {adm:<8} cut: {cut}")
    if r.get("aim"):
        head += f"  aim ({r['aim'][0]:.2f}, {r['aim'][1]:.2f})"
        if r.get("path_age_s") is not None:
            head += f" on a path {r['path_age_s']:.1f} s old"
    lines = [head]
    p = r.get("pull")
    if p is not None:
        if p["same"]:
            lines.append(f"           pull: none, the {p['against']} term's best sample")
        else:
            v, w = p["against_vw"]
            terms = "  ".join(f"{k} {d:+.2f}" for k, d in p["terms"].items()) or "ties"
            rule = "" if p["by"] == "scores" else f", picked by the {p['by']} rule"
            lines.append(f"           pull: {terms}  (vs the {p['against']} term's best, "
                         f"v {v:.2f} w {w:+.2f}{rule})")
    if r["rules"]:
        lines.append("           rules: " + json.dumps(r["rules"]))
    if r["neighbours"]:
        lines.append("           heard: " + "  ".join(
            f"{n['id']} p{n['priority']} {n['mode']} {n['distance_m']} m, {n['age_s']} s old"
            + (" (ignored)" if n["ignored"] else "") for n in r["neighbours"]))
    if r.get("samples"):
        lines += sample_grid.lines(r["samples"])
    return "\n".join(lines)


def _causes_line(agent: str, lost: dict, v_max: float) -> str:
    causes = ", ".join(f"{why} {sec:.1f}" for why, sec in lost.items() if sec >= 0.05) or "none"
    return f"{agent}: {sum(lost.values()):.1f} s below full speed ({v_max} m/s): {causes}"


def _check_line(check: dict) -> str:
    if check["first_divergence_tick"] is None:
        return f"reproduced {check['exact']}/{check['commands']} recorded commands exactly"
    hint = ("a realtime run's message timing is not in the log"
            if check["mode"] == "realtime" else
            "the code or the scenario differs from the run's")
    return (f"diverged at tick {check['first_divergence_tick']}: recorded "
            f"{check['recorded']}, traced {check['traced']} ({check['exact']}/"
            f"{check['commands']} exact; {hint})")


def _log_path(run_dir: Path) -> Path:
    log_path = run_dir / "fleet.mcap"
    if not log_path.exists():
        raise TraceError(f"{log_path}: no log (was the run recorded? `agv-fleet run` records "
                         f"unless --no-record)")
    return log_path


def _no_start(log_path: Path, ns: str) -> TraceError:
    return TraceError(f"{log_path}: no start event in the log (namespace {ns!r}? pass --ns)")


def arrival_time(run_dir: Path, agent: str) -> float | None:
    """When the world counted the AGV arrived, from the run's summary.json (None without the
    file or an arrival): the causes are summed up to it, as the run's time is."""
    try:
        time_s = json.loads((run_dir / "summary.json").read_text())["agents"][agent]["time_s"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return float(time_s) if isinstance(time_s, (int, float)) else None


def agents_of(run_dir: Path, ns: str) -> list[str]:
    """The AGVs of a recorded run, from its start event."""
    log_path = _log_path(run_dir)
    for m, msg in McapLog(log_path).decoded():
        if m.msg_type == "events" and msg.get("kind") == "start":
            return sorted((msg.get("detail") or {}).get("agents_info", {}))
    raise _no_start(log_path, ns)


def _trace_one(args, agent: str):
    """Trace one AGV: print its cycles (unless --causes), and return (the cycles kept for
    --causes, its config, the reproduction check)."""
    cfg, start, senses, states, recorded = load_run(Path(args.run_dir), agent,
                                                    args.scenario, args.ns)
    produced, cycles = {}, []
    every = 0.0 if args.causes else args.every     # the causes need every cycle's choice
    for r in trace(cfg, senses, states, args.t_from, args.t_to, every,
                   None if args.causes else args.samples):
        if "check" in r:
            produced = r["check"]
        elif r["t"] + TIME_TOL < args.t_from:
            continue
        elif args.causes:
            cycles.append(r)
        else:
            print(json.dumps(r) if args.json else _line(r), flush=True)
    check = compare(produced, recorded)
    check["mode"] = start.get("mode", "lockstep")
    return cycles, cfg, check


def main(args) -> int:
    if args.agent is None and not args.causes:
        print("error: say which AGV to trace with --agent ID (--causes alone sums the causes "
              "for every AGV of the run)", file=sys.stderr)
        return 2
    try:
        agents = [args.agent] if args.agent else agents_of(Path(args.run_dir), args.ns)
        tallies = []
        for agent in agents:
            cycles, cfg, check = _trace_one(args, agent)
            if args.causes:
                v_max = float(cfg["agent"]["robot"]["v_max"])
                lost = slow_causes.tally(cycles, v_max,
                                         1.0 / float(cfg["world"]["control_hz"]),
                                         arrival_time(Path(args.run_dir), agent))
                tallies.append(lost)
                if args.json:
                    print(json.dumps({"agent": agent, "slow_s": round(sum(lost.values()), 2),
                                      "causes": lost, "check": check}), flush=True)
                else:
                    print(_causes_line(agent, lost, v_max), flush=True)
                    if check["first_divergence_tick"] is not None:
                        print("  " + _check_line(check))
            elif args.json:
                print(json.dumps({"check": check}))
            else:
                print(_check_line(check))
    except TraceError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.causes and len(agents) > 1 and not args.json:
        print(_causes_line("fleet", slow_causes.combined(tallies), v_max))
    return 0
