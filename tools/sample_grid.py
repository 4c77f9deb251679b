"""One cycle's DWA samples as a (v, w) table: what each scored, what cut the others.

`agv-fleet trace --samples` prints it under a cycle. Rows are turn rates (left turns on top),
columns speeds; an admissible sample shows a critic's term (or the total) times the number of
admissible samples, as the pull line counts (its mean is then the critic's weight); a cut
sample shows the letter
of the first constraint that cut it; the sample driven is in brackets. It is what shows a
stalemate: beside a door post, every driving sample's dist near 0 and the turns on the spot
near 5, so dist outweighs heading and the AGV creeps.

Pure: from a Plan's `samples`, `choice` and `cuts` (kept when the brain is asked for scores).
"""
from __future__ import annotations

import numpy as np

TOTAL = "total"       # the sum of every critic's term: what the DWA ranked by


def grid(plan, critic: str = TOTAL) -> dict | None:
    """The JSON-able table of one plan: per sample its (v, w), the critic's value (None where
    cut, or where the cycle had no admissible sample), the constraint that cut it (None if
    none), and which sample was driven and by what rule. None for a plan without samples (a
    held plan, a rule's stop). Raises KeyError naming the critics when `critic` is not one."""
    if plan.samples is None:
        return None
    s = len(plan.samples)
    choice = plan.choice
    cut = [None] * s
    for name, mask in (plan.cuts or {}).items():
        for i in np.flatnonzero(mask):
            if cut[i] is None:
                cut[i] = name
    value = [None] * s
    if choice is not None:
        if critic != TOTAL and critic not in choice.terms:
            raise KeyError(f"no critic {critic!r} among this planner's scores "
                           f"(it has {', '.join([TOTAL, *choice.terms])})")
        terms = choice.terms.values() if critic == TOTAL else [choice.terms[critic]]
        n = int(np.count_nonzero(choice.admissible))
        total = n * sum(np.asarray(t, float) for t in terms)
        value = [round(float(total[i]), 3) if choice.admissible[i] else None for i in range(s)]
    return {"critic": critic,
            "v": [round(float(x), 3) for x in plan.samples[:, 0]],
            "w": [round(float(x), 3) for x in plan.samples[:, 1]],
            "value": value, "cut": cut,
            "chosen": None if choice is None else int(choice.index),
            "by": None if choice is None else choice.by}


def letters(names) -> dict[str, str]:
    """A letter per constraint name: its first letter not already taken, else the next free
    one of the alphabet (admissible -> a, agv_reach -> g, sinking -> s)."""
    out: dict[str, str] = {}
    for name in names:
        free = [c for c in name.lower() if c.isalpha() and c not in out.values()]
        out[name] = free[0] if free else next(
            c for c in "abcdefghijklmnopqrstuvwxyz" if c not in out.values())
    return out


def lines(g: dict) -> list[str]:
    """The table as text: a header of speeds, a row per turn rate, and a legend."""
    vs = sorted(set(g["v"]))
    ws = sorted(set(g["w"]), reverse=True)
    col = {v: j for j, v in enumerate(vs)}
    row = {w: i for i, w in enumerate(ws)}
    names = list(dict.fromkeys(c for c in g["cut"] if c is not None))
    mark = letters(names)
    cells = [["      -" for _ in vs] for _ in ws]
    for i, (v, w) in enumerate(zip(g["v"], g["w"], strict=True)):
        if g["cut"][i] is not None:
            text = f"{mark[g['cut'][i]]:>4} "
        elif g["value"][i] is not None:
            text = f"{g['value'][i]:5.2f}"
        else:
            text = "  ?  "
        cells[row[w]][col[v]] = f"[{text}]" if i == g["chosen"] else f" {text} "
    out = [f"  w \\ v {''.join(f'{v:7.3f}' for v in vs)}"]
    out += [f"  {w:+6.2f}{''.join(r)}" for w, r in zip(ws, cells, strict=True)]
    what = "the total score" if g["critic"] == TOTAL else f"the {g['critic']} term"
    vals = [x for x in g["value"] if x is not None]
    legend = f"  values: {what} x {len(vals)} admissible"
    if vals:
        legend += f" (mean {sum(vals) / len(vals):.2f}: the " + (
            "weights' sum)" if g["critic"] == TOTAL else "weight)")
    if g["chosen"] is not None:
        legend += f"; [ ] = the sample driven (by {g['by']})"
    if names:
        legend += "; cut: " + ", ".join(f"{mark[n]} = {n}" for n in names)
    return out + [legend]
