"""Process faults and liveliness over real Zenoh: `agv-fleet run` carries out the
kill_agent / kill_world faults, scheduled or injected with `agv-fleet inject`; the recorded MCAP
shows what the world and the agents did about it."""
import json
import math
from collections import defaultdict
from pathlib import Path

import pytest
from agv_tools.mcap_log import McapLog
from agv_tools.summary_builder import without_timing
from fleet import bus_session, run, running_fleet

pytestmark = pytest.mark.integration

# agv2 stands on agv1's way and its process is killed at t = 1 s (for good): the world must
# brake it and agv1 must get round it on what it last heard. agv3 drives beside them; its
# process is killed at t = 2 s and started again at t = 4 s: it must rejoin and arrive.
# agv2's process dies on agv1's way; agv3's dies and is restarted (a file: the README's
# dead-AGV figures come from `agv-fleet run` of it)
KILL = (Path(__file__).parent / "scenarios" / "dead_agv_in_the_way.toml").read_text()

KILL_WORLD = """
name = "kill-world"
duration_s = 60.0
seed = 3
[world]
bounds = [-1.0, -2.0, 30.0, 5.0]
[[agents]]
id = "agv1"
start = [0.0, 0.0, 0.0]
goal = [28.0, 0.0]
[[agents]]
id = "agv2"
start = [0.0, 3.0, 0.0]
goal = [28.0, 3.0]
[[faults]]
kind = "kill_world"
at = 2.0
"""


def _log(path):
    events, truth, cmds, states = [], [], defaultdict(list), defaultdict(list)
    for m, msg in McapLog(path).decoded():
        if m.msg_type == "events":
            events.append(msg)
        elif m.msg_type == "truth":
            truth.append(msg)
        elif m.msg_type == "cmd":
            cmds[m.key.split("/")[2]].append(msg)
        elif m.msg_type == "state" and not msg.get("hello"):
            states[msg["id"]].append(msg)
    return events, truth, cmds, states


def assert_held_at_rest(truth, agent: str, lost_tick: int, joined_tick: int) -> int:
    """The world held `agent` lost and at rest from its braking distance after `lost_tick`
    until it rejoined; returns the braking allowance in ticks."""
    by_tick = {m["tick"]: m for m in truth}
    brake_ticks = math.ceil(0.8 / 1.0 / 0.1) + 2                  # v_max / brake decel + slack
    down = [by_tick[k] for k in range(lost_tick + brake_ticks, joined_tick) if k in by_tick]
    assert down, f"{agent} was not down long enough to check the brake"
    assert all(m["status"][agent] == "lost" and abs(m["agents"][agent][3]) < 1e-6
               for m in down)
    return brake_ticks


def _run(tmp_path, text, *flags):
    (tmp_path / "s.toml").write_text(text)
    p = run("run", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"), "--quiet",
            "--map", "prior", *flags, timeout=240)
    assert p.returncode == 0, p.stderr
    return json.loads((tmp_path / "out" / "summary.json").read_text()), _log(
        tmp_path / "out" / "fleet.mcap")


def test_killed_agent_is_braked_avoided_and_a_restarted_one_rejoins(tmp_path):
    summary, (events, truth, _, states) = _run(tmp_path, KILL, "--planner", "improved")
    kinds = [(e["kind"], e.get("a")) for e in events]
    assert ("agent_lost", "agv2") in kinds and ("agent_joined", "agv2") not in kinds
    lost3 = next(e for e in events if e["kind"] == "agent_lost" and e.get("a") == "agv3")
    joined3 = next(e for e in events if e["kind"] == "agent_joined" and e.get("a") == "agv3")
    end3 = next(e for e in events if e["kind"] == "fault_end"
                and e["detail"].get("agents") == ["agv3"])
    assert lost3["tick"] < end3["tick"] <= joined3["tick"]       # restarted after the fault
    # lockstep holds the clock while the process starts: it rejoins within a period or two,
    # however long the start takes (the fleet used to run on, and on a loaded machine it
    # finished before agv3 was back)
    assert joined3["tick"] <= end3["tick"] + 2

    # the world holds a lost AGV at rest: agv3 braked while its process was away
    brake_ticks = assert_held_at_rest(truth, "agv3", lost3["tick"], joined3["tick"])
    after = [m for m in truth if m["tick"] > lost3["tick"] + brake_ticks]
    assert all(m["status"]["agv2"] == "lost" and abs(m["agents"]["agv2"][3]) < 1e-6
               for m in after)

    # agv1 got round the dead agv2 (it stood on agv1's straight way) and everyone arrived
    assert summary["success"] and not summary["collisions"], summary["collisions"]
    gap = min(math.dist(m["agents"]["agv1"][:2], m["agents"]["agv2"][:2]) for m in truth)
    assert gap > 0.4                                              # both radii 0.2
    assert max(m["agents"]["agv1"][0] for m in truth) > 9.0

    # the restarted agv3 is a fresh process: its own tick count resumes at the world's tick
    rejoined = [s for s in states["agv3"] if s["tick"] >= joined3["tick"]]
    assert rejoined and summary["agents"]["agv3"]["reached"]
    assert summary["exit_codes"]["agv2"] != 0 and summary["exit_codes"]["agv3"] == 0


def test_killing_the_world_brakes_the_agents_and_they_exit(tmp_path):
    summary, (events, truth, cmds, states) = _run(tmp_path, KILL_WORLD, "--planner", "baseline")
    assert summary["end_reason"] == "world_killed"
    # the log alone gives the same summary, though it has no run_end
    p = run("summarize", str(tmp_path / "out" / "fleet.mcap"), timeout=120)
    assert p.returncode == 0, p.stderr
    live = {k: v for k, v in summary.items() if k != "exit_codes"}   # launcher-only field
    assert without_timing(json.loads(p.stdout)) == without_timing(live)
    assert any(e["kind"] == "fault_start" and e["detail"]["kind"] == "kill_world"
               for e in events)
    assert not [e for e in events if e["kind"] == "run_end"]      # the world never ended it
    last_truth = max(m["tick"] for m in truth)
    for agent in ("agv1", "agv2"):
        assert summary["exit_codes"][agent] == 1                  # left after --world-timeout
        moving = [c for c in cmds[agent] if c["v"] > 0.1]
        assert moving, "the agent never drove"
        last = cmds[agent][-1]                                    # its very last command
        assert (last["v"], last["w"]) == (0.0, 0.0)
        assert last["tick"] >= last_truth - 1                     # answering its last sense
        assert states[agent][-1]["tick"] <= last["tick"]          # no planning after that
    # ... and it braked within one control period after its sense timeout (1 s): the
    # recorder's receipt times of the world's last sense to it and of its zero command
    last_sense, last_cmd = {}, {}
    for m, _msg in McapLog(tmp_path / "out" / "fleet.mcap").decoded():
        if m.msg_type in ("sense", "cmd"):
            (last_sense if m.msg_type == "sense" else last_cmd)[m.key.split("/")[2]] = \
                m.publish_time_ns
    for agent in ("agv1", "agv2"):
        gap = (last_cmd[agent] - last_sense[agent]) / 1e9
        # 0.9: the brake, not the normal answer; 1.5: timeout + one period (0.1 s) + 0.4 s of
        # scheduling slack for a loaded 2-core machine (measured here: 1.00 s and 1.01 s)
        assert 0.9 <= gap <= 1.5, (agent, gap)


def test_kill_agent_and_kill_world_injected_at_runtime(tmp_path):
    """The same process faults, sent with `agv-fleet inject` into a running realtime fleet:
    agv2's process is killed and restarted (braked while away, rejoins), then the world is
    killed (the agents brake and exit)."""
    (tmp_path / "s.toml").write_text(KILL_WORLD.split("[[faults]]")[0])    # no scheduled fault
    out = tmp_path / "out"
    with running_fleet(tmp_path / "s.toml", out, "--map", "prior", "--planner", "baseline",
                       "--realtime") as fleet:
        endpoint = (out / "endpoint").read_text().strip()
        with bus_session(endpoint) as bus:
            kill = run("inject", "kill_agent", "--agents", "agv2", "--duration", "2",
                       "--restart", "--run", str(out), "--timeout", "60", timeout=90)
            assert kill.returncode == 0, kill.stderr
            bus.wait_for(lambda b: [e for e in b.events("agent_joined") if e.get("a") == "agv2"],
                         90, "the restarted agv2 to rejoin")
        world = run("inject", "kill_world", "--run", str(out), "--timeout", "60", timeout=90)
        assert world.returncode == 0, world.stderr
        fleet.wait(timeout=120)
    assert fleet.returncode == 0, fleet.stderr.read() if fleet.stderr else ""
    summary = json.loads((out / "summary.json").read_text())
    events, truth, cmds, _ = _log(out / "fleet.mcap")

    start = next(e for e in events if e["kind"] == "fault_start"
                 and e["detail"]["kind"] == "kill_agent")
    assert start["detail"]["agents"] == ["agv2"] and start["detail"]["restart"] is True
    lost2 = next(e for e in events if e["kind"] == "agent_lost" and e.get("a") == "agv2")
    end = next(e for e in events if e["kind"] == "fault_end"
               and e["detail"]["kind"] == "kill_agent")
    joined2 = next(e for e in events if e["kind"] == "agent_joined" and e.get("a") == "agv2")
    assert start["tick"] <= lost2["tick"] and end["tick"] <= joined2["tick"]
    assert lost2["tick"] < joined2["tick"]
    assert_held_at_rest(truth, "agv2", lost2["tick"], joined2["tick"])

    assert summary["end_reason"] == "world_killed"
    assert any(e["kind"] == "fault_start" and e["detail"]["kind"] == "kill_world"
               for e in events)
    assert not [e for e in events if e["kind"] == "run_end"]
    for agent in ("agv1", "agv2"):
        assert summary["exit_codes"][agent] == 1                  # left after --world-timeout
        assert (cmds[agent][-1]["v"], cmds[agent][-1]["w"]) == (0.0, 0.0)
