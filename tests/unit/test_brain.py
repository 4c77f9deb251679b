"""The agent's per-cycle logic (AgentBrain): what the tracker did reaches the `stats` counters,
and the summary builder copies them into summary.json (mpc_fallbacks, control effort,
tracking error)."""
from types import SimpleNamespace

import pytest
from agv_tools.summary_builder import SummaryBuilder, time_split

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


def test_the_time_over_the_bound_splits_into_detour_and_slow():
    # 10 m of bound and 12 m driven at 0.8 m/s: 2.5 s of detour; 20 s in all: 5 s slow
    assert time_split(20.0, 12.5, 12.0, 0.8) == (2.5, 5.0)
    # a path no longer than the bound's (it ends within the goal tolerance): no detour
    assert time_split(14.0, 12.5, 9.9, 0.8) == (0.0, 1.5)
    assert time_split(None, 12.5, 12.0, 0.8) == (None, None)
    assert time_split(20.0, None, 12.0, 0.8) == (None, None)


def test_replan_every_2_plans_every_other_cycle_and_the_mpc_tracks_in_between(tmp_path):
    brain = _brain(tmp_path, "\n[planner]\nreplan_every = 2\n", "mpc")
    made = []
    plan = brain.planner.plan
    brain.planner.plan = lambda ctx: made.append(ctx.t) or plan(ctx)
    outs = [brain.step({"tick": k, "t": k * brain.dt, "enc": [0, 0]}, []) for k in range(10)]
    assert len(made) == 5 and brain.stats()["mpc_solves"] == 10
    held = outs[1]
    # the held plan is the last one from the next step on, and a state reports no plan time
    assert (held.plan.trajectory == outs[0].plan.trajectory[1:]).all()
    assert "plan_ms" in outs[0].state and "plan_ms" not in held.state
    # (at rest facing 22 degrees off the path round the pillar, the plan turns on the spot)
    assert held.plan.mode == outs[0].plan.mode and (held.v > 0.0 or abs(held.w) > 0.0)


def test_plans_go_to_the_cycles_without_a_camera_frame(tmp_path):
    brain = _brain(tmp_path, "\n[planner]\nreplan_every = 2\n", "mpc")
    brain.last_plan = SimpleNamespace(rejected={})   # a plan exists: only the schedule is asked
    due = []
    for k in range(12):
        frame = k % 2 == 0                # 5 Hz frames at 10 Hz control
        d = brain._plan_due(frame, SimpleNamespace(neighbours=[]))
        brain.plan_age = 0 if d else brain.plan_age + 1
        due.append(d)
    assert not any(d for k, d in enumerate(due) if k % 2 == 0)    # never on a frame cycle
    assert sum(due) == 6                                          # still every other cycle


def _oncoming(brain: AgentBrain, ahead: int) -> list:
    """A neighbour standing on the held plan `ahead` steps on, coming back along it."""
    import math

    from agv_agent.planner.types import DRIVING, NeighbourState

    x, y, th = brain.last_plan.trajectory[ahead]
    return [NeighbourState("agv9", (float(x), float(y), float(th) + math.pi), 0.5, 0.0,
                           (0.0, 0.5, -1.0, 1.0), 0.2, 0, DRIVING, (0.0, 0.0), 0.1)]


@pytest.mark.parametrize("neighbour, planned", [(False, 1), (True, 2)],
                         ids=["clear", "oncoming"])
def test_a_neighbour_coming_into_the_held_plan_makes_the_brain_plan_at_once(
        tmp_path, neighbour, planned):
    brain = _brain(tmp_path, "\n[planner]\nreplan_every = 3\n", "mpc")
    made = []
    plan = brain.planner.plan
    brain.planner.plan = lambda ctx: made.append(ctx.t) or plan(ctx)
    brain.step({"tick": 0, "t": 0.0, "enc": [0, 0]}, [])
    nbs = _oncoming(brain, 8) if neighbour else []
    brain.step({"tick": 1, "t": brain.dt, "enc": [0, 0]}, nbs)
    assert len(made) == planned      # held (next plan due at tick 3), or planned at tick 1
    assert brain.stats()["early_plans"] == planned - 1


def test_replan_every_out_of_range_names_the_file_and_key(tmp_path):
    from world_sim.scenario import ScenarioError
    with pytest.raises(ScenarioError, match=r"pillar\.toml: planner: .*replan_every"):
        _brain(tmp_path, "\n[planner]\nreplan_every = 0\n", "mpc")


def test_a_skipped_sense_does_not_double_the_measured_speed(tmp_path):
    """Realtime, an agent that fell behind acts on the newest sense and skips the others: the
    encoder counts then cover two periods. Taken as one, the speed doubled, and the dynamic
    window, the braking command and the V_d sent to the neighbours were centred on a speed the
    AGV did not have (overloaded 16-AGV fleets drove into racks while braking)."""
    brain = _brain(tmp_path, "", "mpc")
    n = round(0.05 / brain.robot.metres_per_tick())          # 0.05 m a tick: 0.5 m/s
    speeds = []
    for tick in (0, 1, 2, 4, 5, 8):
        out = brain.step({"tick": tick, "t": tick * brain.dt, "enc": [n * tick, n * tick]}, [])
        speeds.append(out.state["v"])
    true_v = n * brain.robot.metres_per_tick() / brain.dt
    assert speeds[1:] == pytest.approx([true_v] * 5, rel=1e-9)


def test_a_brake_is_not_held_planning_every_third_cycle(tmp_path):
    """No admissible sample: the brake slows by one window (acc_v * dt) per plan, so it is
    re-planned every cycle whatever replan_every says."""
    brain = _brain(tmp_path, "\n[planner]\nreplan_every = 3\n", "mpc")
    ctx = SimpleNamespace(neighbours=[])
    brain.last_plan, brain.plan_age, brain.step_ticks = SimpleNamespace(rejected={}), 0, 1
    assert not brain._plan_due(False, ctx)
    brain.last_plan = SimpleNamespace(rejected={"no_admissible": 1})
    assert brain._plan_due(False, ctx)
