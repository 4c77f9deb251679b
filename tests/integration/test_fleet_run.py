"""`agv-fleet run` end to end: a world and one process per AGV over real Zenoh on loopback."""
import json
import signal
import subprocess
import time

import pytest
from agv_tools.mcap_log import McapLog
from agv_tools.summary_builder import without_timing
from fleet import alive, children_of, cli, run, run_fleet

pytestmark = pytest.mark.integration


def test_one_agv_reaches_its_goal_around_a_pillar(tmp_path):
    s = run_fleet("pillar", tmp_path, "--planner", "baseline", "--map", "prior")
    a = s["agents"]["agv1"]
    assert s["success"] and a["reached"] and not s["collisions"]
    assert a["min_obstacle_clearance_m"] > 0
    assert a["path_length_m"] > 6.0          # it went around, not through, the pillar


def test_paper_random_baseline_runs_to_completion_and_writes_its_files(tmp_path):
    s = run_fleet("paper-random", tmp_path, "--planner", "baseline", "--map", "prior")
    for name in ("summary.json", "fleet.mcap", "trajectories.png"):
        assert (tmp_path / name).stat().st_size > 0
    assert s["scenario"] == "paper-random" and s["planner"] == "baseline"
    assert s["mode"] == "lockstep" and s["end_reason"] in ("all_arrived", "all_stopped",
                                                           "timeout")
    assert set(s["agents"]) == {"agv1", "agv2", "agv3"}
    for key in ("success", "collisions", "min_separation_m", "makespan_s", "timing"):
        assert key in s
    assert all(code == 0 for code in s["exit_codes"].values()), s["exit_codes"]
    # the fleet's pooled state latency is there and ordered; its median lies below the worst
    # agent's own p99. (Not its p99: that is read at a bin's upper edge from all deliveries,
    # the agents' by linear interpolation from their own, and in the sparse tail of a short
    # run the two differ by more than a bin; agv_agent.latency's unit tests pin the pooling.)
    timing = s["timing"]
    worst = max(a["latency_ms_p99"] for a in timing["agents"].values())
    assert 0.0 < timing["latency_ms_p50_fleet"] <= timing["latency_ms_p99_fleet"]
    assert timing["latency_ms_p50_fleet"] <= worst


def test_two_lockstep_runs_of_one_seed_are_identical(tmp_path):
    a = run_fleet("paper-random", tmp_path / "a", "--planner", "baseline", "--map", "prior",
                  "--seed", "3")
    b = run_fleet("paper-random", tmp_path / "b", "--planner", "baseline", "--map", "prior",
                  "--seed", "3")
    a.pop("exit_codes"), b.pop("exit_codes")
    assert json.dumps(without_timing(a), sort_keys=True) == json.dumps(without_timing(b),
                                                                      sort_keys=True)
    c = run_fleet("paper-random", tmp_path / "c", "--planner", "baseline", "--map", "prior",
                  "--seed", "4")
    assert without_timing(c)["agents"] != without_timing(a)["agents"]   # the seed matters


def test_a_run_without_recording_summarises_the_same_from_its_four_subscriptions(tmp_path):
    """Not recording, the launcher subscribes only to events, truth, states and stats (so the
    agents publish no plans and the world sends each frame once): the summary must not lose
    anything by it, and every agent's counters must still arrive."""
    flags = ("--planner", "improved", "--map", "prior", "--seed", "2")
    a = run_fleet("paper-random", tmp_path / "a", *flags)
    b = run_fleet("paper-random", tmp_path / "b", *flags, "--no-record")
    assert not (tmp_path / "b" / "fleet.mcap").exists()
    assert set(b["timing"]["agents"]) == {"agv1", "agv2", "agv3"}
    assert all(ag["cycles"] > 0 for ag in b["timing"]["agents"].values())
    a.pop("exit_codes"), b.pop("exit_codes")
    assert json.dumps(without_timing(a), sort_keys=True) == json.dumps(without_timing(b),
                                                                      sort_keys=True)


def test_sigint_to_the_launcher_leaves_no_child_process(tmp_path):
    p = subprocess.Popen(cli("run", "paper-random", "--out", str(tmp_path), "--realtime",
                             "--map", "prior"),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the launcher starts 1 world + 3 agents; wait (bounded) until they all exist
        deadline = time.monotonic() + 60
        kids = set()
        while len(kids) < 4:
            assert time.monotonic() < deadline, "launcher did not start its children"
            assert p.poll() is None, p.communicate()
            kids = children_of(p.pid)
            time.sleep(0.1)   # polling /proc, not synchronising with the fleet
        p.send_signal(signal.SIGINT)
        p.wait(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130
    assert not [k for k in kids if alive(k)], "children left behind"


@pytest.mark.parametrize("args, needle", [
    (["run", "no-such-scenario", "--out", "x"], "no such file or built-in"),
    (["run", "pillar", "--out", "x", "--bogus-flag"], "unrecognized arguments"),
    (["run", "pillar", "--out", "x", "--planner", "magic"], "unknown planner 'magic'"),
])
def test_bad_input_exits_2_with_one_clear_line(args, needle):
    p = run(*args, timeout=60)
    assert p.returncode == 2 and needle in p.stderr and "Traceback" not in p.stderr


def test_bad_scenario_file_names_file_and_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[world]\nbounds = [0, 0, 5, 5]\n[[agents]]\nid = "a"\nstart = [1, 1]\n')
    p = run("run", str(bad), "--out", str(tmp_path / "o"), timeout=60)
    assert p.returncode == 2
    assert "bad.toml: agents[0].goal: missing" in p.stderr and "Traceback" not in p.stderr


def test_realtime_run_senses_each_agent_at_its_own_phase_and_succeeds(tmp_path):
    s = run_fleet("paper-crossroad", tmp_path, "--realtime", "--map", "prior")
    assert s["mode"] == "realtime" and s["success"] and not s["collisions"], s["end_reason"]
    dt, h = 0.1, 0.02                     # paper-crossroad: 10 Hz control, 50 Hz physics
    phase = {}
    for m, msg in McapLog(tmp_path / "fleet.mcap").decoded():
        if m.msg_type == "sense":
            agent = m.key.split("/")[2]
            # t = tick period + the agent's phase, a whole number of physics steps
            offset = round((msg["t"] - msg["tick"] * dt) / h)
            assert abs(msg["t"] - msg["tick"] * dt - offset * h) < 1e-9
            phase.setdefault(agent, set()).add(offset)
    # two agents, five substeps: phases 0 and 2 (index * substeps // agents), fixed
    assert phase == {"agv1": {0}, "agv2": {2}}


def test_bench_fleet_keeps_its_runs_and_a_held_plan_run_traces_exactly(tmp_path):
    """`bench fleet --set planner.replan_every=2 --out DIR --record --pin-agents`: the row,
    the settings it ran with, every agent pinned to one CPU, the kept run folder; and `trace`
    reproduces an AGV that plans every other cycle (the MPC tracking the held plan in
    between) command for command."""
    p = run("bench", "fleet", "--agents", "3", "--seconds", "4", "--record", "--out",
            str(tmp_path), "--set", "planner.replan_every=2", "--pin-agents")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["settings"] == ["planner.replan_every=2"]
    (row,) = out["rows"]
    # (how many deadlines a realtime run misses is the machine's load, not this test's to say)
    assert row["agents"] == 3 and row["collisions"] == 0 and 0.0 <= row["missed_fraction"] <= 1.0
    # an agent process: Zenoh's runtime threads at least, and it switched threads while running
    assert row["os_threads_per_agent"] >= 4 and row["context_switches_per_agent_s"] > 0
    assert out["pin_agents"] and row["cpus_per_agent"] == 1    # each agent on one CPU
    assert 0 < row["pss_mb_mean"] <= row["rss_mb"]             # shared pages split, not more
    run_dir = tmp_path / "agents3" / "run"
    s = json.loads((run_dir / "summary.json").read_text())
    planned = [m for k, m in McapLog(run_dir / "fleet.mcap").decoded()
               if k.msg_type == "state" and m["id"] == "agv1" and not m.get("hello")]
    with_plan = sum("plan_ms" in m for m in planned)
    assert 0.4 * len(planned) <= with_plan <= 0.6 * len(planned)   # every other cycle
    t = run("trace", str(run_dir), "--agent", "agv2", "--json")
    check = json.loads(t.stdout.splitlines()[-1])["check"]
    assert check["first_divergence_tick"] is None
    assert check["exact"] == check["commands"] >= 0.9 * s["sim_time_s"] * 10
