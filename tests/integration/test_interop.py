"""Interop on real runs (real processes over Zenoh on loopback): a recorded camera run exported
for Foxglove and ROS 2 and read back by independent readers, its maps against the agent's own
map rebuilt from its recorded inputs, the live Foxglove server read by a WebSocket client, and
the map key published only while someone subscribes. Every wait is bounded."""
import json
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import zenoh
from agv_tools.foxglove_scene import depth_preview, topics
from agv_tools.launcher import free_port
from agv_tools.map_export import cells_from_pgm
from agv_tools.mcap_log import McapLog
from fleet import cli, run, run_fleet, running_fleet
from interop_readers import decode_foxglove, read_foxglove, with_mcap_ros2, with_rosbags

from agv_agent import map_codec, protocol
from agv_agent.depth_codec import decode_depth
from agv_agent.protocol import Keys
from agv_agent.transport import zenoh_config

pytestmark = pytest.mark.integration
SCENARIO = Path(__file__).parent / "scenarios" / "interop_pair.toml"
AGENTS = ("agv1", "agv2")
K = Keys()
WAIT_S = 120


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    out = tmp_path_factory.mktemp("interop")
    run_fleet(str(SCENARIO), out, "--map", "camera", "--foxglove-mcap",
              str(out / "live_fox.mcap"), "--rerun", str(out / "live.rrd"))
    return out


def log_of(out: Path):
    """(messages by type, in log order) of a run's fleet.mcap."""
    by = {}
    for m, msg in McapLog(out / "fleet.mcap").decoded():
        by.setdefault(m.msg_type, []).append((m, msg))
    return by


def rebuilt_map(out: Path, agent: str, tick: int) -> np.ndarray:
    """The agent's map after tick `tick`, from a fresh AgentBrain fed the log's senses and
    states as the lockstep runtime feeds them (agv_tools.trace does the same)."""
    from agv_tools.trace import load_run

    from agv_agent.brain import AgentBrain
    from agv_agent.link import LinkLayer

    cfg, _, senses, states, _ = load_run(out, agent, str(SCENARIO), "agv")
    brain = AgentBrain(cfg)
    link = LinkLayer(agent, int(cfg["world"]["seed"]), v_max=float(cfg["agent"]["robot"]["v_max"]))
    fed = {tx: 0 for tx in states}
    for sense in senses:
        if sense["tick"] > tick:
            break
        for tx, q in states.items():
            i = fed[tx]
            while i < len(q) and q[i]["tick"] <= sense["tick"] - 1:
                link.receive(q[i])
                i += 1
            fed[tx] = i
        brain.step(sense, link.deliver(sense["tick"], sense["t"], sense["hear"], brain.dt))
    occupied, known, _, _ = brain.map_now()
    return map_codec.cells_of(occupied, known)


def test_maps_in_every_format_are_the_agents_own_map(recorded, tmp_path):
    out = recorded
    maps = [msg for m, msg in log_of(out)["map"] if msg["id"] == "agv1"]
    assert len(maps) >= 5, "a recorded run holds the maps (the recorder subscribes)"
    last = map_codec.decode_map(maps[-1])
    truth = rebuilt_map(out, "agv1", last.tick)
    assert (truth == map_codec.OCCUPIED).sum() > 20, "the camera saw the obstacles"
    assert np.array_equal(last.cells, truth)
    # map_server PGM
    p = run("export-map", str(out), "--agent", "agv1", "-o", str(tmp_path / "agv1"))
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["tick"] == last.tick
    px = cv2.imread(str(tmp_path / "agv1.pgm"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cells_from_pgm(px), truth)
    # Foxglove Grid, written live by the recorder
    grid = read_foxglove(out / "live_fox.mcap")["/agv1/map"][-1][1]
    assert np.array_equal(np.frombuffer(grid.data, np.uint8).reshape(truth.shape), truth)
    # an earlier map with --at
    early = map_codec.decode_map(maps[2])
    p = run("export-map", str(out / "fleet.mcap"), "--agent", "agv1", "--at", str(early.t),
            "-o", str(tmp_path / "early"))
    assert p.returncode == 0, p.stderr
    px = cv2.imread(str(tmp_path / "early.pgm"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cells_from_pgm(px), rebuilt_map(out, "agv1", early.tick))


def test_foxglove_export_and_the_recorder_file_carry_every_channel(recorded, tmp_path):
    out = recorded
    p = run("export", str(out / "fleet.mcap"), "--foxglove", "-o", str(tmp_path / "fox.mcap"))
    assert p.returncode == 0, p.stderr
    exported, live = read_foxglove(tmp_path / "fox.mcap"), read_foxglove(out / "live_fox.mcap")
    assert set(exported) == set(live) == set(topics(AGENTS))
    assert {t: len(v) for t, v in exported.items()} == {t: len(v) for t, v in live.items()}
    by = log_of(out)
    depth = [(m, msg) for m, msg in by["sense"] if m.key == K.sense("agv2") and "depth" in msg]
    images = exported["/agv2/camera/depth"]
    assert len(images) == len(depth)
    assert images[-1][1].data == depth_preview(depth[-1][1]["depth"], depth[-1][1]["intrinsics"])
    assert images[-1][0] == depth[-1][0].log_time_ns
    assert len(exported["/tf"]) == len(by["truth"])
    assert len(exported["/events"]) == len(by["events"])


def test_ros2_export_decodes_with_both_readers_to_the_logs_values(recorded, tmp_path):
    out = recorded
    bag = tmp_path / "ros.mcap"
    p = run("export", str(out / "fleet.mcap"), "--ros2", "-o", str(bag))
    assert p.returncode == 0, p.stderr
    a, b = with_rosbags(bag), with_mcap_ros2(bag)
    assert set(a) == set(b)
    for topic in a:
        assert [t for t, _, _ in a[topic]] == [t for t, _, _ in b[topic]]
    by = log_of(out)
    states = [(m, msg) for m, msg in by["state"] if msg["id"] == "agv1" and not msg.get("hello")]
    for reader in (a, b):
        odom = reader["/agv1/odom"]
        assert len(odom) == len(states)
        for (t, _, o), (m, s) in zip(odom, states, strict=True):
            assert t == m.log_time_ns
            assert o.header.stamp.sec + o.header.stamp.nanosec * 1e-9 == pytest.approx(s["t"])
            assert (o.pose.pose.position.x, o.pose.pose.position.y) == (s["pose"][0],
                                                                        s["pose"][1])
            assert (o.twist.twist.linear.x, o.twist.twist.angular.z) == (s["v"], s["w"])
        cmds = [msg for m, msg in by["cmd"] if m.key == K.cmd("agv2")]
        assert [(c.linear.x, c.angular.z) for _, _, c in reader["/agv2/cmd_vel"]] == [
            (c["v"], c["w"]) for c in cmds]
        frames = [msg for m, msg in by["sense"] if m.key == K.sense("agv1") and "depth" in msg]
        images = reader["/agv1/camera/depth/image_raw"]
        assert len(images) == len(frames)
        img = images[-1][2]
        assert np.array_equal(np.frombuffer(bytes(img.data), "<u2").reshape(img.height,
                                                                            img.width),
                              decode_depth(frames[-1]["depth"]))
        grid = reader["/agv1/map"][-1][2]
        last = map_codec.decode_map([msg for m, msg in by["map"] if msg["id"] == "agv1"][-1])
        assert np.array_equal(np.asarray(grid.data, np.int8).view(np.uint8).reshape(
            last.cells.shape), last.cells)


def test_the_live_rerun_recording_shows_maps_and_depth_images(recorded):
    rerun = Path(sys.executable).parent / "rerun"
    printed = subprocess.run([str(rerun), "rrd", "print", str(recorded / "live.rrd")],
                             check=False, capture_output=True, text=True, timeout=120).stdout
    for path in ("/maps/agv1", "/maps/agv2", "/cameras/agv1/depth", "/cameras/agv2/depth"):
        assert f" {path} " in printed, path


def test_a_truncated_log_exports_what_it_holds_and_says_so(recorded, tmp_path):
    cut = tmp_path / "cut.mcap"
    shutil.copy(recorded / "fleet.mcap", cut)
    with open(cut, "r+b") as f:
        f.truncate(int(cut.stat().st_size * 0.6))
    for flags, dst in ((["--ros2"], "r.mcap"), (["--foxglove"], "f.mcap"), ([], "j.mcap")):
        p = run("export", str(cut), *flags, "-o", str(tmp_path / dst))
        assert p.returncode == 0, p.stderr
        assert "truncated" in p.stderr and json.loads(p.stdout)["truncated_input"] is True
    assert with_rosbags(tmp_path / "r.mcap")["/agv1/odom"]
    assert read_foxglove(tmp_path / "f.mcap")["/tf"]
    p = run("export-map", str(cut), "--agent", "agv1", "-o", str(tmp_path / "m"))
    assert p.returncode == 0 and "truncated" in p.stderr, p.stderr


# ---------------------------------------------------------------------------- live
def foxglove_client(port: int, want: set, fleet: subprocess.Popen, timeout: float) -> dict:
    """Subscribe to every channel the server advertises; topic -> the first message decoded."""
    from websockets.exceptions import WebSocketException
    from websockets.sync.client import connect

    deadline = time.monotonic() + timeout
    while True:         # the server starts with the launcher: connect once it listens
        assert fleet.poll() is None, fleet.communicate()
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                         open_timeout=5)
            break
        except (OSError, WebSocketException):
            assert time.monotonic() < deadline, "the Foxglove server never listened"
            time.sleep(0.2)
    got, subs = {}, {}
    with ws:
        while set(got) < want:
            left = deadline - time.monotonic()
            assert left > 0 and fleet.poll() is None, f"missing {sorted(want - set(got))}"
            try:
                frame = ws.recv(timeout=min(left, 5.0))
            except TimeoutError:
                continue
            if isinstance(frame, str):
                op = json.loads(frame)
                if op.get("op") == "advertise":
                    new = [{"id": len(subs) + i + 1, "channelId": c["id"]}
                           for i, c in enumerate(op["channels"])]
                    for s, c in zip(new, op["channels"], strict=True):
                        subs[s["id"]] = c
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
            elif frame[0] == 1:                      # message data
                sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
                c = subs[sub_id]
                if c["topic"] not in got:
                    got[c["topic"]] = decode_foxglove(c["schemaName"], c["schemaEncoding"],
                                                      frame[13:])
    return got


def test_run_foxglove_serves_every_channel_to_a_websocket_client(tmp_path):
    port = free_port()
    want = set(topics(AGENTS))
    fleet = subprocess.Popen(cli("run", str(SCENARIO), "--map", "camera", "--realtime",
                                 "--no-record", "--quiet", "--foxglove", str(port),
                                 "--out", str(tmp_path)),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        got = foxglove_client(port, want, fleet, WAIT_S)
    finally:
        if fleet.poll() is None:
            fleet.terminate()
        fleet.communicate(timeout=60)
    assert set(got) == want
    assert {tf.child_frame_id for tf in got["/tf"].transforms} >= {"agv1/base_link",
                                                                   "agv2/base_link"}
    assert got["/agv1/map"].column_count == 180 and got["/agv2/camera/depth"].format == "png"
    assert got["/agv1/camera/calibration"].width > 0 and got["/events"].message
    assert "v" in got["/agv1/state"] and "min_m" in got["/fleet/gaps"]
    assert (tmp_path / "foxglove-layout.json").exists()


def test_the_map_key_is_published_only_while_someone_subscribes(tmp_path):
    """Nothing subscribes (no recording, no viewer): no map goes out. A subscriber gets maps;
    once it is gone, the agent's count of maps sent stops growing."""
    cond = threading.Condition()
    stats: list[tuple[float, int]] = []
    maps: list[dict] = []

    def on_stats(sample):
        msg = protocol.decode("stats", sample.payload.to_bytes())
        if msg is not None and msg["id"] == "agv1":
            with cond:
                stats.append((msg["t"], int(msg["counters"]["maps_sent"])))
                cond.notify_all()

    def on_map(sample):
        msg = protocol.decode("map", sample.payload.to_bytes())
        with cond:
            maps.append(msg)
            cond.notify_all()

    def wait(predicate, what: str):
        deadline = time.monotonic() + WAIT_S
        with cond:
            while not predicate():
                left = deadline - time.monotonic()
                assert left > 0 and fleet.poll() is None, f"gave up waiting for {what}"
                cond.wait(min(left, 0.5))

    with running_fleet(SCENARIO, tmp_path, "--map", "camera", "--realtime",
                       "--no-record") as fleet:
        endpoint = (tmp_path / "endpoint").read_text().strip()
        conf = zenoh_config("peer", connect=[endpoint], listen=["tcp/127.0.0.1:0"])
        with zenoh.open(conf) as session:
            stats_sub = session.declare_subscriber(K.stats("agv1"), on_stats)
            wait(lambda: stats and stats[-1][0] >= 2.0, "agv1's stats at t >= 2 s")
            assert stats[-1][1] == 0, "maps went out while nobody subscribed"
            map_sub = session.declare_subscriber(K.map("agv1"), on_map)
            wait(lambda: len(maps) >= 2, "two maps while subscribed")
            assert all(m is not None and m["id"] == "agv1" for m in maps)
            map_sub.undeclare()
            with cond:
                n0 = len(stats)

            def settled():      # the count unchanged over the last 3 s of stats
                after = stats[n0:]
                return len(after) >= 2 and after[-1][0] - 3.0 >= after[0][0] and \
                    len({c for t, c in after if t >= after[-1][0] - 3.0}) == 1

            wait(settled, "agv1's maps_sent to stop growing after the unsubscribe")
            with cond:
                assert stats[-1][1] >= len(maps)
            stats_sub.undeclare()
        fleet.wait(timeout=WAIT_S)
