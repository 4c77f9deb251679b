"""Record a fleet's Zenoh traffic (the whole namespace, `{ns}/**`) to an MCAP file.

  agv-fleet record OUT.mcap --connect tcp/127.0.0.1:7447     until Ctrl-C / SIGTERM
  agv-fleet record OUT.mcap --until-end --connect ...          stop after the run_end event
  agv-fleet record OUT.mcap --rerun spawn --listen ...          and watch it live in rerun
  agv-fleet record --recover IN.mcap OUT.mcap                   repair a truncated file

The recorder declares the liveliness token `alive/NAME` (default `recorder`) once it is
subscribed, so a world started with `--require recorder` (or a replay) waits for it. Chunks are
flushed at least every --flush-interval seconds: a recorder killed with SIGKILL loses at most that
much, and `--recover` (or any reader of this project, as-is) gets the rest back. On exit it prints
one JSON line: messages written, dropped, per key.
"""
from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

from agv_tools.mcap_log import McapRecorder, RecorderParams, recover

from agv_agent import protocol
from agv_agent.protocol import Keys
from agv_agent.transport import add_zenoh_arguments, config_from_args


def add_arguments(p) -> None:
    p.add_argument("out", nargs="?", help="output .mcap file")
    p.add_argument("--recover", nargs=2, metavar=("IN", "OUT"),
                   help="rewrite a truncated log IN into a complete file OUT, then exit")
    p.add_argument("--duration", type=float, help="stop after this many wall-clock seconds")
    p.add_argument("--until-end", action="store_true",
                   help="stop once the world's run_end event is recorded (plus --linger)")
    p.add_argument("--linger", type=float, default=2.0,
                   help="with --until-end: seconds to keep recording after run_end, for the "
                        "agents' final stats (default 2)")
    p.add_argument("--name", default="recorder",
                   help="liveliness name announced as alive/NAME (default: recorder)")
    p.add_argument("--flush-interval", type=float, default=RecorderParams.flush_interval_s,
                   help="seconds between chunk flushes: the most a SIGKILL loses (default 1)")
    p.add_argument("--rerun", metavar="DEST",
                   help="also stream what is recorded to rerun: a .rrd path, 'spawn' or "
                        "'connect' (a live viewer of any fleet, or of a replay)")
    p.add_argument("--quiet", action="store_true", help="no JSON line at the end")
    add_zenoh_arguments(p)


def main(args) -> int:
    if args.recover:
        src, dst = (Path(x) for x in args.recover)
        if not src.exists():
            print(f"error: {src}: no such file", file=sys.stderr)
            return 2
        result = recover(src, dst, ns=args.ns)
        print(json.dumps(result))
        return 0
    if not args.out:
        print("error: give OUT.mcap (or --recover IN OUT)", file=sys.stderr)
        return 2
    import zenoh
    from agv_agent.lifeline import install_stop_handlers

    keys = Keys(args.ns)
    stop = threading.Event()
    install_stop_handlers(stop)
    ended_at: list[float] = []
    rec = McapRecorder(Path(args.out), ns=args.ns,
                       params=RecorderParams(flush_interval_s=args.flush_interval))

    live = None
    if args.rerun:
        from agv_tools.viewer import LiveView

        live = LiveView(args.rerun, ns=args.ns)

    def on_sample(sample) -> None:
        key = str(sample.key_expr)
        payload = sample.payload.to_bytes()
        rec.on_sample(key, payload)
        msg_type = keys.message_type(key)
        if msg_type is None or msg_type == "config" or not (live or args.until_end):
            return
        msg = protocol.decode(msg_type, payload)
        if msg is None:
            return
        if live is not None:
            live.feed(key, msg_type, msg)
        if args.until_end and not ended_at and msg_type == "events" \
                and msg["kind"] == "run_end":
            ended_at.append(time.monotonic())

    t0 = time.monotonic()
    try:
        with zenoh.open(config_from_args(args)) as session:
            sub = session.declare_subscriber(keys.all, on_sample)
            token = session.liveliness().declare_token(keys.alive(args.name))
            while not stop.wait(0.1):
                now = time.monotonic()
                if args.duration is not None and now - t0 >= args.duration:
                    break
                if ended_at and now - ended_at[0] >= args.linger:
                    break
            token.undeclare()
            sub.undeclare()
    finally:
        rec.close()
        if live is not None:
            live.close()
    if not args.quiet:
        print(json.dumps({**rec.stats(), "counts": dict(sorted(rec.counts.items())),
                          "drops": dict(rec.drops)}))
    if rec.error:
        print(f"error: the writer failed: {rec.error}", file=sys.stderr)
        return 1
    return 0
