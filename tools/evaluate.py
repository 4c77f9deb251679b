"""Batch evaluation: many fleet runs, in parallel within the machine's cores.

  agv-fleet eval paper   [--seeds 0-4]          baseline vs improved on the paper's scenarios
                         [--planners baseline,improved,orca]  ... or any planners
                         [--trackers none,mpc]  ... and/or DWA-direct vs DWA + MPC
  agv-fleet eval tracker [--seeds 0-4]          DWA-direct vs DWA + MPC (improved planner)
  agv-fleet eval random  --n 50 --agents 4-8    seeded random pillar fields, crossing goals
  agv-fleet eval dropout [--n 10]               paper + random suites with 30 % loss, blackouts
  agv-fleet eval warehouse --agents 8 [--n 5]   generated warehouse floors (seeds 0..n-1)
  agv-fleet eval crossings [--n 2] [--cases ...] AGVs getting past each other: open floors
                                                 and one-lane doors and aisles (crossings.py)

--planners applies to every suite: each planner runs the same scenarios with the same seeds,
and the one table has a row per scenario and planner. Each writes DIR/eval_<suite>.csv (one
row a run) and DIR/eval_<suite>.json (rows, the table, and the command, commit, date and
machine it ran on), and prints the table. Every run is a real `agv-fleet run` (world + one
process per AGV), or with --in-process the same lockstep run with the world's core and every
AGV's brain in one process (tools/inprocess.py: the same summary, no Zenoh; for large suites).
"""
from __future__ import annotations

import csv
import dataclasses
import json
import math
import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import tomli_w
from agv_tools.slow_causes import combined
from agv_tools.text_table import aligned
from tqdm import tqdm

from agv_agent.kinds import MAP_KINDS

PAPER = ["paper-random", "paper-corridor", "paper-crossroad", "corridor-single-lane",
         "crossroad-single-lane"]
SUITES = ("paper", "tracker", "random", "dropout", "warehouse", "crossings")
# the built-in scenarios that join the crossings suite's single-lane category
SINGLE_LANE_BUILTINS = ("corridor-single-lane", "crossroad-single-lane")



@dataclass(frozen=True)
class Job:
    scenario: str                 # built-in name or path of a TOML file
    label: str                    # what the table groups by
    seed: int
    variant: str                  # planner / tracker setting under test
    planner: str | None = None
    tracker: str | None = None
    map: str | None = None
    category: str = ""            # crossings: "open" or "single-lane"


_TRACKER_LABEL = {"none": "direct", "mpc": "mpc"}   # how the paper table names a tracker


def _range(text: str) -> list[int]:
    a, _, b = text.partition("-")
    return list(range(int(a), int(b or a) + 1))


def add_arguments(parser) -> None:
    parser.add_argument("suite", choices=SUITES)
    parser.add_argument("--out", default="runs/eval", help="output folder (default runs/eval)")
    parser.add_argument("--seeds", default="0-4", help="seed range for paper/tracker (0-4)")
    parser.add_argument("--n", type=int, default=None,
                        help="random/dropout: number of random scenarios (50 / 10)")
    parser.add_argument("--agents", default="4-8",
                        help="random: AGVs per scenario (4-8); warehouse: fleet sizes (a-b)")
    parser.add_argument("--seed", type=int, default=0, help="random/dropout: suite seed")
    parser.add_argument("--map", dest="map_kind", choices=MAP_KINDS, default=None,
                        help="map for every run (default: the scenario's, camera)")
    parser.add_argument("--jobs", type=int, default=None,
                        help="runs at once (default: cores / 2, at least 1)")
    from agv_agent.planner.registry import choices_text

    parser.add_argument("--planners", default=None, metavar="A,B,...",
                        help=f"planners to compare on the same scenarios and seeds, from "
                             f"{choices_text()} (default: baseline,improved; dropout and "
                             f"tracker: improved)")
    parser.add_argument("--trackers", default=None,
                        help="paper: trackers to compare, e.g. none,mpc (default: the "
                             "scenario's, mpc)")
    from world_sim.crossings import CASES

    parser.add_argument("--cases", default=None, metavar="A,B,...",
                        help=f"crossings: the cases to run, from {', '.join(CASES)} and the "
                             f"built-ins {', '.join(SINGLE_LANE_BUILTINS)} (default: all)")
    parser.add_argument("--in-process", action="store_true",
                        help="run each lockstep fleet in one process (the world's core and "
                             "every AGV's brain, no Zenoh): the same summaries, faster")
    parser.add_argument("--causes", action="store_true",
                        help="with --in-process: where each run's time below full speed went, "
                             "by cause (as `trace --causes`), per category after the table")
    from agv_tools.cli import add_set_argument

    add_set_argument(parser)


def with_settings(jobs: list[Job], settings, out: Path) -> list[Job]:
    """`--set`: every scenario of the suite, changed, as a TOML file in DIR/scenarios_set."""
    if not settings:
        return jobs
    from world_sim.scenario import checked_settings, scenario_data

    folder = out / "scenarios_set"
    folder.mkdir(parents=True, exist_ok=True)
    paths: dict[str, str] = {}
    for sc in dict.fromkeys(j.scenario for j in jobs):
        data, _ = scenario_data(sc)
        path = folder / f"{Path(sc).stem}.toml"
        path.write_text(tomli_w.dumps(checked_settings(data, settings, Path(sc).stem)))
        paths[sc] = str(path)
    return [dataclasses.replace(j, scenario=paths[j.scenario]) for j in jobs]


@dataclass(frozen=True)
class Case:
    """One scenario and seed of a suite; every planner under test runs each case."""

    scenario: str                 # built-in name or path of a TOML file
    label: str
    seed: int
    category: str = ""            # crossings: "open" or "single-lane"


# the planners a suite compares when --planners is not given
DEFAULT_PLANNERS = {"dropout": ["improved"], "tracker": ["improved"],
                    "crossings": ["improved"]}


def planners_of(args) -> list[str]:
    """--planners, or the suite's default list. Raises PlannerConfigError on a name that is
    neither registered nor an importable module:Class."""
    from agv_agent.planner.registry import planner_class

    if getattr(args, "planners", None):
        planners = [p.strip() for p in args.planners.split(",")]
    else:
        planners = DEFAULT_PLANNERS.get(args.suite, ["baseline", "improved"])
    for p in planners:
        planner_class(p)
    return list(dict.fromkeys(planners))


def cases_for(args, out: Path) -> list[Case]:
    """The suite's scenarios and seeds, whatever the planners."""
    from world_sim.generate import random_pillars, with_dropouts

    if args.suite in ("paper", "tracker"):
        return [Case(sc, sc, seed) for sc in PAPER for seed in _range(args.seeds)]
    cases = []
    if args.suite == "crossings":
        from world_sim.crossings import CASES, SINGLE_LANE, crossings

        chosen = args.cases.split(",") if getattr(args, "cases", None) else None
        unknown = [c for c in chosen or () if c not in CASES and c not in SINGLE_LANE_BUILTINS]
        if unknown:
            from world_sim.scenario import ScenarioError

            raise ScenarioError(f"--cases: unknown case {unknown[0]!r}; choices: "
                                f"{', '.join([*CASES, *SINGLE_LANE_BUILTINS])}")
        n = args.n if args.n is not None else 2
        folder = out / "scenarios_crossings"
        folder.mkdir(parents=True, exist_ok=True)
        gen = [c for c in (chosen or CASES) if c in CASES]
        for name, category, data in crossings(n, args.seed, gen):
            path = folder / f"{data['name']}.toml"
            path.write_text(tomli_w.dumps(data))
            cases.append(Case(str(path), f"{category}: {name}", data["seed"], category))
        for name in (c for c in (chosen or SINGLE_LANE_BUILTINS) if c in SINGLE_LANE_BUILTINS):
            for seed in range(n):
                cases.append(Case(name, f"{SINGLE_LANE}: {name}", args.seed * 100 + seed,
                                  SINGLE_LANE))
        return cases
    if args.suite == "warehouse":
        from world_sim.warehouse import warehouse

        folder = out / "scenarios_warehouse"
        folder.mkdir(parents=True, exist_ok=True)
        for k in _range(args.agents):
            for seed in range(args.n if args.n is not None else 5):
                path = folder / f"warehouse-{k}-{seed}.toml"
                path.write_text(tomli_w.dumps(warehouse(k, seed)))
                cases.append(Case(str(path), f"warehouse {k} AGVs", seed))
        return cases
    n = args.n if args.n is not None else (50 if args.suite == "random" else 10)
    lo, hi = _range(args.agents)[0], _range(args.agents)[-1]
    folder = out / f"scenarios_{args.suite}"
    folder.mkdir(parents=True, exist_ok=True)
    import numpy as np

    rng = np.random.default_rng([args.seed, 3])
    for i in range(n):
        k = int(rng.integers(lo, hi + 1))
        data = random_pillars(args.seed * 1000 + i, k)
        if args.suite == "dropout":
            data = with_dropouts(data, args.seed * 1000 + i)
        path = folder / f"{data['name']}.toml"
        path.write_text(tomli_w.dumps(data))
        cases.append(Case(str(path), f"random {k} AGVs", data["seed"]))
    if args.suite == "dropout":
        import tomllib

        from world_sim.scenario import builtin_path

        for sc in PAPER:
            data = with_dropouts(tomllib.loads(builtin_path(sc).read_text()), args.seed)
            path = folder / f"{sc}+dropout.toml"
            path.write_text(tomli_w.dumps(data))
            cases.append(Case(str(path), sc, data.get("seed", 0)))
    return cases


def jobs_for(args, out: Path) -> list[Job]:
    """Every case of the suite with every planner (same scenarios, same seeds); the tracker
    suite and --trackers also cross them with trackers."""
    planners = planners_of(args)
    if args.suite == "tracker":
        variants = [(tr, "dwa+mpc" if tr == "mpc" else "dwa-direct") for tr in ("none", "mpc")]
        if len(planners) > 1:
            variants = [(tr, f"{{p}}+{name}") for tr, name in variants]
    elif getattr(args, "trackers", None) and args.suite == "paper":
        variants = [(tr, f"{{p}}+{_TRACKER_LABEL.get(tr, tr)}")
                    for tr in args.trackers.split(",")]
    else:
        variants = [(None, "{p}")]
    return [Job(c.scenario, c.label, c.seed, name.format(p=p), planner=p, tracker=tr,
                map=args.map_kind, category=c.category)
            for c in cases_for(args, out) for p in planners for tr, name in variants]


def load_scenario_checked(scenario: str, planners) -> None:
    """Fails (ScenarioError) before any run when a planner cannot take the scenario's
    [planner] table (a critic it does not have)."""
    from world_sim.scenario import load_scenario

    sc = load_scenario(scenario)
    for p in sorted(planners):
        sc.with_overrides(planner=p)


def run_job(job: Job, out: Path, index: int, in_process: bool = False, stop=None,
            causes: bool = False) -> dict:
    from world_sim.scenario import load_scenario

    sc = load_scenario(job.scenario).with_overrides(
        seed=job.seed, planner=job.planner, tracker=job.tracker, mapping=job.map)
    run_dir = out / "runs" / f"{index:04d}_{Path(job.scenario).stem}_{job.variant}_{job.seed}"
    if in_process:
        from agv_tools.inprocess import InProcessFleet

        run_dir.mkdir(parents=True, exist_ok=True)
        s = InProcessFleet(sc, causes=causes).run()
        (run_dir / "summary.json").write_text(json.dumps(s, indent=2) + "\n")
        code = 0
    else:
        from agv_tools.launcher import RunOptions, run_fleet

        opts = RunOptions(scenario_arg=job.scenario, out=run_dir,
                          ns=f"eval{os.getpid()}x{index}", seed=job.seed, planner=job.planner,
                          tracker=job.tracker, map=job.map, progress=False, quiet=True,
                          record=False)
        code, s = run_fleet(sc, opts, stop or threading.Event())
    row = {"scenario": job.label, "file": Path(job.scenario).stem, "variant": job.variant,
           "seed": job.seed, "exit": code, "dir": str(run_dir), "category": job.category}
    if s is not None:
        agents = s["agents"].values()
        row.update(
            success=s["success"], collisions=len(s["collisions"]),
            min_separation_m=s["min_separation_m"], makespan_s=s["makespan_s"],
            efficiency=s.get("efficiency"),
            path_length_m=round(sum(a["path_length_m"] for a in agents), 3),
            tracking_error_m=_mean(a["tracking_error_mean_m"] for a in agents),
            control_effort=round(sum(a["control_effort"] or 0 for a in agents), 4),
            end_reason=s["end_reason"])
        if causes:
            row.update(run_causes(s))
    return row


def run_causes(s: dict) -> dict:
    """A run's seconds below full speed by cause: summed over its AGVs, and of the AGV that
    arrived last (the one the makespan is)."""
    agents = s["agents"]
    fleet = combined(a.get("slow_causes", {}) for a in agents.values())
    last = max(agents.values(), key=lambda a: a["time_s"] if a["time_s"] is not None
               else math.inf)
    return {"slow_causes": fleet, "slow_causes_last": last.get("slow_causes", {})}


def causes_table(rows: list[dict], top: int = 4) -> list[dict]:
    """Per scenario and variant (and per category, as the table), the mean seconds per run
    below full speed by cause, of the AGV that arrived last (`last`) and of the whole fleet
    (`fleet`): each a total and its `top` largest causes."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        if "slow_causes" in r:
            groups.setdefault((r["scenario"], r["variant"]), []).append(r)
            if r.get("category"):
                groups.setdefault((f"{r['category']} (all)", r["variant"]), []).append(r)
    out = []
    for (name, variant), rs in sorted(groups.items(),
                                      key=lambda kv: (kv[0][0].endswith("(all)"), kv[0])):
        row = {"scenario": name, "variant": variant, "runs": len(rs)}
        for key, who in (("slow_causes_last", "last"), ("slow_causes", "fleet")):
            total: dict[str, float] = {}
            for r in rs:
                for why, sec in r[key].items():
                    total[why] = total.get(why, 0.0) + sec / len(rs)
            row[f"{who}_s"] = sum(total.values())
            row[who] = sorted(total.items(), key=lambda kv: -kv[1])[:top]
        out.append(row)
    return out


def causes_lines(rows: list[dict], top: int = 4) -> list[str]:
    """causes_table as text, a line per scenario (or category) and variant."""
    return [f"{t['scenario']} {t['variant']} ({t['runs']} runs) - " + "; ".join(
        f"{who} {t[key + '_s']:.1f} s: " + ", ".join(f"{why} {sec:.1f}" for why, sec in t[key])
        for key, who in (("last", "last AGV"), ("fleet", "fleet")))
        for t in causes_table(rows, top)]


def _mean(xs):
    xs = [x for x in xs if x is not None]
    return round(sum(xs) / len(xs), 5) if xs else None


def table(rows: list[dict]) -> list[dict]:
    """One row per scenario and variant; with categories (crossings), one more per category
    and variant over all its runs."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["variant"]), []).append(r)
    cats: dict[tuple, list[dict]] = {}
    for r in rows:
        if r.get("category"):
            cats.setdefault((f"{r['category']} (all)", r["variant"]), []).append(r)
    out = []
    for (scenario, variant), rs in [*sorted(groups.items()), *sorted(cats.items())]:
        ok = [r for r in rs if "success" in r]
        seps = [r["min_separation_m"] for r in ok if r["min_separation_m"] is not None]
        spans = [r["makespan_s"] for r in ok if r["makespan_s"] is not None]
        # efficiency = makespan / its lower bound (>= 1): the worst is the largest
        effs = [r["efficiency"] for r in ok if r.get("efficiency") is not None]
        out.append({
            "scenario": scenario, "variant": variant, "runs": len(rs),
            "success_rate": round(sum(r["success"] for r in ok) / max(1, len(rs)), 3),
            "collisions": sum(r["collisions"] for r in ok),
            "min_separation_m": round(min(seps), 3) if seps else None,
            "makespan_s_mean": round(sum(spans) / len(spans), 2) if spans else None,
            "efficiency_mean": round(sum(effs) / len(effs), 3) if effs else None,
            "efficiency_worst": round(max(effs), 3) if effs else None,
            "path_length_m_mean": _mean(r["path_length_m"] for r in ok),
            "tracking_error_m_mean": _mean(r["tracking_error_m"] for r in ok),
            "control_effort_mean": _mean(r["control_effort"] for r in ok),
            "failed_runs": len(rs) - len(ok),
        })
    return out


def print_table(rows: list[dict], stream=sys.stdout) -> None:
    cols = ["scenario", "variant", "runs", "success_rate", "collisions", "min_separation_m",
            "makespan_s_mean", "efficiency_mean", "efficiency_worst", "path_length_m_mean",
            "tracking_error_m_mean",
            "control_effort_mean"]
    for line in aligned([cols] + [[str(r[c]) for c in cols] for r in rows]):
        print(line, file=stream)


def main(args) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    from agv_agent.planner.registry import PlannerConfigError
    from world_sim.scenario import ScenarioError

    try:
        jobs = with_settings(jobs_for(args, out), args.set, out)
        for sc in dict.fromkeys(j.scenario for j in jobs):   # each planner takes each scenario
            load_scenario_checked(sc, {j.planner for j in jobs if j.scenario == sc})
    except PlannerConfigError as exc:
        print(f"error: --planners: {exc.message}", file=sys.stderr)
        return 2
    except ScenarioError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    in_process = getattr(args, "in_process", False)
    causes = getattr(args, "causes", False)
    if causes and not in_process:
        print("error: --causes needs --in-process (it reads every AGV's choices as it runs)",
              file=sys.stderr)
        return 2
    # a fleet run is mostly its own processes' work: half the cores keeps the box responsive;
    # an in-process run is one busy process, one per core
    n_jobs = args.jobs or max(1, (os.cpu_count() or 2) // (1 if in_process else 2))
    rows = []
    if in_process:
        import multiprocessing

        from agv_agent.lifeline import watch_parent

        # spawn: a Zenoh session (the runs open none, but their imports may) hangs after fork;
        # the workers end with this process, however it ends
        pool = ProcessPoolExecutor(max_workers=n_jobs,
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=watch_parent, initargs=(os.getpid(),))
    else:
        pool = ThreadPoolExecutor(max_workers=n_jobs)
    stop = None if in_process else threading.Event()   # Ctrl-C ends the running fleets too
    try:
        futures = {pool.submit(run_job, j, out, i, in_process, stop, causes): j
                   for i, j in enumerate(jobs)}
        with tqdm(total=len(jobs), desc=f"eval {args.suite}", unit="run",
                  file=sys.stderr) as bar:
            for f in as_completed(futures):
                rows.append(f.result())
                bar.update(1)
                bar.set_postfix(ok=sum(bool(r.get("success")) for r in rows))
    except KeyboardInterrupt:
        print("\ninterrupted: stopping the runs", file=sys.stderr)
        if stop is not None:
            stop.set()
        pool.shutdown(wait=True, cancel_futures=True)
        return 130
    pool.shutdown()
    rows.sort(key=lambda r: (r["scenario"], r["variant"], r["seed"]))
    summary = table(rows)
    keys = sorted({k for r in rows for k in r})
    with open(out / f"eval_{args.suite}.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows({k: json.dumps(v) if isinstance(v, dict) else v for k, v in r.items()}
                    for r in rows)
    from agv_tools.provenance import provenance

    (out / f"eval_{args.suite}.json").write_text(json.dumps(
        {"suite": args.suite, "provenance": provenance(), "in_process": in_process,
         "table": summary, "runs": rows}, indent=2) + "\n")
    print_table(summary)
    if causes:
        print("\nwhere the time below full speed went (mean s per run, largest causes):")
        for line in causes_lines(rows):
            print("  " + line)
    print(f"files: {out / f'eval_{args.suite}.csv'}, {out / f'eval_{args.suite}.json'}")
    return 0 if all(r["exit"] == 0 for r in rows) else 1
