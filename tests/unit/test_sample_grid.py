"""`agv-fleet trace --samples`: one cycle's (v, w) samples as a table of scores and cuts."""
import numpy as np
import pytest
from agv_tools.sample_grid import grid, letters, lines

from agv_agent.planner.types import Choice, Plan

# four samples: v 0.0 / 0.5, w -0.5 / +0.5; sample 3 (fast, left) cut by two constraints
SAMPLES = np.array([[0.0, -0.5], [0.0, 0.5], [0.5, -0.5], [0.5, 0.5]])


def plan(index=2, by="scores", cuts=None):
    ok = np.array([True, True, True, False])
    terms = {"heading": np.array([0.1, 0.2, 0.3, 0.0]), "dist": np.array([0.3, 0.1, 0.2, 0.0])}
    cuts = cuts if cuts is not None else {
        "admissible": np.array([False, False, False, True]),
        "agv_reach": np.array([False, False, False, True])}
    return Plan(v=float(SAMPLES[index, 0]), w=float(SAMPLES[index, 1]),
                trajectory=np.zeros((1, 3)), samples=SAMPLES,
                choice=Choice(terms, ok, index, by), cuts=cuts)


def test_the_table_holds_each_samples_term_times_the_admissible_count_and_its_cut():
    g = grid(plan(), "dist")
    # three admissible samples: the dist terms x 3, as the pull line counts them
    assert g["value"][:3] == pytest.approx([0.9, 0.3, 0.6]) and g["value"][3] is None
    assert g["cut"] == [None, None, None, "admissible"]    # the first constraint that cut it
    assert g["chosen"] == 2 and g["by"] == "scores"
    total = grid(plan())
    assert total["critic"] == "total" and total["value"][:3] == pytest.approx([1.2, 0.9, 1.5])


def test_the_text_puts_left_turns_on_top_brackets_the_driven_sample_and_names_the_cuts():
    out = lines(grid(plan(), "dist"))
    header, top, bottom, legend = out
    assert header.split()[3:] == ["0.000", "0.500"]
    assert top.split() == ["+0.50", "0.30", "a"]                   # w = +0.5: a cut sample
    assert bottom.split() == ["-0.50", "0.90", "[", "0.60]"]       # the one driven, bracketed
    assert "dist term x 3 admissible" in legend and "a = admissible" in legend
    assert "(by scores)" in legend
    assert len(header) == len(top) == len(bottom)                  # columns line up
    assert bottom.index("[") <= top.index("a") < bottom.index("]")


def test_a_cycle_without_admissible_samples_shows_only_the_cuts_and_a_held_one_nothing():
    cut_all = {"sinking": np.ones(4, bool)}
    p = Plan(v=0.0, w=0.0, trajectory=np.zeros((1, 3)), samples=SAMPLES, cuts=cut_all)
    g = grid(p)
    assert g["value"] == [None] * 4 and g["cut"] == ["sinking"] * 4 and g["chosen"] is None
    assert "s = sinking" in lines(g)[-1] and "[" not in "".join(lines(g))
    assert grid(Plan(v=0.0, w=0.0, trajectory=np.zeros((1, 3)))) is None


def test_an_unknown_critic_is_refused_naming_the_ones_there_are():
    with pytest.raises(KeyError, match="total, heading, dist"):
        grid(plan(), "gap")


def test_constraint_letters_are_their_first_free_letter():
    assert letters(["admissible", "agv_reach", "sinking", "collision"]) == {
        "admissible": "a", "agv_reach": "g", "sinking": "s", "collision": "c"}
    assert len(set(letters(["aa", "a", "a_"]).values())) == 3      # no letter twice
