"""Re-publish a recorded MCAP log onto Zenoh, so a viewer, a recorder or a new agent build can
run against a recorded fleet.

  agv-fleet replay IN.mcap --listen tcp/127.0.0.1:7447            original timing (sim clock)
  agv-fleet replay IN.mcap --speed 0 --require recorder ...        as fast as possible, once a
                                                                   recorder is there
  agv-fleet replay IN.mcap --from 10 --to 30 --exclude 'agv/fleet/agv1/**'

Timing follows the log time (sim time) by default, `--clock wall` follows the recorder's receipt
times instead (a lockstep run was faster than real time: `wall` reproduces its real pace). With
`--from T` the `events` messages before T (they carry the scenario geometry in `start`) are still
published first, at once; everything else before T is skipped. Keys are published as recorded;
the publishers block rather than drop when Zenoh's queues are full. Prints one JSON line.
"""
from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

from agv_tools.mcap_log import LogMessage, McapLog

from agv_agent.protocol import Keys
from agv_agent.transport import add_zenoh_arguments, config_from_args

LATCHED_TYPES = ("events",)   # published even when before --from: a viewer needs the start


def add_arguments(p) -> None:
    p.add_argument("input", help="an .mcap log (agv-fleet record / run)")
    p.add_argument("--speed", type=float, default=1.0,
                   help="time scale: 1 original timing, 2 twice as fast, 0 as fast as possible")
    p.add_argument("--from", dest="t_from", type=float, help="start at this sim time [s]")
    p.add_argument("--to", dest="t_to", type=float, help="stop after this sim time [s]")
    p.add_argument("--clock", choices=("sim", "wall"), default="sim",
                   help="pace by the log (sim) time or the recorder's receipt (wall) time")
    p.add_argument("--only", action="append", default=[], metavar="KEYEXPR",
                   help="publish only keys that intersect this key expression (repeatable)")
    p.add_argument("--exclude", action="append", default=[], metavar="KEYEXPR",
                   help="do not publish keys that intersect this key expression (repeatable), "
                        "e.g. the agent you are replacing with a new build")
    p.add_argument("--require", action="append", default=[], metavar="NAME",
                   help="wait for the liveliness token alive/NAME before publishing "
                        "(e.g. recorder)")
    p.add_argument("--require-timeout", type=float, default=60.0,
                   help="seconds to wait for --require (default 60)")
    add_zenoh_arguments(p)


def replay_schedule(messages: Iterable[LogMessage], speed: float = 1.0,
                    t_from: float | None = None, t_to: float | None = None,
                    clock: str = "sim") -> Iterator[tuple[float, LogMessage]]:
    """(seconds after the replay starts, message), in file order. The offsets never decrease:
    a message stamped earlier than one already sent (an agent lagging the world) goes at once."""
    lo = -1 if t_from is None else int(t_from * 1e9)
    hi = None if t_to is None else int(t_to * 1e9)
    start_ns: int | None = None
    latest = None
    for m in messages:
        t_sim = m.log_time_ns
        if hi is not None and t_sim > hi:
            continue
        if t_sim < lo:
            if m.msg_type in LATCHED_TYPES:
                yield 0.0, m
            continue
        t = t_sim if clock == "sim" else m.publish_time_ns
        if start_ns is None:
            start_ns = t
        latest = t if latest is None else max(latest, t)
        yield (0.0 if speed <= 0 else (latest - start_ns) * 1e-9 / speed), m


def _wait_for_tokens(session, keys: Keys, names: list[str], timeout: float) -> set[str]:
    """Names still missing after `timeout` (empty: all there)."""
    missing = set(names)
    if not missing:
        return missing
    cond = threading.Condition()

    def on_token(sample) -> None:
        name = str(sample.key_expr).rsplit("/", 1)[-1]
        with cond:
            missing.discard(name)
            cond.notify_all()

    sub = session.liveliness().declare_subscriber(keys.all_alive, on_token, history=True)
    with cond:
        cond.wait_for(lambda: not missing, timeout)
    sub.undeclare()
    return missing


def main(args) -> int:
    import zenoh
    from agv_agent.lifeline import install_stop_handlers

    path = Path(args.input)
    if not path.exists():
        print(f"error: {path}: no such file", file=sys.stderr)
        return 2
    try:
        only = [zenoh.KeyExpr(k) for k in args.only]
        exclude = [zenoh.KeyExpr(k) for k in args.exclude]
    except Exception as exc:  # noqa: BLE001 - zenoh's own error type for a bad key expression
        print(f"error: bad key expression: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    install_stop_handlers(stop)
    keys = Keys(args.ns)
    log = McapLog(path)
    counts: dict[str, int] = {}
    allowed: dict[str, bool] = {}
    late_max = 0.0
    with zenoh.open(config_from_args(args)) as session:
        missing = _wait_for_tokens(session, keys, args.require, args.require_timeout)
        if missing:
            print(f"error: {', '.join(sorted(missing))} did not appear within "
                  f"{args.require_timeout:.0f} s", file=sys.stderr)
            return 1
        pubs: dict[str, object] = {}
        t0 = time.monotonic()
        for due, m in replay_schedule(log.messages(), args.speed, args.t_from, args.t_to,
                                      args.clock):
            ok = allowed.get(m.key)
            if ok is None:
                ke = zenoh.KeyExpr(m.key)
                ok = (not only or any(ke.intersects(o) for o in only)) and \
                    not any(ke.intersects(x) for x in exclude)
                allowed[m.key] = ok
            if not ok:
                continue
            wait = t0 + due - time.monotonic()
            if wait > 0 and stop.wait(wait):
                break
            late_max = max(late_max, -wait)
            if stop.is_set():
                break
            pub = pubs.get(m.key)
            if pub is None:
                pub = pubs[m.key] = session.declare_publisher(
                    m.key, congestion_control=zenoh.CongestionControl.BLOCK,
                    reliability=zenoh.Reliability.RELIABLE)
            pub.put(m.data)
            counts[m.key] = counts.get(m.key, 0) + 1
        wall = time.monotonic() - t0
        for pub in pubs.values():
            pub.undeclare()
    print(json.dumps({"published": sum(counts.values()), "wall_s": round(wall, 3),
                      "late_max_ms": round(late_max * 1e3, 1) if args.speed > 0 else None,
                      "truncated_log": log.truncated, "interrupted": stop.is_set(),
                      "counts": dict(sorted(counts.items()))}))
    return 130 if stop.is_set() else 0
