"""`agv-fleet compare`: two evaluations paired run by run."""
import json

import pytest
from agv_tools import cli
from agv_tools.compare import compare, load_runs


def run_row(file, seed, efficiency, variant="improved"):
    """One row of an eval result: arrived with that efficiency, or (None) timed out."""
    return {"scenario": "open: cross", "file": file, "variant": variant, "seed": seed,
            "category": "open", "success": efficiency is not None, "efficiency": efficiency,
            "end_reason": "all_arrived" if efficiency is not None else "timeout"}


def eval_file(path, rows):
    path.write_text(json.dumps({"suite": "crossings", "runs": rows}))
    return path


def test_runs_pair_by_floor_seed_and_planner_and_the_counts_say_which_way_they_moved():
    base = [run_row(f"cross-{i}", i, 1.5) for i in range(8)] + [run_row("x", 0, 1.2, "orca")]
    # six faster by 0.2, one slower by 0.1, one within the tolerance
    new = [run_row(f"cross-{i}", i, 1.3) for i in range(6)] + [
        run_row("cross-6", 6, 1.6), run_row("cross-7", 7, 1.505)]
    r = compare(base, new)
    a = r["all"]
    assert (r["paired"], a["faster"], a["slower"], a["same"]) == (8, 6, 1, 1)
    assert r["unpaired"] == {"base orca": 1}
    assert a["efficiency_base"] == pytest.approx(1.5)
    assert a["efficiency_new"] == pytest.approx((6 * 1.3 + 1.6 + 1.505) / 8, abs=1e-3)
    assert a["median_ratio"] == pytest.approx(1.3 / 1.5, abs=1e-3)
    assert 0 < a["p_value"] < 0.1                     # most floors moved the same way
    assert [m["new"] for m in r["moved_most"]] == [1.3] * 5   # -13 %, the largest changes


def test_a_change_that_only_reshuffles_the_floors_gets_a_large_p_value():
    base = [run_row(f"swap-{i}", i, 1.5) for i in range(10)]
    new = [run_row(f"swap-{i}", i, 1.5 + (0.2 if i % 2 else -0.2)) for i in range(10)]
    a = compare(base, new)["all"]
    assert (a["faster"], a["slower"]) == (5, 5) and a["p_value"] > 0.5


def test_failed_runs_are_listed_and_left_out_of_the_means():
    base = [run_row("door-0", 0, 2.0), run_row("door-1", 1, 2.5)]
    new = [run_row("door-0", 0, 1.8), run_row("door-1", 1, None)]
    r = compare(base, new)
    assert r["all"]["failed_new_only"] == 1 and r["all"]["efficiency_new"] == 1.8
    assert r["failed"] == [{"file": "door-1", "seed": 1, "variant": ["improved", "improved"],
                            "base": "arrived", "new": "timeout"}]
    assert r["all"]["p_value"] is None                # too few runs for a test


def test_two_planners_of_one_evaluation_compare_with_variants(tmp_path):
    rows = [run_row(f"f{i}", i, 1.2, "orca") for i in range(6)] + \
        [run_row(f"f{i}", i, 1.5, "improved") for i in range(6)]
    path = eval_file(tmp_path / "eval_crossings.json", rows)
    r = compare(load_runs(path)[1], load_runs(tmp_path)[1], ("orca", "improved"))
    assert r["paired"] == 6 and r["all"]["slower"] == 6 and r["unpaired"] == {}


def test_the_command_prints_a_table_and_json(tmp_path, capsys):
    a = eval_file(tmp_path / "a.json", [run_row(f"f{i}", i, 1.5) for i in range(6)])
    b = eval_file(tmp_path / "b.json", [run_row(f"f{i}", i, 1.4) for i in range(6)])
    assert cli.main(["compare", str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "6 runs paired" in out and "1.500 -> 1.400" in out and "moved most" in out
    assert cli.main(["compare", str(a), str(b), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["all"]["faster"] == 6 and result["base"] == str(a)


@pytest.mark.parametrize("args, message", [
    (["missing.json", "b.json"], "missing.json: cannot read"),
    (["notjson.json", "b.json"], "notjson.json: not JSON"),
    (["norows.json", "b.json"], "no 'runs' list"),
    (["a.json"], "give NEW, or --variants"),
    (["a.json", "--variants", "orca"], "--variants takes two planners"),
    (["a.json", "b.json", "--variants", "orca,improved"], "no run of"),
    (["empty", "b.json"], "need one eval_<suite>.json in the folder, found none"),
])
def test_bad_input_names_the_file_and_exits_2(tmp_path, capsys, monkeypatch, args, message):
    eval_file(tmp_path / "a.json", [run_row("f", 0, 1.5)])
    eval_file(tmp_path / "b.json", [run_row("f", 0, 1.4)])
    (tmp_path / "notjson.json").write_text("{")
    (tmp_path / "norows.json").write_text(json.dumps({"table": []}))
    (tmp_path / "empty").mkdir()
    monkeypatch.chdir(tmp_path)
    assert cli.main(["compare", *args]) == 2
    assert message in capsys.readouterr().err
