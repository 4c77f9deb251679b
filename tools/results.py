"""Render the committed result files into the docs.

  agv-fleet results            rewrite every results block of README.md and docs/benchmarks.md
  agv-fleet results --check    exit 1 when a block differs from what its file renders

A block is the text between `<!-- results:NAME -->` and `<!-- /results:NAME -->` (or
`results:NAME:totals`, a row per planner over each category or the whole suite;
`results:NAME:causes`, where the time below full speed went, of an `eval --causes`); NAME is the
result file `docs/results/NAME.json`, written by `agv-fleet eval ... --out DIR` (its
`eval_<suite>.json`, copied under a name of its own by `make results`). Each table is followed
by the line naming the command, commit, date and machine the file came from, and by the runs
that failed, per planner, read from the file's rows.
"""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

from agv_tools.text_table import cell

DEFAULT_DIR = Path("docs/results")
DEFAULT_TARGETS = (Path("README.md"), Path("docs/benchmarks.md"))
_BLOCK = re.compile(r"(<!-- results:(?P<tag>(?P<name>[\w.-]+)(?::(?P<view>\w+))?) -->\n)"
                    r"(?P<body>.*?)(<!-- /results:(?P=tag) -->)", re.S)
VIEWS = ("scenarios", "totals", "causes")   # a row per scenario and planner; per category
#   (or suite); where the time below full speed went (an `eval --causes` file)

HEADER = ("scenario", "planner", "success", "collisions", "min sep m", "makespan s",
          "efficiency mean / worst", "path m")


class ResultsError(ValueError):
    """A result file or a block that cannot be rendered; str() names the file."""


def _row(t: dict) -> list[str]:
    """A table row of an eval result: efficiency is makespan / its lower bound (1 is best)."""
    ok = round(t["success_rate"] * t["runs"])
    return [t["scenario"], t["variant"], f"{ok}/{t['runs']}", str(t["collisions"]),
            cell(t["min_separation_m"], ".3f"), cell(t["makespan_s_mean"], ".1f"),
            f"{cell(t['efficiency_mean'], '.2f')} / {cell(t['efficiency_worst'], '.2f')}",
            cell(t["path_length_m_mean"], ".1f")]


def failures(runs: list[dict]) -> list[str]:
    """One line per planner whose runs failed: where it touched (a collision) and where it did
    not arrive in time (stuck: a deadlock or a stall), scenario by scenario with the seeds."""
    by_variant: dict[str, dict[str, dict[str, list]]] = {}
    for r in runs:
        if r.get("success"):
            continue
        if "success" not in r:
            kind = f"did not run (exit {r.get('exit')})"
        elif r.get("collisions"):
            kind = "touches"
        else:
            kind = "stuck"
        by_variant.setdefault(r["variant"], {}).setdefault(kind, {}) \
            .setdefault(r["scenario"], []).append(r)
    lines = []
    for variant, kinds in sorted(by_variant.items()):
        parts = []
        for kind in ("touches", "stuck", *sorted(k for k in kinds if k.startswith("did not"))):
            if kind not in kinds:
                continue
            where = []
            for scenario, rs in sorted(kinds[kind].items()):
                seeds = ", ".join(str(r["seed"]) for r in sorted(rs, key=lambda r: r["seed"]))
                extra = ""
                if kind == "touches":
                    n = sum(r["collisions"] for r in rs)
                    seps = [r["min_separation_m"] for r in rs
                            if r.get("min_separation_m") is not None]
                    # a collision may be with an obstacle: the AGV gap says only if two met
                    overlap = f", AGVs overlap {-min(seps):.3f} m" if seps and min(seps) < 0 \
                        else ""
                    extra = f": {n} collision{'s' if n != 1 else ''}{overlap}"
                where.append(f"{scenario} (seed{'s' if len(rs) > 1 else ''} {seeds}{extra})")
            label = {"touches": "touches in", "stuck": "stuck (not all arrived) in"}.get(
                kind, f"{kind} in")
            parts.append(f"{label} {'; '.join(where)}")
        lines.append(f"- **{variant}** {'; '.join(parts)}.")
    return lines


def provenance_line(prov: dict, source: str = "") -> str:
    """The command and machine of a result file, on one line. Its commit and date stay in the
    file (`source`): the rendered text names the project, not the moment it was measured."""
    m = prov.get("machine") or {}
    machine = f"{m.get('system', '?')} {m.get('machine', '?')}, {m.get('cpus', '?')} CPUs, " \
              f"Python {m.get('python', '?')}"
    where = f" · `{source}` (commit, date)" if source else ""
    return f"<sub>`{prov.get('command', '?')}` · {machine}{where}</sub>"


def totals(runs: list[dict], suite: str) -> list[dict]:
    """The table over whole categories (crossings: open, single-lane) or the whole suite, a row
    per planner, aggregated as the eval aggregates its scenarios."""
    from agv_tools.evaluate import table

    scenarios = {r["scenario"] for r in runs}
    whole = scenarios.pop() if len(scenarios) == 1 else f"{suite} (all)"
    return table([{**r, "scenario": r.get("category") or whole, "category": ""} for r in runs])


def render_bench(data: dict, source: str) -> str:
    """A benchmark's JSON (what `agv-fleet bench NAME` prints) as one line of its scalar
    results, and its provenance line."""
    items = [(k, v) for k, v in data.items()
             if k != "provenance" and isinstance(v, (int, float, str)) and not isinstance(v, bool)]
    if not items:
        raise ResultsError(f"{source}: no scalar results to show")
    text = " · ".join(f"`{k}` {format(v, '.4g') if isinstance(v, float) else v}"
                      for k, v in items)
    return f"{text}\n\n{provenance_line(data['provenance'], source)}\n"


def render(data: dict, source: str = "<result>", view: str = "scenarios") -> str:
    """A result file (an eval's JSON) as a markdown table, its provenance line and its
    failures."""
    if "table" not in data and "provenance" in data and view == "scenarios":
        return render_bench(data, source)
    if view not in VIEWS:
        raise ResultsError(f"{source}: no view {view!r} (one of {', '.join(VIEWS)})")
    if view == "causes":
        return render_causes(data, source)
    try:
        table, prov, runs = data["table"], data["provenance"], data.get("runs", [])
        if view == "totals":
            table = totals(runs, data.get("suite", "suite"))
        # the tracker suite compares trackers: its variants are trackers, and what a tracker
        # changes is the input effort and the tracking error
        tracker = data.get("suite") == "tracker"
        head = [*HEADER, "Σ‖Δu‖²", "tracking error m"] if tracker else list(HEADER)
        if tracker:
            head[1] = "tracker"
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for t in table:
            cells = _row(t) + ([cell(t.get("control_effort_mean"), ".2f"),
                                cell(t.get("tracking_error_m_mean"), ".4f")] if tracker else [])
            lines.append("| " + " | ".join(cells) + " |")
    except (KeyError, TypeError, ValueError) as exc:
        raise ResultsError(f"{source}: not an eval result file ({type(exc).__name__}: {exc}); "
                           "write one with `agv-fleet eval SUITE --out DIR`") from None
    lines += ["", provenance_line(prov, source)]
    fails = failures(runs)
    if fails:
        lines += ["", "Runs that failed:", *fails]
    return "\n".join(lines) + "\n"


def render_causes(data: dict, source: str) -> str:
    """An `eval --in-process --causes` result as a table of where the time below full speed
    went: per scenario, category and planner, the mean seconds per run of the AGV that
    arrived last and of the whole fleet, each with its largest causes."""
    from agv_tools.evaluate import causes_table

    rows = causes_table(data.get("runs", []), top=3)
    if not rows or "provenance" not in data:
        raise ResultsError(f"{source}: no causes in its runs (write it with "
                           "`agv-fleet eval SUITE --in-process --causes --out DIR`)")
    lines = ["| scenario | planner | runs | last AGV s | its largest causes | fleet s | "
             "its largest causes |", "|" + "---|" * 7]
    for t in rows:
        causes = {k: ", ".join(f"{why} {sec:.1f}" for why, sec in t[k]) for k in ("last", "fleet")}
        lines.append(f"| {t['scenario']} | {t['variant']} | {t['runs']} | {t['last_s']:.1f} | "
                     f"{causes['last']} | {t['fleet_s']:.1f} | {causes['fleet']} |")
    lines += ["", provenance_line(data["provenance"], source)]
    return "\n".join(lines) + "\n"


def load(results_dir: Path, name: str) -> dict:
    path = results_dir / f"{name}.json"
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ResultsError(f"{path}: no such result file (`make results` writes it)") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ResultsError(f"{path}: cannot read: {exc}") from None


def _shown(path: Path) -> str:
    """A result file's path as the docs name it: from the project's root when inside it (the
    rendered text must not depend on where the command ran)."""
    root = Path(__file__).resolve().parents[1]
    try:
        return str(Path(path).resolve().relative_to(root))
    except ValueError:
        return str(path)


def rendered(text: str, results_dir: Path, source: str = "<doc>") -> str:
    """`text` with every results block replaced by what its file renders."""
    def block(m: re.Match) -> str:
        name = m["name"]
        body = render(load(results_dir, name), _shown(results_dir / f"{name}.json"),
                      m["view"] or "scenarios")
        return f"{m.group(1)}{body}{m.group(6)}"

    return _BLOCK.sub(block, text)


def add_arguments(parser) -> None:
    parser.add_argument("files", nargs="*", type=Path,
                        help="markdown files with results blocks (default: README.md "
                             "docs/benchmarks.md)")
    parser.add_argument("--dir", type=Path, default=DEFAULT_DIR,
                        help="folder of the result files (default docs/results)")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 when a block is not what its file renders")


def main(args) -> int:
    files = args.files or list(DEFAULT_TARGETS)
    stale = []
    for path in files:
        try:
            text = path.read_text()
        except OSError as exc:
            print(f"error: {path}: cannot read: {exc}", file=sys.stderr)
            return 2
        try:
            new = rendered(text, args.dir, str(path))
        except ResultsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if new == text:
            continue
        stale.append(path)
        if not args.check:
            path.write_text(new)
            print(f"rendered {path}")
    if args.check and stale:
        print(f"error: results blocks out of date in {', '.join(map(str, stale))}: run "
              "`agv-fleet results` (or `make results` to rerun the suites)", file=sys.stderr)
        return 1
    return 0
