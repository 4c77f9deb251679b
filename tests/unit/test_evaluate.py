"""The eval suites' job lists (the runs themselves are real fleet runs, see integration)."""
import argparse

from agv_tools import evaluate


def _args(*argv):
    p = argparse.ArgumentParser()
    evaluate.add_arguments(p)
    return p.parse_args(list(argv))


def test_eval_paper_compares_trackers_when_asked(tmp_path):
    jobs = evaluate.jobs_for(_args("paper", "--seeds", "0-1", "--planners", "improved",
                                   "--trackers", "none,mpc"), tmp_path)
    assert len(jobs) == len(evaluate.PAPER) * 2 * 2
    assert {(j.variant, j.tracker) for j in jobs} == {("improved+direct", "none"),
                                                      ("improved+mpc", "mpc")}
    plain = evaluate.jobs_for(_args("paper", "--seeds", "0-0"), tmp_path)
    assert {(j.variant, j.tracker) for j in plain} == {("baseline", None), ("improved", None)}


def test_every_suite_runs_each_planner_on_the_same_scenarios_and_seeds(tmp_path):
    for suite, extra in (("paper", ["--seeds", "0-1"]), ("random", ["--n", "2"]),
                         ("dropout", ["--n", "1"]), ("warehouse", ["--agents", "2", "--n", "1"])):
        jobs = evaluate.jobs_for(_args(suite, "--planners", "baseline,improved,orca", *extra),
                                 tmp_path / suite)
        by_planner = {}
        for j in jobs:
            by_planner.setdefault(j.planner, []).append((j.scenario, j.label, j.seed))
        assert set(by_planner) == {"baseline", "improved", "orca"}, suite
        cases = by_planner["baseline"]
        assert cases and all(v == cases for v in by_planner.values()), suite
        assert {j.variant for j in jobs} == {"baseline", "improved", "orca"}
    # without --planners a suite keeps its own default
    assert {j.planner for j in evaluate.jobs_for(_args("dropout", "--n", "1"), tmp_path)} == {
        "improved"}


def test_causes_of_a_run_and_their_means_per_scenario_and_category():
    s = {"agents": {"agv1": {"time_s": 10.0, "slow_causes": {"speeding up": 1.0}},
                    "agv2": {"time_s": 14.0, "slow_causes": {"turning on the spot": 2.0,
                                                             "speeding up": 0.5}}}}
    r = evaluate.run_causes(s)
    assert r["slow_causes"] == {"speeding up": 1.5, "turning on the spot": 2.0}
    assert r["slow_causes_last"] == s["agents"]["agv2"]["slow_causes"]     # the makespan AGV
    rows = [{"scenario": "open: swap", "category": "open", "variant": "improved", **r},
            {"scenario": "open: cross", "category": "open", "variant": "improved",
             "slow_causes": {"rules: yielding": 4.0}, "slow_causes_last": {}},
            {"scenario": "open: swap", "variant": "orca", "category": "open"}]   # none asked
    lines = evaluate.causes_lines(rows, top=1)
    assert lines == [
        "open: cross improved (1 runs) - last AGV 0.0 s: ; fleet 4.0 s: rules: yielding 4.0",
        "open: swap improved (1 runs) - last AGV 2.5 s: turning on the spot 2.0; "
        "fleet 3.5 s: turning on the spot 2.0",
        "open (all) improved (2 runs) - last AGV 1.2 s: turning on the spot 1.0; "
        "fleet 3.8 s: rules: yielding 2.0"]
