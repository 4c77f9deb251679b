"""The agent's per-cycle logic (AgentBrain): what the tracker did reaches the `stats` counters,
and the summary builder copies them into summary.json (mpc_fallbacks, control effort,
tracking error: issue 4, requirements 2 and 4)."""
import pytest
from agv_tools.summary import SummaryBuilder

from agv_agent.brain import AgentBrain
from world_sim.scenario import agent_config, builtin_path, load_scenario


def _brain(tmp_path, extra: str, tracker: str) -> AgentBrain:
    p = tmp_path / "pillar.toml"
    p.write_text(builtin_path("pillar").read_text() + extra)
    sc = load_scenario(str(p)).with_overrides(tracker=tracker, mapping="prior",
                                              planner="baseline")
    return AgentBrain(agent_config(sc, "agv1"))


def _drive(brain: AgentBrain, cycles: int) -> dict:
    # a standing AGV (its encoders do not move): every cycle the DWA asks it to speed up
    for k in range(cycles):
        brain.step({"tick": k, "t": k * brain.dt, "enc": [0, 0]}, [])
    return brain.stats()


@pytest.mark.parametrize("extra, fallbacks", [("", 0), ("\n[tracker]\nmax_iter = 1\n", 10)],
                         ids=["solved", "max_iter_fallback"])
def test_mpc_solves_and_fallbacks_are_counted(tmp_path, extra, fallbacks):
    st = _drive(_brain(tmp_path, extra, "mpc"), 10)
    assert st["mpc_solves"] == 10 and st["mpc_fallbacks"] == fallbacks
    assert st["control_effort"] > 0


def test_dwa_direct_runs_no_mpc_and_still_counts_effort(tmp_path):
    st = _drive(_brain(tmp_path, "", "none"), 10)
    assert st["mpc_solves"] == 0 and st["mpc_fallbacks"] == 0 and st["control_effort"] > 0


def test_summary_reports_the_agents_counters():
    b = SummaryBuilder()
    b.feed("events", {"tick": 0, "t": 0.0, "kind": "start", "detail": {
        "scenario": "pillar", "agents_info": {
            "agv1": {"radius": 0.2, "goal": [6.0, 0.0], "goal_tolerance": 0.1}}}})
    b.feed("stats", {"id": "agv1", "tick": 5, "t": 0.5,
                     "counters": {"mpc_fallbacks": 3.0, "control_effort": 0.25,
                                  "tracking_error_mean": 0.004}})
    a = b.summary()["agents"]["agv1"]
    assert (a["mpc_fallbacks"], a["control_effort"], a["tracking_error_mean_m"]) == (
        3, 0.25, 0.004)
