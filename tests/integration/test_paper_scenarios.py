"""The paper's claims with the full default stack (improved DWA, MPC, camera maps), with real
processes: the single-lane corridor and crossroad end with success and no collision, and so
does the random field of figure 3. `agv-fleet trace` re-runs an AGV of the corridor run from
the log and reproduces its commands exactly."""
import json
import re

import pytest
from fleet import run, run_fleet

pytestmark = pytest.mark.integration


def assert_succeeded(s: dict) -> None:
    assert s["planner"] == "improved"
    assert s["collisions"] == [], s["collisions"]
    assert s["success"], {i: (a["reached"], a["time_s"]) for i, a in s["agents"].items()}
    assert s["min_separation_m"] > 0


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    out = tmp_path_factory.mktemp("corridor")
    return out, run_fleet("corridor-single-lane", out)


@pytest.mark.parametrize("scenario", ["crossroad-single-lane", "paper-random"])
def test_improved_planner_succeeds_without_collision(tmp_path, scenario):
    assert_succeeded(run_fleet(scenario, tmp_path))


def test_improved_planner_succeeds_in_the_single_lane_corridor(corridor):
    assert_succeeded(corridor[1])


def test_single_lane_corridor_makes_the_lower_priority_agv_give_way(corridor):
    s = corridor[1]
    # agv2 has the lower priority: it must spend time yielding or retreating, agv1 must not
    low = s["agents"]["agv2"]["modes"]
    high = s["agents"]["agv1"]["modes"]
    assert low.get("retreating", 0) + low.get("yielding", 0) > 0, low
    assert high.get("retreating", 0) == 0, high


def test_trace_reproduces_the_run_and_names_whom_the_agv_gives_way_to(corridor):
    out, s = corridor
    p = run("trace", str(out), "--agent", "agv2", "--json", "--every", "0.1")
    assert p.returncode == 0, p.stderr
    *cycles, last = [json.loads(line) for line in p.stdout.splitlines()]
    check = last["check"]
    assert check["first_divergence_tick"] is None, check
    assert check["exact"] == check["commands"] >= 0.9 * s["sim_time_s"] * 10
    ages = [c["path_age_s"] for c in cycles]     # the path under the aim, rebuilt now and then
    assert all(a is not None and a >= 0 for a in ages) and min(ages) == 0 < max(ages)
    # which critics moved it off the heading's pick, on every cycle the DWA chose a sample
    pulls = [c["pull"] for c in cycles if c["pull"] is not None]
    assert len(pulls) > 0.5 * len(cycles)
    assert any(not p["same"] and p["terms"].get("heading", 0) < 0 for p in pulls)
    gives_way = [c for c in cycles if c["mode"] in ("retreating", "yielding")]
    assert gives_way and all(c["rules"].get("retreat_from", {}).get("id") == "agv1"
                             or "agv1" in c["rules"].get("yield_at_crossing_to", {})
                             for c in gives_way), gives_way[:3]


def test_trace_causes_account_for_the_agvs_slow_time(corridor):
    out, s = corridor
    p = run("trace", str(out), "--agent", "agv2", "--causes", "--json")
    assert p.returncode == 0, p.stderr
    result = json.loads(p.stdout.splitlines()[0])
    # the seconds below full speed are the summary's slow_s (commanded vs actual speed: the
    # command leads by a cycle), and the lower AGV of the single lane lost time to the rules
    assert result["slow_s"] == pytest.approx(s["agents"]["agv2"]["slow_s"], abs=0.5)
    assert sum(result["causes"].values()) == pytest.approx(result["slow_s"], abs=0.02)
    assert any(k.startswith("rules: ") for k in result["causes"]), result
    assert result["check"]["first_divergence_tick"] is None
    # without --agent: every AGV of the run, then the fleet's sum
    p = run("trace", str(out), "--causes")
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert [ln.split(":")[0] for ln in lines] == ["agv1", "agv2", "fleet"], lines


def test_trace_samples_show_each_cycles_table_of_scores_and_cuts(corridor):
    out, _ = corridor
    p = run("trace", str(out), "--agent", "agv2", "--json", "--from", "4", "--to", "8",
            "--every", "1", "--samples", "dist")
    assert p.returncode == 0, p.stderr
    *cycles, last = [json.loads(line) for line in p.stdout.splitlines()]
    assert last["check"]["first_divergence_tick"] is None      # asking for it changes nothing
    tables = [c["samples"] for c in cycles if c["samples"] is not None]
    assert tables and all(c["planned"] for c in cycles if c["samples"] is not None)
    for c, g in ((c, c["samples"]) for c in cycles if c["samples"] is not None):
        n = c["admissible"][1]
        assert len(g["v"]) == len(g["w"]) == len(g["cut"]) == n and g["critic"] == "dist"
        # what the cycle line counts as cut is what the table says cut each sample
        assert sum(x is not None for x in g["cut"]) == n - c["admissible"][0]
        assert {x for x in g["cut"] if x is not None} <= set(c["cut"])
    # a cycle the DWA chose a sample in (turning on the spot is a rule's, without samples)
    t = str(next(c["t"] for c in cycles if c["samples"] and c["samples"]["chosen"] is not None))
    text = run("trace", str(out), "--agent", "agv2", "--from", t, "--to", t, "--samples")
    assert text.returncode == 0, text.stderr
    assert "w \\ v" in text.stdout and "the total score x" in text.stdout
    rows = [ln for ln in text.stdout.splitlines() if re.match(r"\s+[+-]\d+\.\d\d ", ln)]
    assert sum("[" in ln for ln in rows) == 1 and "(by " in text.stdout   # the one driven
    bad = run("trace", str(out), "--agent", "agv2", "--from", t, "--to", t,
              "--samples", "nope")
    assert bad.returncode == 2 and "no critic 'nope'" in bad.stderr and "heading" in bad.stderr
