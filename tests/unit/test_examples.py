"""Every example runs and does what it says (examples/; the live-fleet one is an integration
test, tests/integration/test_example_live.py)."""
from __future__ import annotations

import importlib.util
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "wire-v1.mcap"


def example(name: str):
    path = next(EXAMPLES.glob(f"{name}_*.py"))
    spec = importlib.util.spec_from_file_location(path.stem.lstrip("0123456789_"), path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_examples_are_numbered_and_short():
    files = sorted(EXAMPLES.glob("*.py"))
    assert [f.name[:2] for f in files] == [f"{i:02d}" for i in range(1, len(files) + 1)]
    for f in files:
        assert len(f.read_text().splitlines()) <= 66, f"{f.name} is longer than a page"


def test_01_a_brain_driven_by_hand_reaches_its_goal(capsys):
    assert example("01").main("pillar") == "arrived"
    assert "agv1: arrived" in capsys.readouterr().out


def test_02_a_scenario_written_in_python_runs(tmp_path):
    summary = example("02").main(tmp_path)
    assert summary["success"] and set(summary["agents"]) == {"agv1", "agv2"}
    assert (tmp_path / "swap.toml").exists() and (tmp_path / "summary.json").exists()
    from world_sim.scenario import load_scenario

    assert len(load_scenario(str(tmp_path / "swap.toml")).agents) == 2


def test_03_a_fleet_log_read_with_the_plain_mcap_library(capsys):
    counts, last_state, events = example("03").main(FIXTURE)
    assert set(last_state) == {"agv1", "agv2"}
    assert [e["kind"] for e in events][-1] == "run_end"
    assert counts[("agv/fleet/agv1/state", "agv.state")] > 0
