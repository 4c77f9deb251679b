"""`agv-fleet trace --causes`: one cause per cycle for the time below full speed, summed."""
import json

import pytest
from agv_tools.slow_causes import cause, tally


def rec(t=0.0, v=0.0, mode="driving", admissible=(420, 420), cut=None, pull=None,
        near_goal=False, planned=True, v_fast=None):
    r = {"t": t, "v": v, "mode": mode, "admissible": list(admissible), "cut": cut or {},
         "pull": pull, "near_goal": near_goal, "planned": planned}
    if v_fast is not None:
        r["v_fast"] = v_fast
    return r


def pull_of(by="scores", same=False, against_v=0.8, **terms):
    return {"by": by, "same": same, "against": "heading", "against_vw": [against_v, 0.0],
            "terms": terms}


@pytest.mark.parametrize("r, why", [
    (rec(mode="yielding", admissible=(0, 0)), "rules: yielding"),
    (rec(admissible=(0, 0)), "turning on the spot"),
    (rec(admissible=(0, 420), cut={"agv_reach": 420}), "no admissible sample"),
    (rec(admissible=(21, 420), cut={"agv_reach": 399}, pull=pull_of("free way")),
     "only turns allowed: other AGVs' reach"),
    (rec(admissible=(21, 420), cut={"admissible": 399}, pull=pull_of("escape")),
     "only turns allowed: the map"),
    (rec(v=0.3, admissible=(100, 420), cut={"agv_reach": 320}), "other AGVs' reach"),
    (rec(v=0.3, near_goal=True), "approaching the goal"),
    (rec(v=0.3, admissible=(100, 420), cut={"admissible": 320}), "the map (eq 11)"),
    (rec(v=0.5, pull=pull_of(against_v=0.7, gap=0.3, hide=0.1, heading=-0.2)), "traded for gap"),
    # the heading's pick was no faster: the critics did not cost the speed
    (rec(v=0.5, pull=pull_of(against_v=0.52, gap=0.3, heading=-0.2)), "speeding up"),
    (rec(v=0.5, pull=pull_of(same=True, against_v=0.5)), "speeding up"),
    (rec(v=0.5, pull=pull_of(same=True, against_v=0.5), v_fast=0.52), "speeding up"),
    # creeping at 1 cm/s with 0.2 m/s admissible: the heading's own pick was a slow turn
    (rec(v=0.012, pull=pull_of(against_v=0.03, dist=0.9, heading=-0.1), v_fast=0.2),
     "turning towards the aim"),
])
def test_each_cycle_gets_the_first_cause_that_holds(r, why):
    assert cause(r) == why


def test_tally_sums_the_lost_seconds_until_the_agv_arrives_for_good():
    rows = [rec(0.0, v=0.0, admissible=(0, 0)),              # turning: a whole cycle lost
            rec(0.1, v=0.4),                                 # half a cycle, speeding up
            rec(0.2, v=0.8),                                 # full speed: nothing lost
            rec(0.3, v=0.0, planned=False),                  # tracking the last plan
            rec(0.4, v=0.0, mode="arrived"),                 # arrived, then off again
            rec(0.5, v=0.0, mode="retreating"),
            rec(0.6, v=0.0, mode="arrived"),                 # arrived for good: not counted
            {"check": {}}]
    lost = tally(rows, v_max=0.8, dt=0.1)
    assert lost == {"speeding up": pytest.approx(0.15), "turning on the spot": 0.1,
                    "rules: retreating": 0.1}
    assert list(lost)[0] == "speeding up"                    # largest first
    # the world counted it arrived at 0.3 s (it drove through the goal disc): the run's
    # time ends there, and so does the tally
    assert tally(rows, v_max=0.8, dt=0.1, until=0.3) == {
        "speeding up": pytest.approx(0.05), "turning on the spot": 0.1}


def test_trace_sums_the_causes_to_the_worlds_arrival_from_the_summary(tmp_path):
    from agv_tools.trace import arrival_time
    assert arrival_time(tmp_path, "agv1") is None                  # no summary.json
    (tmp_path / "summary.json").write_text(json.dumps(
        {"agents": {"agv1": {"time_s": 12.3}, "agv2": {"time_s": None}}}))
    assert arrival_time(tmp_path, "agv1") == 12.3
    assert arrival_time(tmp_path, "agv2") is None                  # never arrived
    assert arrival_time(tmp_path, "agv3") is None
