"""`agv-fleet eval crossings` with real processes: a world and one process per AGV over Zenoh on
loopback, for a small subset of the suite, and the same table as the in-process runs."""
from __future__ import annotations

import json

from fleet import run

CASES = "corridor,door-1"    # one open case where AGVs pass, one where somebody must wait


def test_eval_crossings_with_real_processes_passes_and_reports_efficiency(tmp_path):
    p = run("eval", "crossings", "--n", "1", "--cases", CASES, "--map", "prior", "--jobs", "1",
            "--out", str(tmp_path), timeout=900)
    assert p.returncode == 0, f"{p.stdout}\n{p.stderr}"
    data = json.loads((tmp_path / "eval_crossings.json").read_text())
    assert data["provenance"]["command"].startswith("agv-fleet eval crossings")
    runs = data["runs"]
    assert {r["category"] for r in runs} == {"open", "single-lane"}
    for r in runs:
        assert r["success"] and r["collisions"] == 0, r
    rows = {t["scenario"]: t for t in data["table"]}
    open_row, lane_row = rows["open (all)"], rows["single-lane (all)"]
    assert open_row["efficiency_worst"] <= 1.5, open_row
    assert lane_row["efficiency_worst"] <= 3.5, lane_row
    assert "efficiency_mean" in p.stdout and "efficiency_worst" in p.stdout
