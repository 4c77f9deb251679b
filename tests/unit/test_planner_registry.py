"""The planner registry: names in one place, critics and weights as data, user planners given
as module:Class, and bad input named with its key and the choices."""
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from agv_agent.brain import AgentBrain
from agv_agent.mapping.grid import DistanceField
from agv_agent.planner import PlannerParams, make_planner, registry
from agv_agent.planner.types import PlanContext
from agv_agent.planner.dwa_critics import CRITICS
from agv_agent.planner.orca import OrcaPlanner
from world_sim.scenario import ScenarioError, agent_config, load_scenario

USER_PLANNER = textwrap.dedent('''
    """A user's planner, outside the project: drive at the goal, turn while driving."""
    import math

    import numpy as np

    from agv_agent.planner.types import ARRIVED, Plan
    from agv_agent.robot import rollout


    class GoStraight:
        def __init__(self, params, robot, floor):
            self.p, self.robot, self.floor = params, robot, floor
            self.calls = 0

        def plan(self, ctx):
            self.calls += 1
            dx, dy = ctx.goal[0] - ctx.pose[0], ctx.goal[1] - ctx.pose[1]
            if math.hypot(dx, dy) <= self.robot.goal_tolerance:
                return Plan(0.0, 0.0, np.repeat(ctx.pose[None, :], 5, 0), mode=ARRIVED)
            err = math.remainder(math.atan2(dy, dx) - ctx.pose[2], 2 * math.pi)
            v = min(self.robot.v_max, ctx.v + self.robot.acc_v * ctx.dt) * max(math.cos(err), 0)
            w = max(-self.robot.w_max, min(self.robot.w_max, 2.0 * err))
            path = rollout(ctx.pose, np.array([v]), np.array([w]), ctx.dt, 20)[0]
            return Plan(v, w, path, n_admissible=1)
''')

BASE_TOML = textwrap.dedent('''
    name = "reg"
    duration_s = 20.0
    [world]
    bounds = [-1.0, -1.0, 6.0, 3.0]
    {planner}
    [[agents]]
    id = "agv1"
    start = [0.0, 1.0]
    goal = [4.0, 1.0]
''')


EMPTY = DistanceField.from_occupancy(np.zeros((400, 400), bool), (-5.0, -5.0), 0.05)


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "my_planners.py").write_text(USER_PLANNER)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "my_planners:GoStraight"


def scenario(tmp_path, planner_table: str):
    path = tmp_path / "reg.toml"
    path.write_text(BASE_TOML.format(planner=planner_table))
    return path


def test_the_registry_holds_every_planner_and_builds_each_by_name():
    assert registry.names() == ["improved", "baseline", "orca"]
    assert registry.DEFAULT_PLANNER in registry.names()
    for name in registry.names():
        planner = make_planner(name)
        assert planner.kind == name and isinstance(planner.p, PlannerParams)
    assert isinstance(make_planner("orca"), OrcaPlanner)


def test_the_paper_critics_and_weights_are_the_defaults():
    """The paper's weights, and ours for what is not the paper's: gap, hide on open floor,
    and side (off unless weighted)."""
    improved = make_planner("improved")
    assert [c.name for c in improved.core.critics] == ["heading", "dist", "vel", "hide",
                                                        "gap", "side", "agv_reach"]
    assert [c.scale for c in improved.core.critics] == [0.5, 0.2, 0.1, 0.2, 0.2, 0.0, 0.0]
    on = make_planner("improved", PlannerParams(weights={"side": 0.1}))
    assert on.core.critic("side").scale == 0.1
    assert improved.core.critic("hide").open_scale == 0.35
    paper = make_planner("improved", PlannerParams(weights={"gap": 0.0}, hide_open_weight=None))
    assert paper.core.critic("gap").scale == 0.0 and paper.core.critic("hide").open_scale == 0.2
    baseline = make_planner("baseline")
    assert [(c.name, c.scale) for c in baseline.core.critics] == [
        ("heading", 0.5), ("dist", 0.2), ("vel", 0.1)]
    assert set(CRITICS) == {"heading", "dist", "vel", "hide", "gap", "side", "agv_reach"}


def test_critics_and_weights_are_data_in_the_planner_table(tmp_path):
    sc = load_scenario(str(scenario(tmp_path, '[planner]\nkind = "baseline"\n'
                                    'critics = ["heading", "dist", "vel", "hide"]\n'
                                    'weights = { heading = 0.6, hide = 0.3 }')))
    params = sc.agents[0].sections["planner"]
    planner = make_planner(sc.agents[0].kinds["planner"], params)
    assert [(c.name, c.scale) for c in planner.core.critics] == [
        ("heading", 0.6), ("dist", 0.2), ("vel", 0.1), ("hide", 0.3)]
    # the agent gets the same planner from its config (msgpack-friendly tables)
    brain = AgentBrain(agent_config(sc, "agv1"))
    assert [(c.name, c.scale) for c in brain.planner.core.critics] == [
        ("heading", 0.6), ("dist", 0.2), ("vel", 0.1), ("hide", 0.3)]
    # the order given is the order the critics are asked in, and a critic left out is gone
    planner = make_planner("improved", PlannerParams(critics=("dist", "heading")))
    assert [c.name for c in planner.core.critics] == ["dist", "heading"]
    ctx = PlanContext(pose=np.array([0.0, 0.0, 0.0]), v=0.3, w=0.0,
                      goal=np.array([3.0, 0.0]), field=EMPTY, want_scores=True)
    assert set(planner.plan(ctx).scores) == {"dist", "heading"}


def test_a_user_planner_from_its_own_module_drives_the_agent(user_module, tmp_path):
    sc = load_scenario(str(scenario(tmp_path, f'[planner]\nkind = "{user_module}"')))
    assert sc.agents[0].kinds["planner"] == user_module
    brain = AgentBrain(agent_config(sc, "agv1"))
    assert type(brain.planner).__name__ == "GoStraight" and brain.planner.p is not None
    sense = {"tick": 1, "t": 0.1, "enc": [0, 0]}
    out = brain.step(sense, [])
    assert brain.planner.calls == 1 and out.v > 0.0
    # and on the command line, for every AGV of a built-in scenario
    sc = load_scenario("paper-random").with_overrides(planner=user_module)
    assert {a.kinds["planner"] for a in sc.agents} == {user_module}


@pytest.mark.parametrize("table, key, words", [
    ('[planner]\nkind = "nope"', "planner.kind", ["improved, baseline, orca, or module:Class"]),
    ('[planner]\nkind = "no_such_module_xyz:Planner"', "planner.kind",
     ["cannot import", "no_such_module_xyz", "improved, baseline, orca"]),
    ('[planner]\nkind = "math:Planner"', "planner.kind", ["no planner class 'Planner'"]),
    ('[planner]\ncritics = ["heading", "speed"]', "planner.critics[1]",
     ["no critic 'speed'", "heading, dist, vel, hide, gap, side, agv_reach"]),
    ('[planner]\nkind = "baseline"\nweights = { hide = 0.3 }', "planner.weights.hide",
     ["choices: heading, dist, vel"]),
    ('[planner]\nweights = { agv_reach = 0.3 }', "planner.weights.agv_reach",
     ["choices: heading, dist, vel, hide"]),
    ('[planner]\nkind = "orca"\ncritics = ["heading"]', "planner.critics[0]",
     ["takes no critics"]),
    ('[planner]\nweights = { hide = -0.2 }', "planner", ["weights.hide must be >= 0"]),
    ('[planner]\nweights = { hide = "high" }', "planner.weights.hide", ["expected a number"]),
])
def test_bad_planner_input_names_the_key_and_the_choices(tmp_path, table, key, words):
    path = scenario(tmp_path, table)
    with pytest.raises(ScenarioError) as exc:
        load_scenario(str(path))
    msg = str(exc.value)
    assert msg.startswith(f"{path}: {key}: "), msg
    for w in words:
        assert w in msg, msg


def test_a_planner_that_cannot_take_the_scenarios_critics_is_refused_on_override(tmp_path):
    path = scenario(tmp_path, '[planner]\ncritics = ["heading", "dist"]')
    with pytest.raises(ScenarioError, match=r"planner\.critics\[0\] \(with --planner orca\): "
                                            r"the orca planner takes no critics"):
        load_scenario(str(path)).with_overrides(planner="orca")
    with pytest.raises(ScenarioError, match=r"^--planner: unknown planner 'dwb'"):
        load_scenario(str(path)).with_overrides(planner="dwb")


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "agv_tools.cli", *args], capture_output=True,
                          text=True, timeout=120, cwd=cwd, check=False)


def test_the_cli_refuses_bad_planners_with_exit_2_and_one_line(tmp_path):
    for args, words in [
            (("run", "paper-random", "--out", str(tmp_path / "r"), "--planner", "nope"),
             ["--planner", "unknown planner 'nope'", "improved, baseline, orca"]),
            (("run", "paper-random", "--out", str(tmp_path / "r"), "--planner", "nomod_q:X"),
             ["--planner", "cannot import 'nomod_q'"]),
            (("eval", "paper", "--out", str(tmp_path / "e"), "--planners", "baseline,nope"),
             ["--planners", "unknown planner 'nope'", "improved, baseline, orca"]),
            (("run", str(scenario(tmp_path, '[planner]\ncritics = ["heading", "nope"]')),
              "--out", str(tmp_path / "r")), ["planner.critics[1]", "no critic 'nope'"])]:
        p = _cli(*args)
        assert p.returncode == 2, (args, p.stderr)
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), p.stderr
        for w in words:
            assert w in lines[0], lines[0]
    assert not (tmp_path / "r").exists() and not (tmp_path / "e" / "runs").exists()


def test_help_lists_the_registered_planners():
    for args in (("run", "--help"), ("eval", "--help"), ("world", "--help")):
        out = " ".join(_cli(*args).stdout.split())
        assert "improved, baseline, orca, or module:Class" in out, args
