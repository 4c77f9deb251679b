"""Compare two evaluations run by run: did a change make the fleet faster on these floors?

  agv-fleet compare BASE NEW                       the same planner before and after a change
  agv-fleet compare RESULT --variants orca,improved  two planners of one evaluation
  agv-fleet compare BASE NEW --json                one JSON object

BASE and NEW are `eval_<suite>.json` files (or the folders `agv-fleet eval --out` wrote them
to). Crowded lockstep runs are chaotic: a change can speed one floor up by a third and slow
the next one down as much, and two tables of means hide which. This pairs the runs (the same
scenario file and seed; the same planner, or the two `--variants`) and, per category and
over all, counts the runs that got faster, slower or stayed within `--same` of their
efficiency, gives the mean efficiency before and after over the runs that arrived in both,
the median of the paired ratios new / base, and the p-value of a Wilcoxon signed-rank test on
the paired efficiencies (scipy): small when most floors moved the same way, near 1 when the
change only reshuffled them. Runs that failed on either side are listed, not averaged, and
the runs that moved most follow.
"""
from __future__ import annotations

import json
import math
import statistics
import sys
from pathlib import Path

from agv_tools.text_table import aligned, cell
from scipy.stats import wilcoxon

MIN_TEST_RUNS = 6          # fewer paired differences than this give no p-value worth printing


class CompareError(ValueError):
    """An input that cannot be compared; str() names the file and what to do."""


def load_runs(path: Path) -> tuple[Path, list[dict]]:
    """The runs of an eval result file, or of the one `eval_*.json` in a folder."""
    path = Path(path)
    if path.is_dir():
        found = sorted(path.glob("eval_*.json"))
        if len(found) != 1:
            names = ", ".join(p.name for p in found) or "none"
            raise CompareError(f"{path}: need one eval_<suite>.json in the folder, found "
                               f"{names}; name the file")
        path = found[0]
    try:
        data = json.loads(path.read_text())
    except OSError as exc:
        raise CompareError(f"{path}: cannot read: {exc.strerror or exc}") from None
    except json.JSONDecodeError as exc:
        raise CompareError(f"{path}: not JSON ({exc.msg}, line {exc.lineno})") from None
    runs = data.get("runs") if isinstance(data, dict) else None
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        raise CompareError(f"{path}: no 'runs' list: not an `agv-fleet eval` result file")
    for i, r in enumerate(runs):
        missing = [k for k in ("scenario", "variant", "seed") if k not in r]
        if missing:
            raise CompareError(f"{path}: runs[{i}] has no {', '.join(missing)}")
    return path, runs


def _key(r: dict) -> tuple[str, str]:
    return (str(r.get("file") or r["scenario"]), str(r["seed"]))


def _group(r: dict) -> str:
    return r.get("category") or r["scenario"]


def _arrived(r: dict) -> bool:
    return bool(r.get("success")) and r.get("efficiency") is not None


def pair(base: list[dict], new: list[dict], variants: tuple[str, str] | None = None):
    """[(base run, new run)] of the same floor and seed, and the runs left unpaired, counted
    by side and planner ({"base orca": 50}). With `variants` (a, b): a's runs of `base`
    against b's of `new`; else the same planner."""
    def index(runs, variant):
        out = {}
        for r in runs:
            if variant is None or r["variant"] == variant:
                out[(*_key(r), "" if variant else r["variant"])] = r
        return out
    a, b = index(base, variants and variants[0]), index(new, variants and variants[1])
    keys = [k for k in a if k in b]
    alone: dict[str, int] = {}
    for side, runs, other in (("base", a, b), ("new", b, a)):
        for k, r in runs.items():
            if k not in other:
                name = f"{side} {r['variant']}"
                alone[name] = alone.get(name, 0) + 1
    return [(a[k], b[k]) for k in keys], alone


def summarise(pairs: list[tuple[dict, dict]], same: float = 0.01) -> dict:
    """Counts, means, median ratio and the signed-rank p-value of paired runs."""
    both = [(b, n) for b, n in pairs if _arrived(b) and _arrived(n)]
    diffs = [n["efficiency"] - b["efficiency"] for b, n in both]
    out = {
        "runs": len(pairs),
        "faster": sum(d < -same for d in diffs),
        "slower": sum(d > same for d in diffs),
        "same": sum(abs(d) <= same for d in diffs),
        "failed_base_only": sum(not _arrived(b) and _arrived(n) for b, n in pairs),
        "failed_new_only": sum(_arrived(b) and not _arrived(n) for b, n in pairs),
        "failed_both": sum(not _arrived(b) and not _arrived(n) for b, n in pairs),
        "efficiency_base": None, "efficiency_new": None, "median_ratio": None, "p_value": None,
    }
    if both:
        out["efficiency_base"] = round(statistics.fmean(b["efficiency"] for b, _ in both), 3)
        out["efficiency_new"] = round(statistics.fmean(n["efficiency"] for _, n in both), 3)
        out["median_ratio"] = round(statistics.median(
            n["efficiency"] / b["efficiency"] for b, n in both), 3)
    moved = [d for d in diffs if d != 0.0]
    if len(moved) >= MIN_TEST_RUNS:
        out["p_value"] = round(float(wilcoxon(moved).pvalue), 4)
    return out


def compare(base: list[dict], new: list[dict], variants: tuple[str, str] | None = None,
            same: float = 0.01, top: int = 5) -> dict:
    """The whole comparison: per group (category, else scenario), over all, the failures and
    the `top` runs that moved most (by the ratio of efficiencies)."""
    pairs, unpaired = pair(base, new, variants)
    groups: dict[str, list] = {}
    for b, n in pairs:
        groups.setdefault(_group(b), []).append((b, n))
    failed = [{"file": _key(b)[0], "seed": b["seed"], "variant": [b["variant"], n["variant"]],
               "base": "arrived" if _arrived(b) else b.get("end_reason") or "failed",
               "new": "arrived" if _arrived(n) else n.get("end_reason") or "failed"}
              for b, n in pairs if not (_arrived(b) and _arrived(n))]
    both = [(b, n) for b, n in pairs if _arrived(b) and _arrived(n)]
    both.sort(key=lambda p: -abs(math.log(p[1]["efficiency"] / p[0]["efficiency"])))
    moved = [{"file": _key(b)[0], "seed": b["seed"], "base": b["efficiency"],
              "new": n["efficiency"]} for b, n in both[:top]]
    return {"paired": len(pairs), "unpaired": unpaired, "same_within": same,
            "groups": {g: summarise(p, same) for g, p in sorted(groups.items())},
            "all": summarise(pairs, same), "failed": failed, "moved_most": moved}


def render(result: dict, title: str) -> str:
    rows = [("category", "runs", "faster", "slower", "same", "failed base/new",
             "efficiency base -> new", "median ratio", "wilcoxon p")]
    for name, s in [*result["groups"].items(), ("all", result["all"])]:
        rows.append((name, str(s["runs"]), str(s["faster"]), str(s["slower"]), str(s["same"]),
                     f"{s['failed_base_only'] + s['failed_both']}/"
                     f"{s['failed_new_only'] + s['failed_both']}",
                     f"{cell(s['efficiency_base'], '.3f')} -> {cell(s['efficiency_new'], '.3f')}",
                     cell(s["median_ratio"], ".3f"), cell(s["p_value"], ".3g")))
    lines = [title, ""] + [line.rstrip() for line in aligned(rows)]
    if result["unpaired"]:
        alone = ", ".join(f"{n} of {k}" for k, n in sorted(result["unpaired"].items()))
        lines.append(f"\nleft out, with no partner of the same floor, seed and planner: "
                     f"{alone}")
    if result["failed"]:
        lines.append("\nfailed on one side or both:")
        lines += [f"  {f['file']} seed {f['seed']}: {f['base']} -> {f['new']}"
                  for f in result["failed"]]
    if result["moved_most"]:
        lines.append("\nmoved most:")
        lines += [f"  {m['file']} seed {m['seed']}: {m['base']:.2f} -> {m['new']:.2f} "
                  f"({100.0 * (m['new'] / m['base'] - 1.0):+.0f} %)" for m in result["moved_most"]]
    return "\n".join(lines)


def add_arguments(p) -> None:
    p.add_argument("base", type=Path, help="eval_<suite>.json, or the folder holding it")
    p.add_argument("new", type=Path, nargs="?",
                   help="the other result (default: BASE again, with --variants)")
    p.add_argument("--variants", metavar="A,B",
                   help="compare planner A's runs (of BASE) with planner B's (of NEW)")
    p.add_argument("--same", type=float, default=0.01,
                   help="efficiencies this close count as the same (default 0.01)")
    p.add_argument("--top", type=int, default=5, help="list this many runs that moved most")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def main(args) -> int:
    variants = None
    if args.variants:
        variants = tuple(v.strip() for v in args.variants.split(","))
        if len(variants) != 2 or not all(variants):
            print(f"error: --variants takes two planners, A,B; got {args.variants!r}",
                  file=sys.stderr)
            return 2
    elif args.new is None:
        print("error: give NEW, or --variants A,B to compare two planners of BASE",
              file=sys.stderr)
        return 2
    try:
        base_path, base = load_runs(args.base)
        new_path, new = (base_path, base) if args.new is None else load_runs(args.new)
    except CompareError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    result = compare(base, new, variants, args.same, args.top)
    if result["paired"] == 0:
        have = sorted({r["variant"] for r in base} | {r["variant"] for r in new})
        print(f"error: no run of {base_path} has a partner in {new_path} (the same floor and "
              f"seed{'' if variants else ' and planner'}); planners there: {', '.join(have)}",
              file=sys.stderr)
        return 2
    result["base"], result["new"] = str(base_path), str(new_path)
    if variants:
        result["variants"] = list(variants)
    if args.json:
        print(json.dumps(result))
    else:
        what = f" ({variants[0]} -> {variants[1]})" if variants else ""
        print(render(result, f"{base_path} -> {new_path}{what}: {result['paired']} runs paired"))
    return 0
