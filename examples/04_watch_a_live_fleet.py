"""Watch a live fleet with plain zenoh-python: every AGV's state and the world's events, until
the run ends.

    agv-fleet world pillar --realtime --listen tcp/127.0.0.1:7447 --require watcher &
    python examples/04_watch_a_live_fleet.py tcp/127.0.0.1:7447 &
    agv-fleet agent --id agv1 --connect tcp/127.0.0.1:7447

The session connects to one explicit endpoint with multicast scouting off, as on a fleet's
loopback; `--require watcher` makes the world wait for this script's liveliness token.
"""
import sys
import threading

import msgspec
import zenoh


def main(endpoint, ns="agv", timeout_s=300.0):
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("connect/endpoints", f'["{endpoint}"]')
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("scouting/multicast/enabled", "false")
    ended, seen = threading.Event(), {}

    def on_state(sample):
        if ended.is_set():          # an agent's last states may come after the world's end
            return
        s = msgspec.msgpack.decode(sample.payload.to_bytes())
        if s["id"] not in seen or s["tick"] - seen[s["id"]] >= 10:   # once a second
            seen[s["id"]] = s["tick"]
            x, y, _ = s["pose"]
            print(f"t={s['t']:5.1f} s  {s['id']} at ({x:5.2f}, {y:5.2f})  mode {s['mode']}",
                  flush=True)

    def on_event(sample):
        e = msgspec.msgpack.decode(sample.payload.to_bytes())
        print(f"event t={e['t']:5.1f} s  {e['kind']} {e.get('a', '')}", flush=True)
        if e["kind"] == "run_end":
            ended.set()

    with zenoh.open(conf) as session:
        # keep the handles: a dropped subscriber or token is undeclared
        handles = [session.declare_subscriber(f"{ns}/fleet/*/state", on_state),
                   session.declare_subscriber(f"{ns}/sim/events", on_event),
                   session.liveliness().declare_token(f"{ns}/alive/watcher")]
        if not ended.wait(timeout_s):
            sys.exit(f"no run_end within {timeout_s:.0f} s")
        del handles
    return seen


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
