"""Scenario loading: built-ins are valid; every bad input names the file and the key path."""
import math
import re

import pytest

from world_sim.scenario import ScenarioError, builtin_names, load_scenario

BASE = """
name = "t"
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[[obstacles]]
type = "cylinder"
center = [5.0, 5.0]
radius = 0.5
[[agents]]
id = "a1"
start = [1.0, 1.0]
goal = [9.0, 9.0]
"""


def _load(tmp_path, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return load_scenario(str(p))


def test_builtins_load():
    names = builtin_names()
    for required in ("paper-random", "paper-corridor", "paper-crossroad",
                     "corridor-single-lane", "crossroad-single-lane"):
        assert required in names
    for n in names:
        sc = load_scenario(n)
        assert sc.agents and sc.name == n


def test_paper_coordinates_are_exact():
    sc = load_scenario("paper-random")
    centres = sorted(o.center for o in sc.obstacles)
    assert centres == sorted([(0, 2), (2, 4), (2, 5), (4, 2), (5, 4), (5, 6), (5, 9), (7, 9),
                              (8, 8), (8, 9)])
    assert [a.start[:2] for a in sc.agents] == [(10, 8), (9, 10), (7, 8)]
    assert [a.goal for a in sc.agents] == [(0, 0), (4, 0), (2, 0)]


def test_paper_corridor_and_crossroad_coordinates_are_exact():
    # Section 6, fig 4 and fig 5 of the paper, as listed there (obstacles: discs of r 0.5)
    sc = load_scenario("paper-corridor")
    assert sorted(o.center for o in sc.obstacles) == sorted(
        [(3, 3.75), (3, 6.25), (4, 3.75), (4, 6.25), (6, 3.75), (6, 6.25)])
    assert [(a.start[:2], a.goal) for a in sc.agents] == [((7, 5.5), (0, 4.5)),
                                                          ((0, 4.5), (7.5, 5.5))]
    sc = load_scenario("paper-crossroad")
    assert sorted(o.center for o in sc.obstacles) == sorted(
        [(3, 3.75), (3, 6.25), (4, 2.75), (4, 3.75), (4, 6.25), (4, 7.25), (6, 2.75),
         (6, 3.75), (6, 6.25), (6, 7.25), (7, 3.75), (7, 6.25)])
    assert [(a.start[:2], a.goal) for a in sc.agents] == [((5, 8), (1, 4.5)),
                                                          ((2, 4.5), (8.5, 5.5))]
    for name in ("paper-corridor", "paper-crossroad"):
        assert all(o.radius == 0.5 for o in load_scenario(name).obstacles)


@pytest.mark.parametrize("name, lanes", [
    ("corridor-single-lane", {"corridor": ((4.5, 4.25), (4.5, 5.75))}),
    ("crossroad-single-lane", {"vertical": ((4.5, 3.25), (5.5, 3.25)),
                               "horizontal": ((3.0, 4.25), (3.0, 5.75)),
                               "top": ((3.5, 7.75), (3.5, 8.5))}),
])
def test_single_lane_variants_lanes_fit_one_agv_at_most(name, lanes):
    # Each lane is measured between the box faces (or a face and the bounds) that form it:
    # both edges lie on an obstacle or the world boundary, and the free width between them is
    # less than two AGV diameters (no passing side by side).
    sc = load_scenario(name)
    for lane, (p, q) in lanes.items():
        for x, y in (p, q):
            gaps = [float(o.gap(x, y, 0.0)) for o in sc.obstacles] + [sc.bounds.gap(x, y, 0.0)]
            assert min(abs(g) for g in gaps) < 1e-9, (lane, (x, y))   # an edge of the lane
        width = max(abs(q[0] - p[0]), abs(q[1] - p[1]))
        for a in sc.agents:
            assert width < 4 * a.robot.radius, (lane, width, a.id)


def test_single_lane_variants_cannot_fit_two_agvs_side_by_side():
    sc = load_scenario("corridor-single-lane")
    width = 5.75 - 4.25
    assert all(2 * 2 * a.robot.radius > width for a in sc.agents[:1])


def test_yaw_defaults_to_facing_the_goal(tmp_path):
    sc = _load(tmp_path, BASE)
    assert math.isclose(sc.agents[0].start[2], math.pi / 4)


# Each of these used to escape as a TypeError/ValueError (a traceback from `agv-fleet run`).
WRONG_SHAPES = [
    (lambda s: 'planner = "fast"\n' + s, "planner"),
    (lambda s: s + "tracker = 5\n", "agents[0].tracker"),
    (lambda s: s + "\n[tracker]\nhorizon = 5\ncontrol_horizon = 6\n", "tracker"),
    (lambda s: s + "\n[camera]\nwidth = 0\n", "camera"),
    (lambda s: s + '\n[[faults]]\nat = 1.0\nkind = "blackout"\nagents = 5\n',
     "faults[0].agents"),
    (lambda s: s + '\n[[faults]]\nat = 1.0\nkind = "partition"\ngroups = [5, 6]\n',
     "faults[0].groups"),
    (lambda s: s + '\n[[faults]]\nat = 1.0\nkind = "drop"\npairs = [5]\n', "faults[0].pairs"),
    (lambda s: s + '\n[[faults]]\nat = 1.0\nkind = "blackout"\nagents = [[1]]\n',
     "faults[0].agents[0]"),
]


@pytest.mark.parametrize("edit, key", [
    (lambda s: "bogus = 1\n" + s, "bogus"),
    (lambda s: s + "bogus = 1\n", "agents[0].bogus"),
    (lambda s: s.replace('radius = 0.5', 'radius = "big"'), "obstacles[0].radius"),
    (lambda s: s.replace('goal = [9.0, 9.0]', ''), "agents[0].goal"),
    (lambda s: s.replace('start = [1.0, 1.0]', 'start = [5.0, 5.2]'), "agents[0].start"),
    (lambda s: s.replace('start = [1.0, 1.0]', 'start = [-3.0, 1.0]'), "agents[0].start"),
    (lambda s: s + '\n[[agents]]\nid = "a2"\nstart = [1.1, 1.0]\ngoal = [2.0, 8.0]\n',
     "agents[1].start"),
    (lambda s: s + '\n[[agents]]\nid = "a1"\nstart = [3.0, 1.0]\ngoal = [2.0, 8.0]\n',
     "agents[1].id"),
    (lambda s: s + '\n[[agents]]\nid = "a2"\nstart = [3.0, 1.0]\ngoal = [9.0, 8.95]\n',
     "agents[1].goal"),
    (lambda s: s.replace('type = "cylinder"', 'type = "sphere"'), "obstacles[0].type"),
    (lambda s: s + "\n[robot]\nradius = -1\n", "robot"),
    (lambda s: s + "\n[robot]\nwheel_size = 1\n", "robot.wheel_size"),
    (lambda s: s + "\n[planner]\nkind = \"magic\"\n", "planner.kind"),
    (lambda s: s.replace('id = "a1"', 'id = "a/1"'), "agents[0].id"),
    (lambda s: s + '\n[[faults]]\nat = 1.0\nkind = "blackout"\nagents = ["nobody"]\n',
     "faults[0].agents[0]"),
    # wrong types and values that a parameter class checks in __post_init__
    *WRONG_SHAPES,
])
def test_bad_input_names_file_and_key(tmp_path, edit, key):
    with pytest.raises(ScenarioError) as exc:
        _load(tmp_path, edit(BASE))
    msg = str(exc.value)
    assert "bad.toml" in msg and f": {key}" in msg and "\n" not in msg


def test_goals_closer_than_two_footprints_are_warned_about(tmp_path):
    near = _load(tmp_path, BASE + '\n[[agents]]\nid = "a2"\nstart = [3.0, 1.0]\n'
                 'goal = [9.0, 8.7]\n')
    assert any("a1 and a2" in w and "0.30 m apart" in w for w in near.warnings)
    apart = _load(tmp_path, BASE + '\n[[agents]]\nid = "a2"\nstart = [3.0, 1.0]\n'
                  'goal = [9.0, 8.5]\n')
    assert not any("goals" in w for w in apart.warnings)


def test_not_toml(tmp_path):
    with pytest.raises(ScenarioError, match="bad.toml: not valid TOML"):
        _load(tmp_path, "this is [not toml")


def test_unknown_name():
    with pytest.raises(ScenarioError, match="no such file or built-in"):
        load_scenario("no-such-scenario")


def test_overrides_apply_to_every_agent():
    sc = load_scenario("paper-random").with_overrides(seed=7, planner="baseline")
    assert sc.seed == 7 and all(a.kinds["planner"] == "baseline" for a in sc.agents)


def test_per_agent_section_override(tmp_path):
    text = BASE.replace('goal = [9.0, 9.0]', 'goal = [9.0, 9.0]\ntracker = {kind = "none"}')
    sc = _load(tmp_path, text)
    assert sc.agents[0].kinds["tracker"] == "none"


@pytest.mark.parametrize("edit, key", WRONG_SHAPES)
def test_cli_bad_scenario_exits_2_with_one_line(tmp_path, capsys, edit, key):
    from agv_tools.cli import main

    p = tmp_path / "bad.toml"
    p.write_text(edit(BASE))
    with pytest.raises(SystemExit) as exc:      # refused before any process is started
        main(["run", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert err.count("\n") == 1 and f"bad.toml: {key}:" in err
    assert not (tmp_path / "out").exists()


def test_set_changes_fleet_wide_tables_and_an_agents_own_table_still_wins(tmp_path):
    from world_sim.scenario import apply_settings, parse_scenario, scenario_data

    data, _ = scenario_data("paper-random")
    data["agents"][0]["planner"] = {"replan_every": 3}
    changed = apply_settings(data, ["planner.replan_every=2", "planner.dist_mode=clearance",
                                    "mapping.pixel_stride = 2", "robot.v_max=0.5"])
    assert "replan_every" not in data.get("planner", {})          # the input is not changed
    sc = parse_scenario(changed, "x.toml")
    own, *rest = sc.agents
    assert own.sections["planner"].replan_every == 3
    assert {a.sections["planner"].replan_every for a in rest} == {2}
    assert {a.sections["planner"].dist_mode for a in sc.agents} == {"clearance"}
    assert {a.sections["mapping"].pixel_stride for a in sc.agents} == {2}
    assert {a.robot.v_max for a in sc.agents} == {0.5}


@pytest.mark.parametrize("item, says", [("planner", "TABLE.KEY=VALUE"),
                                        ("plan.replan_every=2", "no table 'plan'"),
                                        ("planner.a.b=1", "TABLE.KEY=VALUE")])
def test_a_bad_set_is_named(item, says):
    from world_sim.scenario import apply_settings

    with pytest.raises(ScenarioError, match=f"--set {item}: .*{says}"):
        apply_settings({}, [item])


def test_cli_run_set_writes_the_changed_scenario_and_refuses_a_bad_value(tmp_path, capsys):
    from agv_tools.cli import _materialise, main

    path = _materialise("paper-random", None, None, tmp_path / "ok",
                        ["planner.replan_every=2"])
    assert load_scenario(path).agents[0].sections["planner"].replan_every == 2
    with pytest.raises(SystemExit) as exc:
        main(["run", "paper-random", "--out", str(tmp_path / "bad"),
              "--set", "planner.replan_every=0"])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "Traceback" not in err
    assert "paper-random with --set planner.replan_every=0: planner:" in err
    assert not (tmp_path / "bad").exists()


def test_a_run_folder_keeps_the_scenario_it_ran_and_not_an_earlier_runs(tmp_path):
    from agv_tools.cli import _materialise, keep_scenario

    out = tmp_path / "run"
    floor = tmp_path / "floor.toml"
    floor.write_text(BASE.replace('name = "t"\n', ""))     # named by its file's stem
    kept = keep_scenario(str(floor), out)
    sc = load_scenario(str(kept))
    assert kept == out / "scenario.toml"
    assert sc.name == "floor" and sc.agents[0].goal == (9.0, 9.0)
    # a built-in run into the same folder replaces the file's copy
    assert load_scenario(str(keep_scenario("pillar", out))).name == "pillar"
    # a `--set` scenario is written there already, and stays as written
    path = _materialise("pillar", None, None, out, ["planner.replan_every=2"])
    assert keep_scenario(path, out) == kept
    assert load_scenario(str(kept)).agents[0].sections["planner"].replan_every == 2


@pytest.mark.parametrize("edit, key", [
    ("[robot]\nv_min = -0.3\n", "robot.v_min"),
    ("v_min = -0.3\n", "agents[0].v_min"),
])
def test_a_reversing_robot_is_refused_for_a_planner_that_drives_forward_only(tmp_path, edit, key):
    """Allowed to reverse, the DWA backed an AGV into a wall in a one-lane aisle: its braking
    and turning on the spot take the window's lowest speed as the braking one. The scenario
    names the key; the ORCA planner, which declares no such limit, takes the robot."""
    text = BASE + edit if edit.startswith("v_min") else BASE.replace('name = "t"\n',
                                                                     'name = "t"\n' + edit)
    with pytest.raises(ScenarioError, match=rf"bad.toml: {re.escape(key)}: the improved planner "
                                            r"drives forward only"):
        _load(tmp_path, text)
    sc = _load(tmp_path, text.replace('name = "t"\n', 'name = "t"\n[planner]\nkind = "orca"\n'))
    assert sc.agents[0].robot.v_min == -0.3
    with pytest.raises(ScenarioError, match=r"a1: robot.v_min \(with --planner baseline\)"):
        sc.with_overrides(planner="baseline")
