"""`agv-fleet trace`'s pull line: which critics moved the chosen sample off the heading's pick."""
import argparse

import numpy as np
import pytest
from agv_tools.trace import main, pull

from agv_agent.planner.types import Choice, Plan


def plan_of(index, heading, gap, admissible=(True, True, True, True), by="scores"):
    ok = np.array(admissible)
    samples = np.array([[0.8, -0.3], [0.8, 0.0], [0.7, 0.0], [0.7, 0.3]])
    choice = Choice({"heading": np.array(heading), "gap": np.array(gap)}, ok, index, by)
    return Plan(v=float(samples[index, 0]), w=float(samples[index, 1]),
                trajectory=np.zeros((1, 3)), samples=samples, choice=choice)


def test_pull_names_what_the_chosen_sample_won_and_lost_against_the_heading_pick():
    # heading likes sample 1 best; gap made sample 0 win by more than heading lost
    p = pull(plan_of(0, heading=[0.10, 0.15, 0.12, 0.11], gap=[0.20, 0.05, 0.05, 0.04]))
    assert p["by"] == "scores" and not p["same"] and p["against_vw"] == [0.8, 0.0]
    # four admissible samples: the differences are scaled by 4 (units of the mean term)
    assert p["terms"] == {"gap": pytest.approx(0.6), "heading": pytest.approx(-0.2)}
    assert list(p["terms"]) == ["gap", "heading"]          # largest pull first


def test_pull_looks_only_at_admissible_samples_and_says_when_nothing_pulled():
    # sample 1 is heading's favourite but not admissible: its pick is sample 2, the chosen one
    p = pull(plan_of(2, heading=[0.1, 0.3, 0.2, 0.1], gap=[0.0, 0.0, 0.1, 0.1],
                     admissible=(True, False, True, True)))
    assert p["same"] and p["terms"] == {}


def test_pull_says_which_rule_overrode_the_scores_and_is_absent_without_a_choice():
    p = pull(plan_of(3, heading=[0.1, 0.3, 0.2, 0.1], gap=[0.1, 0.1, 0.1, 0.1], by="escape"))
    assert p["by"] == "escape" and p["terms"] == {"heading": pytest.approx(-0.8)}
    assert pull(Plan(v=0.0, w=0.0, trajectory=np.zeros((1, 3)))) is None


def test_trace_without_an_agent_says_what_to_pass(capsys):
    args = argparse.Namespace(agent=None, causes=False, run_dir="nowhere", ns="agv")
    assert main(args) == 2
    assert "--agent ID" in capsys.readouterr().err
