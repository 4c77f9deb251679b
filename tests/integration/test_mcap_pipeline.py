"""Record -> replay -> record, SIGKILL + recover, summarize and view, on real processes over
Zenoh on loopback. Waits are bounded waits on conditions (a file holding the expected messages,
a process exiting), sized for a loaded 2-core machine."""
import json
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import zenoh
from agv_tools.launcher import free_port
from agv_tools.mcap_log import McapLog
from agv_tools.summary_builder import without_timing
from fleet import bus_session, cli, processes, run, run_fleet

from agv_agent import protocol
from agv_agent.protocol import Keys

pytestmark = pytest.mark.integration
K = Keys()
WAIT_S = 60


def wait_until(predicate, timeout: float, what: str, procs=()):
    deadline = time.monotonic() + timeout
    while True:
        result = predicate()
        if result:
            return result
        for p in procs:
            assert p.poll() is None, f"{what}: a process exited early ({p.returncode})"
        assert time.monotonic() < deadline, f"timed out after {timeout:.0f} s: {what}"
        time.sleep(0.05)


def counts_on_disk(path: Path, scratch: Path) -> Counter:
    """What a reader gets from the file right now (a copy: the writer is still appending)."""
    if not path.exists():
        return Counter()
    shutil.copy(path, scratch)
    return McapLog(scratch).counts()


@pytest.fixture(scope="module")
def pillar_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("pillar")
    # camera map: every sense frame carries its depth PNG, the heaviest traffic there is
    summary = run_fleet("pillar", out, "--map", "camera", "--rerun", str(out / "live.rrd"))
    return out, summary


def test_a_run_log_holds_every_message_the_fleet_published(pillar_run):
    out, _ = pillar_run
    msgs = list(McapLog(out / "fleet.mcap").decoded())
    counts = Counter(m.key for m, _ in msgs)
    end = next(msg for m, msg in msgs if m.msg_type == "events" and msg["kind"] == "run_end")
    ticks = end["detail"]["ticks"]
    final = {msg["id"]: msg for m, msg in msgs if m.msg_type == "stats" and msg.get("final")}
    cycles = int(final["agv1"]["counters"]["cycles"])
    # the world publishes truth and links for ticks 0..N and one sense per agent per tick
    assert counts[K.truth] == counts[K.links] == ticks + 1
    assert counts[K.sense("agv1")] == ticks
    # the camera runs at half the control rate (CameraParams.rate_hz 5 of 10 Hz)
    with_depth = sum("depth" in msg for m, msg in msgs if m.msg_type == "sense")
    assert ticks // 2 <= with_depth <= ticks // 2 + 1
    # the agent answers every tick it got: one state and one cmd per cycle (+ hellos)
    states = [msg for m, msg in msgs if m.key == K.state("agv1") and not msg.get("hello")]
    assert len(states) == cycles == ticks
    assert counts[K.cmd("agv1")] >= cycles
    # plans go out only while someone subscribes (the recorder does): all but the first few
    assert cycles - 2 <= counts[K.plan("agv1")] <= cycles
    assert [m.sequence for m, _ in msgs] == sorted(m.sequence for m, _ in msgs)


def test_summarize_of_the_log_equals_the_run_summary(pillar_run, tmp_path):
    out, summary = pillar_run
    p = run("summarize", str(out / "fleet.mcap"), "-o", str(tmp_path / "s.json"), timeout=120)
    assert p.returncode == 0, p.stderr
    recomputed = json.loads((tmp_path / "s.json").read_text())
    live = {k: v for k, v in summary.items() if k != "exit_codes"}   # launcher-only field
    assert without_timing(recomputed) == without_timing(live)


def test_view_and_export_of_the_log(pillar_run, tmp_path):
    out, _ = pillar_run
    p = run("view", str(out / "fleet.mcap"), "-o", str(tmp_path / "f.rrd"), timeout=120)
    assert p.returncode == 0, p.stderr
    rerun = Path(sys.executable).parent / "rerun"
    for rrd in (tmp_path / "f.rrd", out / "live.rrd"):      # view, and run --rerun (LiveView)
        v = subprocess.run([str(rerun), "rrd", "verify", str(rrd)], check=False,
                           capture_output=True, text=True, timeout=120)
        assert v.returncode == 0, v.stdout + v.stderr
        printed = subprocess.run([str(rerun), "rrd", "print", str(rrd)], check=False,
                                 capture_output=True, text=True, timeout=120).stdout
        assert " /world/agv1/body " in printed and " /world/agv1/dwa " in printed
    p = run("export", str(out / "fleet.mcap"), "-o", str(tmp_path / "fox.mcap"), timeout=120)
    assert p.returncode == 0, p.stderr
    assert McapLog(tmp_path / "fox.mcap").counts() == McapLog(out / "fleet.mcap").counts()


def test_replaying_a_log_into_a_recorder_gives_the_same_messages(pillar_run, tmp_path):
    out, _ = pillar_run
    original = list(McapLog(out / "fleet.mcap").messages())
    want = Counter(m.key for m in original)
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    copy = tmp_path / "replay.mcap"
    rec_argv = cli("record", str(copy), "--listen", endpoint, "--flush-interval", "0.2",
                   "--rerun", str(tmp_path / "replay.rrd"))       # + a live rerun view of it
    with processes(rec_argv, logdir=tmp_path / "logs") as (recorder,):
        rp = subprocess.run(cli("replay", str(out / "fleet.mcap"), "--speed", "0",
                                "--require", "recorder", "--connect", endpoint),
                            check=False, capture_output=True, text=True, timeout=120)
        assert rp.returncode == 0, rp.stderr
        assert json.loads(rp.stdout)["published"] == len(original)
        wait_until(lambda: counts_on_disk(copy, tmp_path / "scratch.mcap") == want, WAIT_S,
                   "the recorder to hold every replayed message", [recorder])
        recorder.send_signal(signal.SIGINT)
        assert recorder.wait(timeout=30) == 0
    rerun = Path(sys.executable).parent / "rerun"
    v = subprocess.run([str(rerun), "rrd", "verify", str(tmp_path / "replay.rrd")],
                       check=False, capture_output=True, text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr
    got = list(McapLog(copy).messages())
    assert Counter(m.key for m in got) == want
    for key in want:   # same payloads, same order, per key
        assert [m.data for m in got if m.key == key] == [m.data for m in original
                                                         if m.key == key]
    # sim (log) times survive the round trip: the recorder takes them from the payloads
    t_orig = {(m.key, m.data): m.log_time_ns for m in original if m.msg_type == "truth"}
    assert all(t_orig[(m.key, m.data)] == m.log_time_ns for m in got if m.msg_type == "truth")


def test_a_sigkilled_recorder_loses_at_most_the_last_flush(tmp_path):
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    path = tmp_path / "killed.mcap"
    scratch = tmp_path / "scratch.mcap"
    agents = [f"agv{i}" for i in range(1, 5)]
    with processes(cli("record", str(path), "--listen", endpoint), logdir=tmp_path / "logs") \
            as (recorder,), bus_session(endpoint) as bus:
        bus.wait_for(lambda b: "recorder" in b.alive, WAIT_S, "the recorder's token")
        pubs = {a: bus.session.declare_publisher(
            K.state(a), congestion_control=zenoh.CongestionControl.BLOCK) for a in agents}

        def publish(ticks):
            for k in ticks:
                for a in agents:
                    pubs[a].put(protocol.encode(
                        "state", id=a, tick=k, t=0.1 * k, pose=[0.0, 0.0, 0.0], v=0.0, w=0.0,
                        vd=[0.0, 0.1, -0.1, 0.1], radius=0.2, priority=1, mode="driving",
                        goal=[1.0, 1.0]))

        publish(range(200))
        flushed = Counter({K.state(a): 200 for a in agents})
        # the recorder flushes on its own (<= 1 s): wait until a reader sees all of it
        wait_until(lambda: counts_on_disk(path, scratch) == flushed, WAIT_S,
                   "the first 200 ticks on disk", [recorder])
        publish(range(200, 300))       # in flight / in the open chunk when the kill comes
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=30)
    as_is = McapLog(path)
    assert all(as_is.counts()[k] >= 200 for k in flushed) and as_is.truncated
    p = run("record", "--recover", str(path), str(tmp_path / "fixed.mcap"), timeout=60)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["truncated"] is True
    fixed = McapLog(tmp_path / "fixed.mcap")
    got = fixed.counts()
    assert not fixed.truncated
    for key in flushed:
        assert 200 <= got[key] <= 300
        ticks = [protocol.decode("state", m.data)["tick"] for m in fixed.messages()
                 if m.key == key]
        assert ticks == list(range(len(ticks)))        # a prefix, nothing missing inside
