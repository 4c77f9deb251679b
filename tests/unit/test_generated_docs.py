"""The generated docs are the code's: protocol.md and scenarios.md as `agv-fleet docs` writes
them, and every results block as `agv-fleet results` renders it from docs/results."""
from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import pytest

from agv_tools import docs, results
from agv_tools.field_comments import field_comments
from agv_tools.scenario_doc import paper_of, unit_of

ROOT = Path(__file__).resolve().parents[2]


def test_generated_docs_are_current():
    for name, text in docs.generated().items():
        path = ROOT / "docs" / name
        assert path.exists() and path.read_text() == text, \
            f"{path} is out of date: run `agv-fleet docs` and commit it"


def test_results_blocks_are_current():
    for path in (ROOT / p for p in results.DEFAULT_TARGETS):
        text = path.read_text()
        assert "<!-- results:" in text, f"{path} has no results block"
        assert results.rendered(text, ROOT / results.DEFAULT_DIR) == text, \
            f"{path}: results blocks out of date: run `agv-fleet results`"


def test_every_protocol_key_and_schema_is_documented():
    from agv_agent.protocol import SCHEMAS
    from agv_tools.protocol_doc import KEY_ROLES, WILDCARDS, _key_names, render

    text = render()
    for name in SCHEMAS:
        assert f"### `{name}`" in text
    assert set(_key_names()) <= set(KEY_ROLES) | set(WILDCARDS)


def test_every_section_key_is_documented():
    from world_sim.scenario import SECTIONS, section_class
    from agv_tools.scenario_doc import render

    text = render()
    for name in SECTIONS:
        for f in dataclasses.fields(section_class(name)):
            assert f"| `{f.name}` |" in text, f"[{name}] {f.name} missing"


def test_field_comments_join_continuations_and_read_the_line_above():
    @dataclasses.dataclass
    class P:
        # a comment above, for b
        b: int = 1
        a: float = 2.0      # first part [m],
                            #   second part
        c: int = 3

    notes = field_comments(P)
    assert notes == {"b": "a comment above, for b", "a": "first part [m], second part"}


def test_units_and_symbols_from_a_comment():
    assert unit_of("L in eq 4-6 [m]") == ("m", "L in eq 4-6")
    assert unit_of("Q: x, y [1/m^2], theta [1/rad^2]")[0] == ""       # one unit per item
    assert unit_of("[x, y] of the goal")[0] == ""
    assert paper_of("L in eq 4-6 [m]") == "`L` (eq 4-6)"
    assert paper_of("r_s, the perception radius") == "`r_s`"
    assert paper_of("eq 15 sigma_1; 90 = orthogonal") == "`sigma_1` (eq 15)"
    assert paper_of("linear velocity samples") == ""


def _result(runs):
    return {"suite": "paper", "table": [
        {"scenario": "s1", "variant": "orca", "runs": 2, "success_rate": 0.0, "collisions": 3,
         "min_separation_m": -0.012, "makespan_s_mean": None, "efficiency_mean": None,
         "efficiency_worst": None, "path_length_m_mean": 12.34}],
        "provenance": {"command": "agv-fleet eval paper", "commit": "0123456789abcdef",
                       "dirty": False, "date": "2030-01-02T03:04:05+00:00",
                       "machine": {"system": "Linux", "machine": "x86_64", "cpus": 2,
                                   "python": "3.11.2"}},
        "runs": runs}


def test_a_table_names_its_source_and_its_failures():
    runs = [{"scenario": "s1", "variant": "orca", "seed": 0, "exit": 0, "success": False,
             "collisions": 3, "min_separation_m": -0.012},
            {"scenario": "s1", "variant": "orca", "seed": 1, "exit": 0, "success": False,
             "collisions": 0, "min_separation_m": 0.2},
            {"scenario": "s2", "variant": "improved", "seed": 0, "exit": 0, "success": True,
             "collisions": 0, "min_separation_m": 0.3}]
    text = results.render(_result(runs))
    assert "| s1 | orca | 0/2 | 3 | -0.012 | - | - / - | 12.3 |" in text
    assert "`agv-fleet eval paper` · Linux x86_64, 2 CPUs" in text
    assert "0123456789" not in text and "2030" not in text   # those stay in the file
    assert "- **orca** touches in s1 (seed 0: 3 collisions, AGVs overlap 0.012 m); " \
        "stuck (not all arrived) in s1 (seed 1)." in text
    assert "improved" not in text.split("Runs that failed:")[1]


def test_check_fails_on_a_stale_block_and_rendering_fixes_it(tmp_path, capsys):
    (tmp_path / "res").mkdir()
    (tmp_path / "res" / "paper.json").write_text(json.dumps(_result([])))
    doc = tmp_path / "doc.md"
    doc.write_text("intro\n<!-- results:paper -->\nold\n<!-- /results:paper -->\nend\n")
    args = argparse.Namespace(files=[doc], dir=tmp_path / "res", check=True)
    assert results.main(args) == 1
    assert "out of date" in capsys.readouterr().err
    assert results.main(argparse.Namespace(files=[doc], dir=tmp_path / "res",
                                           check=False)) == 0
    assert results.main(args) == 0
    assert doc.read_text().startswith("intro\n<!-- results:paper -->\n| scenario |")


def test_a_missing_result_file_is_named(tmp_path, capsys):
    doc = tmp_path / "doc.md"
    doc.write_text("<!-- results:nope -->\n<!-- /results:nope -->\n")
    assert results.main(argparse.Namespace(files=[doc], dir=tmp_path, check=True)) == 2
    assert "nope.json: no such result file" in capsys.readouterr().err


def test_totals_aggregate_each_planner_over_the_suite_or_its_categories():
    def run(variant, seed, ok, category=""):
        return {"scenario": f"s{seed}", "variant": variant, "seed": seed, "exit": 0,
                "success": ok, "collisions": 0 if ok else 1, "min_separation_m": 0.1 * seed,
                "makespan_s": 10.0 + seed if ok else None, "efficiency": 1.0 + seed / 10,
                "path_length_m": 5.0, "tracking_error_m": None, "control_effort": 0.0,
                "category": category}

    text = results.render({**_result([run("a", 1, True), run("a", 2, False),
                                      run("b", 1, True)]), "suite": "paper"}, view="totals")
    assert "| paper (all) | a | 1/2 | 1 | 0.100 | 11.0 | 1.15 / 1.20 | 5.0 |" in text
    assert "| paper (all) | b | 1/1 |" in text
    text = results.render(_result([run("a", 1, True, "open"), run("a", 2, True, "narrow")]),
                          view="totals")
    assert "| narrow | a | 1/1 |" in text and "| open | a | 1/1 |" in text


def test_the_causes_view_shows_where_the_time_below_full_speed_went():
    runs = [{"scenario": "open: swap", "category": "open", "variant": "improved", "seed": s,
             "exit": 0, "success": True, "collisions": 0,
             "slow_causes": {"turning on the spot": 4.0 + s, "speeding up": 2.0},
             "slow_causes_last": {"turning on the spot": 1.0 + s}} for s in (0, 1)]
    text = results.render(_result(runs), "docs/results/x.json", "causes")
    assert "| open: swap | improved | 2 | 1.5 | turning on the spot 1.5 | 6.5 | " \
        "turning on the spot 4.5, speeding up 2.0 |" in text
    assert "| open (all) | improved | 2 |" in text and "`docs/results/x.json`" in text
    # a result without causes says how to write one
    with pytest.raises(results.ResultsError, match="--causes"):
        results.render(_result([]), "y.json", "causes")
