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
