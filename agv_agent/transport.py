"""One place that turns command-line flags into a `zenoh.Config` (zenoh-python's examples).

Defaults are for loopback tests and single-box fleets: peer mode, multicast scouting off, and
explicit endpoints, so nothing waits for scouting and nothing leaks onto the LAN.
"""
from __future__ import annotations

import argparse
import json

import zenoh


def direct(callback):
    """A subscriber handler that runs `callback` in the Zenoh thread that received the sample.

    zenoh-python's default for a Python callable hands every sample to a Python thread of its
    own per subscriber (one wake-up and one thread switch per message, and a thread per
    neighbour subscription): on a 2-core box with 16 agents those threads switched ~900 times a
    second per agent. Only for short callbacks that never block: the Zenoh thread waits for
    them (and for the GIL)."""
    return zenoh.handlers.Callback(callback, indirect=False)


def add_zenoh_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--ns", default="agv", help="key prefix of this fleet (default: agv)")
    g.add_argument("--mode", choices=("peer", "client", "router"), default="peer",
                   help="zenoh session mode (default: peer)")
    add_endpoint_arguments(g)


def add_endpoint_arguments(g, listen_default: str | None = None) -> None:
    """Where a session listens and connects, and its config file (also for the router, which
    has no namespace and no mode choice)."""
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="endpoint to connect to, e.g. tcp/192.168.1.10:7447 (repeatable)")
    default = f"; default {listen_default}" if listen_default else ""
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help=f"endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable{default})")
    g.add_argument("--multicast", action="store_true",
                   help="enable multicast scouting (LAN discovery); off by default")
    g.add_argument("--zenoh-config", metavar="FILE",
                   help="a zenoh JSON5 config file (deploy/*.json5); flags override it")
    g.add_argument("--cfg", action="append", default=[], metavar="KEY:VALUE",
                   help="set a zenoh config key to a JSON5 value, e.g. "
                        "--cfg 'transport/unicast/lowlatency:true' (repeatable)")


def zenoh_config(mode="peer", connect=(), listen=(), multicast=False, config_file=None,
                 cfg=()) -> zenoh.Config:
    conf = zenoh.Config.from_file(config_file) if config_file else zenoh.Config()
    if not config_file or mode != "peer":
        conf.insert_json5("mode", json.dumps(mode))
    if not config_file or multicast:
        conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(multicast)))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    for item in cfg:
        key, _, value = item.partition(":")
        if not key or not value:
            raise ValueError(f"--cfg {item!r}: expected KEY:VALUE")
        conf.insert_json5(key, value)
    return conf


def config_from_args(args) -> zenoh.Config:
    return zenoh_config(args.mode, args.connect, args.listen, args.multicast,
                        args.zenoh_config, args.cfg)


def zenoh_argv(args) -> list[str]:
    """The same zenoh flags as command-line words, to hand on to a child process."""
    out = ["--ns", args.ns, "--mode", args.mode]
    for e in args.connect:
        out += ["--connect", e]
    for e in args.listen:
        out += ["--listen", e]
    if args.multicast:
        out.append("--multicast")
    if args.zenoh_config:
        out += ["--zenoh-config", args.zenoh_config]
    for c in args.cfg:
        out += ["--cfg", c]
    return out
