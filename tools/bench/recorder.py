"""Benchmark of the MCAP recorder: the message rate it sustains with zero drops.

    agv-fleet bench recorder [--agvs 16] [--seconds 4] [--depth-bytes 10000]

The traffic is a fleet's, tick for tick: per AGV a sense frame (with an incompressible
depth-image-sized blob, camera maps), a state, a plan (chosen DWA trajectory + MPC prediction)
and a cmd; per tick one truth (with physics substeps) and one links table; stats every 10 ticks.
A publisher process sends it over Zenoh on loopback (congestion control BLOCK, as the replay
does) at a ladder of tick rates, 1x, 2x, 4x ... a real-time fleet (10 ticks/s); this process
records it with `McapRecorder` from a Zenoh subscriber, as the launcher does. A rung passes when
every published message is in the file and nothing was dropped. `msgs_per_s` is the highest
rate that passed; `writer_alone` is the writer by itself (on_sample from a thread, no network).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from agv_agent import protocol
from agv_agent.protocol import Keys

REALTIME_TICKS_PER_S = 10.0      # the fleet's control rate
_TEMPLATE_TICKS = 10             # distinct ticks encoded up front, then cycled


def add_arguments(parser) -> None:
    parser.add_argument("--agvs", type=int, default=16, help="fleet size (default 16)")
    parser.add_argument("--seconds", type=float, default=4.0, help="duration of each rung")
    parser.add_argument("--depth-bytes", type=int, default=10_000,
                        help="size of each sense frame's depth image (default 10 kB)")
    parser.add_argument("--max-factor", type=float, default=32.0,
                        help="highest rung, in multiples of a real-time fleet (default 32)")
    parser.add_argument("--ns", default="agvbench", help="key prefix of the bench traffic")


def fleet_ticks(n_agvs: int, depth_bytes: int, ns: str, ticks: int = _TEMPLATE_TICKS,
                seed: int = 0) -> list[list[tuple[str, bytes]]]:
    """`ticks` ticks of a fleet's traffic: [[(key, payload), ...] per tick]."""
    rng = np.random.default_rng(seed)
    k = Keys(ns)
    ids = [f"agv{i + 1}" for i in range(n_agvs)]
    depth = rng.integers(0, 256, depth_bytes, dtype=np.uint8).tobytes()
    out = []
    for tick in range(ticks):
        t = 0.1 * tick
        pose = {a: [float(i), 0.05 * tick, 0.0] for i, a in enumerate(ids)}
        msgs = [(k.truth, protocol.encode(
            "truth", tick=tick, t=t, agents={a: [*pose[a], 0.5, 0.0] for a in ids},
            sub={a: [pose[a]] * 5 for a in ids}, status={a: "driving" for a in ids})),
            (k.links, protocol.encode("links", tick=tick, t=t, hear={
                a: {b: [0.0, 1.0] for b in ids if b != a} for a in ids}))]
        for a in ids:
            traj = [[pose[a][0] + 0.05 * j, pose[a][1], 0.0] for j in range(20)]
            msgs += [
                (k.sense(a), protocol.encode(
                    "sense", tick=tick, t=t, enc=[tick, tick], depth=depth,
                    intrinsics={"fx": 100.0, "fy": 100.0, "cx": 80.0, "cy": 60.0},
                    hear={b: [0.0, 1.0] for b in ids if b != a})),
                (k.state(a), protocol.encode(
                    "state", id=a, tick=tick, t=t, pose=pose[a], v=0.5, w=0.0,
                    vd=[0.4, 0.6, -0.2, 0.2], radius=0.2, priority=1, mode="driving",
                    goal=[10.0, 10.0], plan_ms=2.0)),
                (k.plan(a), protocol.encode("plan", id=a, tick=tick, t=t, traj=traj,
                                            mpc=traj[:15])),
                (k.cmd(a), protocol.encode("cmd", tick=tick, v=0.5, w=0.0)),
            ]
            if tick % 10 == 0:
                msgs.append((k.stats(a), protocol.encode(
                    "stats", id=a, tick=tick, t=t, counters={"cycles": float(tick)})))
        out.append(msgs)
    return out


# ------------------------------------------------------------------ publisher process
def _publisher_main(argv: list[str]) -> int:
    import zenoh
    from agv_tools.replay import _wait_for_tokens

    from agv_agent.transport import zenoh_config

    p = argparse.ArgumentParser()
    p.add_argument("--connect", required=True)
    p.add_argument("--ns", required=True)
    p.add_argument("--agvs", type=int, required=True)
    p.add_argument("--depth-bytes", type=int, required=True)
    p.add_argument("--rates", required=True, help="comma-separated ticks/s, one rung each")
    p.add_argument("--seconds", type=float, required=True)
    a = p.parse_args(argv)
    ticks = fleet_ticks(a.agvs, a.depth_bytes, a.ns)
    keys = Keys(a.ns)
    conf = zenoh_config("peer", connect=[a.connect], listen=["tcp/127.0.0.1:0"])
    with zenoh.open(conf) as session:
        if _wait_for_tokens(session, keys, ["bench-recorder"], 60.0):
            print(json.dumps({"error": "no recorder"}), flush=True)
            return 1
        pubs = {key: session.declare_publisher(
            key, congestion_control=zenoh.CongestionControl.BLOCK)
            for key, _ in ticks[0] + ticks[-1]}
        for rate in (float(r) for r in a.rates.split(",")):
            # wait for the go line from the recorder side: one rung at a time
            if sys.stdin.readline().strip() != "go":
                break
            n_ticks = max(1, int(rate * a.seconds))
            sent = 0
            t0 = time.monotonic()
            for i in range(n_ticks):
                due = t0 + i / rate
                now = time.monotonic()
                if due > now:
                    time.sleep(due - now)
                for key, payload in ticks[i % len(ticks)]:
                    pubs[key].put(payload)
                    sent += 1
            wall = time.monotonic() - t0
            print(json.dumps({"rate": rate, "sent": sent, "ticks": n_ticks, "wall_s": wall}),
                  flush=True)
    return 0


# ------------------------------------------------------------------ bench
def _inproc(ticks, seconds: float) -> dict:
    from agv_tools.mcap_log import McapRecorder

    with tempfile.TemporaryDirectory() as d:
        rec = McapRecorder(Path(d) / "inproc.mcap")
        nbytes = 0
        t0 = time.monotonic()
        while time.monotonic() - t0 < seconds:
            for msgs in ticks:
                if rec.pending > rec.params.queue_size // 2:
                    rec.sync()          # offer no faster than the writer goes: no drops
                for key, payload in msgs:
                    rec.on_sample(key, payload)
                    nbytes += len(payload)
        rec.close()
        wall = time.monotonic() - t0
        return {"msgs_per_s": round(rec.written / wall),
                "mb_per_s": round(nbytes / wall / 1e6, 1),
                "dropped": rec.dropped, "file_mb": round(os.path.getsize(rec.path) / 1e6, 1)}


def run(args) -> dict:
    import zenoh
    from agv_tools.launcher import free_port
    from agv_tools.mcap_log import McapRecorder

    from agv_agent.transport import zenoh_config

    ticks = fleet_ticks(args.agvs, args.depth_bytes, args.ns)
    per_tick = sum(len(t) for t in ticks) / len(ticks)
    bytes_per_tick = sum(len(p) for t in ticks for _, p in t) / len(ticks)
    factors = []
    f = 1.0
    while f <= args.max_factor:
        factors.append(f)
        f *= 2
    rates = [REALTIME_TICKS_PER_S * f for f in factors]
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    keys = Keys(args.ns)
    ladder = []
    best = None
    with tempfile.TemporaryDirectory() as d:
        conf = zenoh_config("peer", listen=[endpoint])
        with zenoh.open(conf) as session:
            rec_box: dict = {}
            lock = threading.Lock()

            def on_sample(sample):
                with lock:
                    r = rec_box.get("rec")
                if r is not None:
                    rec_box["received"] = rec_box.get("received", 0) + 1
                    r.on_sample(str(sample.key_expr), sample.payload.to_bytes())

            sub = session.declare_subscriber(keys.all, on_sample)
            token = session.liveliness().declare_token(keys.alive("bench-recorder"))
            pub = subprocess.Popen(
                [sys.executable, "-m", "agv_tools.bench.recorder", "--connect", endpoint,
                 "--ns", args.ns, "--agvs", str(args.agvs), "--depth-bytes",
                 str(args.depth_bytes), "--rates", ",".join(str(r) for r in rates),
                 "--seconds", str(args.seconds)],
                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
            try:
                for rate, factor in zip(rates, factors, strict=True):
                    path = Path(d) / f"rung{factor:g}.mcap"
                    rec = McapRecorder(path, ns=args.ns)
                    with lock:
                        rec_box["rec"] = rec
                        rec_box["received"] = 0
                    t_go = time.monotonic()
                    pub.stdin.write("go\n")
                    pub.stdin.flush()
                    line = pub.stdout.readline()
                    if not line:
                        break
                    sent = json.loads(line)
                    deadline = time.monotonic() + 10.0
                    while rec.written + rec.dropped < sent["sent"] \
                            and time.monotonic() < deadline:
                        time.sleep(0.01)   # bench only: let the last samples be written
                    backlog_s = time.monotonic() - t_go - sent["wall_s"]
                    with lock:
                        rec_box["rec"] = None
                        received = rec_box["received"]
                    rec.close()
                    achieved = sent["ticks"] / sent["wall_s"]
                    rung = {"fleet_x_realtime": factor, "target_ticks_per_s": rate,
                            "achieved_ticks_per_s": round(achieved, 1),
                            "msgs_per_s": round(sent["sent"] / sent["wall_s"]),
                            "mb_per_s": round(bytes_per_tick * achieved / 1e6, 2),
                            "published": sent["sent"], "received": received,
                            "written": rec.written,
                            "dropped": rec.dropped,
                            "lost": sent["sent"] - rec.written - rec.dropped,
                            "backlog_s": round(backlog_s, 2)}
                    ladder.append(rung)
                    # sustained: nothing lost, and the writer was done within one flush
                    # interval of the last publish (the queue did not just soak it up)
                    ok = rec.dropped == 0 and rec.written == sent["sent"] and \
                        backlog_s <= rec.params.flush_interval_s
                    if ok:
                        best = rung
                    if not ok or achieved < 0.9 * rate:   # failed, or the publisher saturated
                        break
            finally:
                if pub.poll() is None:
                    pub.stdin.close()
                    try:
                        pub.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        pub.kill()
                        pub.wait()
            token.undeclare()
            sub.undeclare()
    inproc = _inproc(ticks, min(args.seconds, 3.0))
    return {
        "agvs": args.agvs, "msgs_per_tick": round(per_tick, 1),
        "kb_per_tick": round(bytes_per_tick / 1e3, 1),
        "msgs_per_s": best["msgs_per_s"] if best else 0,
        "mb_per_s": best["mb_per_s"] if best else 0.0,
        "fleet_x_realtime": best["fleet_x_realtime"] if best else 0.0,
        "limited_by": ("publisher" if ladder and ladder[-1]["achieved_ticks_per_s"]
                       < 0.9 * ladder[-1]["target_ticks_per_s"] else
                       "recorder" if ladder and ladder[-1] is not best else "ladder top"),
        "ladder": ladder,
        "writer_alone": inproc,
    }


if __name__ == "__main__":
    sys.exit(_publisher_main(sys.argv[1:]))
