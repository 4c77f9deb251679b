"""summarize / export / replay schedule / view on a small synthetic fleet log (no network)."""
import base64
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from agv_tools.json_export import export, to_json_value
from agv_tools.mcap_log import LogMessage, McapLog, McapRecorder
from agv_tools.replay import replay_schedule
from agv_tools.summarize_cli import summarize
from agv_tools.summary_builder import SummaryBuilder
from agv_tools.viewer import convert, region_outline
from mcap.reader import make_reader

from agv_agent import protocol
from agv_agent.protocol import Keys

K = Keys()
TICKS = 30
DT = 0.1


def start_detail() -> dict:
    return {
        "scenario": "synthetic", "seed": 7, "mode": "lockstep", "duration_s": 10.0,
        "planner": "improved", "bounds": [-1.0, -3.0, 6.0, 3.0], "comm_range": 6.0,
        "obstacles": [{"type": "cylinder", "center": [2.5, 2.0], "radius": 0.5, "height": 1.0},
                      {"type": "box", "center": [2.5, -2.0], "size": [1.0, 0.4], "yaw": 0.3,
                       "height": 1.0}],
        "agents": ["agv1", "agv2"],
        "agents_info": {a: {"radius": 0.2, "goal": [5.0, y], "start": [0.0, y, 0.0],
                            "priority": p, "goal_tolerance": 0.15,
                            "kinds": {"planner": "improved"}}
                        for a, y, p in (("agv1", 0.5, 2), ("agv2", -0.5, 1))},
    }


def fleet_traffic() -> list[tuple[str, bytes]]:
    """Two AGVs driving +x side by side, one collision, both arrive, run ends."""
    out = [(K.events, protocol.encode("events", tick=0, t=0.0, kind="start",
                                      detail=start_detail()))]
    for k in range(TICKS + 1):
        t = k * DT
        xs = {a: min(5.0, 0.18 * t * 10 / 3) for a in ("agv1", "agv2")}
        ys = {"agv1": 0.5 - 0.02 * k, "agv2": -0.5 + 0.02 * k}
        out.append((K.truth, protocol.encode(
            "truth", tick=k, t=t, agents={a: [xs[a], ys[a], 0.0, 0.6, 0.0] for a in xs},
            sub={a: [[xs[a] - 0.01 * j, ys[a], 0.0] for j in (2, 1, 0)] for a in xs},
            status={a: "driving" for a in xs})))
        out.append((K.links, protocol.encode("links", tick=k, t=t, hear={
            "agv1": {"agv2": [0.0, 1.0]}, "agv2": {"agv1": [0.0, 1.0]} if k % 2 else {}})))
        for a, x in xs.items():
            out.append((K.sense(a), protocol.encode("sense", tick=k, t=t, enc=[k, k],
                                                    depth=b"\x89PNG" + bytes(50), hear={})))
            out.append((K.state(a), protocol.encode(
                "state", id=a, tick=k, t=t, pose=[x, ys[a], 0.0], v=0.6, w=0.0,
                vd=[0.5, 0.7, -0.2, 0.2], radius=0.2, priority=1,
                mode="yielding" if (a == "agv2" and 10 < k < 15) else "driving",
                goal=[5.0, 0.0], plan_ms=1.0 + 0.01 * k)))
            out.append((K.plan(a), protocol.encode(
                "plan", id=a, tick=k, t=t, traj=[[x + 0.1 * j, ys[a], 0.0] for j in range(5)],
                mpc=[[x + 0.1 * j, ys[a], 0.0] for j in range(4)])))
            out.append((K.cmd(a), protocol.encode("cmd", tick=k, v=0.6, w=0.0)))
            if k % 10 == 0:
                out.append((K.stats(a), protocol.encode(
                    "stats", id=a, tick=k, t=t, counters={"cycles": float(k),
                                                          "control_effort": 0.5})))
        if k == 20:
            out.append((K.events, protocol.encode("events", tick=k, t=t, kind="collision",
                                                  a="agv1", b="agv2", xy=[2.0, 0.0])))
    out.append((K.events, protocol.encode("events", tick=TICKS, t=TICKS * DT, kind="arrived",
                                          a="agv1", xy=[5.0, 0.0])))
    out.append((K.events, protocol.encode("events", tick=TICKS, t=TICKS * DT, kind="run_end",
                                          detail={"reason": "timeout", "ticks": TICKS,
                                                  "deadline_misses": {"agv1": 0, "agv2": 1}})))
    return out


@pytest.fixture(scope="module")
def fleet_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("log") / "fleet.mcap"
    rec = McapRecorder(path)
    for key, payload in fleet_traffic():
        assert rec.on_sample(key, payload)
    rec.close()
    return path


def test_summarize_of_a_log_equals_the_live_builder(fleet_log):
    live = SummaryBuilder()
    for key, payload in fleet_traffic():
        t = K.message_type(key)
        live.feed(t, protocol.decode(t, payload))
    expected = live.summary()
    got = summarize(fleet_log)
    assert got == expected
    assert got["collisions"] == [{"t": 2.0, "a": "agv1", "b": "agv2"}]
    assert got["agents"]["agv1"]["reached"] and not got["agents"]["agv2"]["reached"]
    assert got["agents"]["agv2"]["modes"]["yielding"] == 4
    assert got["min_separation_m"] is not None and got["min_separation_m"] < 0.6


def test_frames_that_overtake_the_start_event_still_count():
    """The launcher that does not record takes events and truth on separate subscriptions, so
    the first frames can arrive before the start event: the summary must be the same."""
    def build(traffic):
        b = SummaryBuilder()
        for key, payload in traffic:
            t = K.message_type(key)
            b.feed(t, protocol.decode(t, payload))
        return b.summary()
    traffic = fleet_traffic()
    start, first_truth = traffic[0], traffic[1]
    assert K.message_type(first_truth[0]) == "truth"
    # the start pose is the closest either AGV comes to the wall, so a lost frame would show
    early = [first_truth, next(m for m in traffic if K.message_type(m[0]) == "state"), start]
    reordered = early + [m for m in traffic[1:] if m not in early]
    assert build(reordered) == build(traffic)


def test_a_killed_world_is_the_end_reason_from_the_log_alone():
    """No run_end comes after a kill_world fault: the log's summary says world_killed, as the
    launcher's summary.json does, not "incomplete"."""
    traffic = [(k, p) for k, p in fleet_traffic()
               if not (k == K.events and protocol.decode("events", p)["kind"] == "run_end")]
    b = SummaryBuilder()
    for key, payload in traffic:
        t = K.message_type(key)
        b.feed(t, protocol.decode(t, payload))
    assert b.summary()["end_reason"] == "incomplete"
    b.feed("events", {"tick": TICKS, "t": TICKS * DT, "kind": "fault_start",
                      "detail": {"kind": "kill_world", "at": 1.0, "duration": 10.0}})
    assert b.summary()["end_reason"] == "world_killed" and not b.summary()["success"]
    b.feed("events", {"tick": TICKS, "t": TICKS * DT, "kind": "run_end",
                      "detail": {"reason": "timeout"}})         # a world that only announced it
    assert b.summary()["end_reason"] == "timeout"


def test_summarize_cli_writes_the_file(fleet_log, tmp_path):
    out = tmp_path / "s.json"
    p = subprocess.run([sys.executable, "-m", "agv_tools.cli", "summarize", str(fleet_log),
                        "-o", str(out)], check=False, capture_output=True, text=True,
                       timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(out.read_text()) == summarize(fleet_log)
    assert p.stdout == ""


def test_foxglove_export_is_json_with_the_same_schemas_and_base64_bytes(fleet_log, tmp_path):
    out = tmp_path / "fox.mcap"
    result = export(fleet_log, out)
    n = len(fleet_traffic())
    assert result["messages"] == n and result["skipped"] == 0
    with open(out, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary.statistics.message_count == n
        assert {c.message_encoding for c in summary.channels.values()} == {"json"}
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        for schema in summary.schemas.values():
            assert json.loads(schema.data) == protocol.json_schema(schema.name.split(".")[1])
        for _, _channel, message in reader.iter_messages(topics=[K.sense("agv1")]):
            obj = json.loads(message.data)
            assert base64.b64decode(obj["depth"]) == b"\x89PNG" + bytes(50)
            break
    originals = [m.log_time_ns for m in McapLog(fleet_log).messages()]
    assert [m.log_time_ns for m in McapLog(out).messages()] == originals
    export(fleet_log, tmp_path / "nobytes.mcap", drop_bytes=True)
    m = next(m for m in McapLog(tmp_path / "nobytes.mcap").messages()
             if m.key == K.sense("agv1"))
    assert "depth" not in json.loads(m.data) and json.loads(m.data)["enc"] == [0, 0]


def test_json_values_never_contain_nan_or_bytes():
    assert to_json_value({"a": [1.0, math.nan, b"\x00"], "b": math.inf}) == \
        {"a": [1.0, None, "AA=="], "b": None}


def _msg(t: float, wall: float, msg_type="truth", seq=0) -> LogMessage:
    return LogMessage(K.truth, msg_type, round(t * 1e9), round(wall * 1e9), seq, b"")


def test_replay_schedule_keeps_the_sim_timing_scaled_by_speed():
    msgs = [_msg(t, 100 + t / 4) for t in (0.0, 0.1, 0.2, 1.0)]
    assert [round(d, 6) for d, _ in replay_schedule(msgs, 1.0)] == [0.0, 0.1, 0.2, 1.0]
    assert [round(d, 6) for d, _ in replay_schedule(msgs, 2.0)] == [0.0, 0.05, 0.1, 0.5]
    assert [d for d, _ in replay_schedule(msgs, 0.0)] == [0.0] * 4            # ASAP
    wall = [round(d, 6) for d, _ in replay_schedule(msgs, 1.0, clock="wall")]
    assert wall == [0.0, 0.025, 0.05, 0.25]


def test_replay_schedule_windows_and_latches_events_and_never_goes_back():
    msgs = [_msg(0.0, 0, "events"), _msg(0.5, 0), _msg(1.0, 0), _msg(0.9, 0),   # a lagger
            _msg(1.5, 0), _msg(2.5, 0), _msg(1.2, 0, "events")]
    got = [(round(d, 6), m.log_time_ns / 1e9) for d, m in
           replay_schedule(msgs, 1.0, t_from=1.0, t_to=2.0)]
    # the start event goes first at once; 0.5 is before the window; 0.9 (< from) is dropped;
    # 2.5 is after it; the offsets are relative to the first message in the window
    assert got == [(0.0, 0.0), (0.0, 1.0), (0.5, 1.5), (0.5, 1.2)]


def test_v_d_region_is_a_closed_sector_ahead_of_the_agv():
    s = {"id": "a", "pose": [1.0, 2.0, 0.0], "v": 0.5, "w": 0.0, "vd": [0.4, 0.6, -0.2, 0.3],
         "radius": 0.2, "priority": 1, "mode": "driving", "goal": [5.0, 0.0]}
    pts = region_outline(s, 1.0)
    assert pts.shape[1] == 2 and (pts[0] == pts[-1]).all() and (pts[0] == [1.0, 2.0]).all()
    far = pts[1:-1]
    assert abs(np.hypot(*(far - [1.0, 2.0]).T).max() - 0.6) < 1e-9    # v_hi * tau
    assert far[:, 0].min() > 1.0                                          # ahead of it


def test_view_writes_an_rrd_that_rerun_verifies(fleet_log, tmp_path):
    out = tmp_path / "fleet.rrd"
    result = convert(fleet_log, out)
    assert result["messages"] == len(fleet_traffic()) and out.stat().st_size > 0
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if rerun is None:
        pytest.skip("rerun CLI not installed")
    v = subprocess.run([rerun, "rrd", "verify", str(out)], check=False, capture_output=True,
                       text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr
    printed = subprocess.run([rerun, "rrd", "print", str(out)], check=False, capture_output=True,
                             text=True, timeout=120).stdout
    for path in ("/world/agv1/body", "/world/agv2/heading", "/world/agv1/dwa",
                 "/world/agv2/mpc", "/world/agv1/vd_region", "/world/links",
                 "/world/collisions", "/world/obstacles/cylinders", "/world/obstacles/boxes",
                 "/plots/v/agv1", "/plots/w/agv2", "/plots/separation/agv1", "/events"):
        assert f" {path} " in printed, path


def test_snapshot_png_draws_the_same_log(fleet_log, tmp_path):
    from agv_tools.viewer import render_snapshot

    out = tmp_path / "snap.png"
    result = render_snapshot(fleet_log, out, at=2.0)
    assert result["at"] == 2.0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 20_000


def test_trace_says_what_is_missing(tmp_path, capsys):
    from agv_tools.cli import main

    assert main(["trace", str(tmp_path), "--agent", "agv1"]) == 2
    err = capsys.readouterr().err
    assert "fleet.mcap: no log" in err and "--no-record" in err
