"""Inject a fault into a running fleet: one `faults` message on `{ns}/sim/faults`.

  agv-fleet inject blackout --agents agv1 --duration 3 --connect tcp/127.0.0.1:7447
  agv-fleet inject drop --pair agv1:agv2 --duration 5 --run out/       (sender:receiver)
  agv-fleet inject loss --probability 0.3 --duration 10 --run out/     (all links)
  agv-fleet inject delay --delay-ms 300 --agents agv2 --run out/
  agv-fleet inject partition --group agv1 --group agv2,agv3 --run out/
  agv-fleet inject kill_agent --agents agv2 --duration 4 --restart --run out/
  agv-fleet inject kill_world --run out/
  agv-fleet inject clear --run out/                                    (end every active fault)

`--run DIR` reads the endpoint an `agv-fleet run --out DIR` fleet listens on (DIR/endpoint);
`--connect` names it directly. The world starts the fault at `--at` (sim seconds; default: now)
and keeps it for `--duration` sim seconds; fault_start and fault_end are events on
`{ns}/sim/events`. kill_agent / kill_world are carried out by `agv-fleet run` (it owns the
processes); a world run by hand only announces them.

The command waits (bounded, --timeout) until the world's subscriber is there, publishes, and
then waits for the world's `fault_start` event of that kind (not for `clear`, nor with
--no-wait). It prints one JSON line: the message sent and, if confirmed, the event.
Exit 0 done, 1 no world or no confirmation within --timeout, 2 bad input.
"""
from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

from agv_agent import protocol
from agv_agent.protocol import FAULT_KINDS, Keys, valid_agent_id

DEFAULT_DURATION_S = 10.0


class InjectError(ValueError):
    """Bad command-line input; str() is the one line shown to the user."""


def _ids(words, what: str) -> list[str]:
    out = []
    for w in words:
        for a in str(w).split(","):
            a = a.strip()
            if not a:
                continue
            if not valid_agent_id(a):
                raise InjectError(f"{what}: {a!r} is not a valid agent id")
            out.append(a)
    return out


def parse_pair(text: str) -> list[str]:
    """"tx:rx" (sender, receiver) -> [tx, rx]."""
    tx, sep, rx = str(text).partition(":")
    if not sep:
        raise InjectError(f"--pair {text!r}: expected SENDER:RECEIVER")
    pair = _ids([tx], "--pair") + _ids([rx], "--pair")
    if len(pair) != 2:
        raise InjectError(f"--pair {text!r}: expected SENDER:RECEIVER")
    return pair


def fault_message(kind: str, agents=(), at: float | None = None,
                  duration: float = DEFAULT_DURATION_S, probability: float | None = None,
                  delay_ms: float | None = None, groups=(), pairs=(),
                  restart: bool = False) -> dict:
    """The fields of one `faults` message, checked like a scenario's [[faults]] entry."""
    if kind not in FAULT_KINDS:
        raise InjectError(f"{kind!r} is not one of {', '.join(FAULT_KINDS)}")
    msg: dict = {"kind": kind}
    agents = _ids(agents, "--agents")
    groups = [_ids([g], "--group") for g in groups]
    pairs = [list(p) for p in pairs]
    if kind == "clear":
        return msg
    if duration is None or not 0.0 <= duration <= 1e9:
        raise InjectError(f"--duration {duration}: expected 0 .. 1e9 seconds")
    msg["duration"] = float(duration)
    if at is not None:
        if not 0.0 <= at <= 1e9:
            raise InjectError(f"--at {at}: expected sim seconds >= 0")
        msg["at"] = float(at)
    if agents:
        msg["agents"] = agents
    if kind == "loss":
        if probability is None or not 0.0 <= probability <= 1.0:
            raise InjectError("loss needs --probability in [0, 1]")
        msg["probability"] = float(probability)
    if kind == "delay":
        if delay_ms is None or not 0.0 <= delay_ms <= 1e6:
            raise InjectError("delay needs --delay-ms in [0, 1e6]")
        msg["delay_ms"] = float(delay_ms)
    if kind == "partition":
        if len([g for g in groups if g]) < 2:
            raise InjectError("partition needs at least two --group A,B")
        msg["groups"] = [g for g in groups if g]
    if kind == "drop":
        if not pairs:
            raise InjectError("drop needs --pair SENDER:RECEIVER (repeatable)")
        msg["pairs"] = pairs
    if kind == "kill_agent":
        if not agents:
            raise InjectError("kill_agent needs --agents ID[,ID]")
        msg["restart"] = bool(restart)
    elif restart:
        raise InjectError("--restart only applies to kill_agent")
    protocol.validate("faults", {protocol.VERSION_KEY: protocol.SCHEMA_VERSION, **msg})
    return msg


def message_from_args(args) -> dict:
    return fault_message(args.kind, agents=args.agents, at=args.at, duration=args.duration,
                         probability=args.probability, delay_ms=args.delay_ms,
                         groups=args.group, pairs=[parse_pair(p) for p in args.pair],
                         restart=args.restart)


def endpoint_of_run(run_dir: str) -> str:
    path = Path(run_dir) / "endpoint"
    try:
        endpoint = path.read_text().strip()
    except OSError:
        raise InjectError(f"--run {run_dir}: no {path} (is `agv-fleet run --out "
                          f"{run_dir}` running?)") from None
    if not endpoint:
        raise InjectError(f"--run {run_dir}: {path} is empty")
    return endpoint


def add_arguments(p) -> None:
    from agv_agent.transport import add_zenoh_arguments

    p.add_argument("kind", choices=FAULT_KINDS, help="what to inject")
    p.add_argument("--agents", action="append", default=[], metavar="ID[,ID]",
                   help="the agents a blackout/loss/delay/kill_agent is about (default: all "
                        "links; repeatable)")
    p.add_argument("--at", type=float, help="sim time to start at [s] (default: now)")
    p.add_argument("--duration", type=float, default=DEFAULT_DURATION_S,
                   help=f"sim seconds the fault lasts (default {DEFAULT_DURATION_S:g}); for "
                        "kill_agent --restart: how long the agent stays down")
    p.add_argument("--probability", type=float, help="loss: probability a message is lost")
    p.add_argument("--delay-ms", type=float, help="delay: added latency [ms]")
    p.add_argument("--group", action="append", default=[], metavar="ID[,ID]",
                   help="partition: one side of the partition (repeat for each group)")
    p.add_argument("--pair", action="append", default=[], metavar="SENDER:RECEIVER",
                   help="drop: a directed link to cut (repeatable)")
    p.add_argument("--restart", action="store_true",
                   help="kill_agent: start the agent again when the fault ends")
    p.add_argument("--run", metavar="DIR",
                   help="the --out folder of a running `agv-fleet run` (reads DIR/endpoint)")
    p.add_argument("--no-wait", action="store_true",
                   help="do not wait for the world's fault_start event")
    p.add_argument("--timeout", type=float, default=15.0,
                   help="seconds to wait for the world and for its confirmation (default 15)")
    add_zenoh_arguments(p)


def main(args) -> int:
    try:
        msg = message_from_args(args)
        if args.run:
            args.connect = [*args.connect, endpoint_of_run(args.run)]
    except (InjectError, protocol.ProtocolError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not args.connect and not args.multicast and not args.zenoh_config:
        print("error: give --run DIR, --connect ENDPOINT, --multicast or --zenoh-config",
              file=sys.stderr)
        return 2
    return inject(msg, args)


def inject(msg: dict, args) -> int:
    import zenoh

    from agv_agent.transport import config_from_args

    keys = Keys(args.ns)
    wait = not args.no_wait and msg["kind"] != "clear"
    cond = threading.Condition()
    confirmed: list[dict] = []
    sent_wall: list[float] = []

    def on_event(sample) -> None:
        ev = protocol.decode("events", sample.payload.to_bytes())
        if ev is None or ev["kind"] != "fault_start":
            return
        if (ev.get("detail") or {}).get("kind") == msg["kind"]:
            with cond:
                if sent_wall:
                    confirmed.append(ev)
                    cond.notify_all()

    try:
        conf = config_from_args(args)
    except (ValueError, zenoh.ZError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    with zenoh.open(conf) as session:
        sub = session.declare_subscriber(keys.events, on_event) if wait else None
        pub = session.declare_publisher(keys.faults)
        deadline = time.monotonic() + args.timeout
        while not pub.matching_status.matching:     # the world's subscriber is not there yet
            if time.monotonic() > deadline:
                print(f"error: no world subscribed to {keys.faults} within {args.timeout:g} s "
                      "(is the fleet running, and do --connect/--ns match?)", file=sys.stderr)
                return 1
            time.sleep(0.05)   # polling a local flag, not synchronising with the world
        with cond:
            sent_wall.append(time.monotonic())
        pub.put(protocol.encode("faults", **msg))
        out = {"sent": msg, "key": keys.faults}
        if wait:
            deadline = time.monotonic() + args.timeout
            with cond:
                while not confirmed and time.monotonic() < deadline:
                    cond.wait(deadline - time.monotonic())
            if not confirmed:
                print(json.dumps(out))
                print(f"error: the world did not announce fault_start of {msg['kind']} within "
                      f"{args.timeout:g} s (it drops faults naming agents not in its scenario;"
                      " a later --at starts later)", file=sys.stderr)
                return 1
            out["event"] = {k: confirmed[0][k] for k in ("tick", "t", "detail")
                            if k in confirmed[0]}
            sub.undeclare()
        else:
            time.sleep(0.2)   # let the sample leave before the session closes
        pub.undeclare()
    print(json.dumps(out))
    return 0
