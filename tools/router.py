"""Run a Zenoh router: the rendezvous for a fleet whose processes run as clients on a LAN.

  agv-fleet router                                    listens on tcp/0.0.0.0:7447
  agv-fleet router --listen tcp/10.0.0.1:7447         one interface only
  agv-fleet router --zenoh-config deploy/zenoh-router.json5

It is a zenoh session in mode "router" (no fleet logic, any namespace), so the world and the
agents can run with `--mode client --connect tcp/ROUTER:7447` (deploy/zenoh-client.json5) and
need no multicast. A second router can join with --connect. Stops on SIGINT/SIGTERM.
Once listening it prints one JSON line: {"router": ZID, "listen": [...]}.
"""
from __future__ import annotations

import json
import sys
import threading

DEFAULT_LISTEN = "tcp/0.0.0.0:7447"


def add_arguments(p) -> None:
    from agv_agent.transport import add_endpoint_arguments

    add_endpoint_arguments(p, listen_default=DEFAULT_LISTEN)


def router_config(args):
    from agv_agent.transport import zenoh_config

    listen = args.listen or ([] if args.zenoh_config else [DEFAULT_LISTEN])
    return zenoh_config("router", connect=args.connect, listen=listen,
                        multicast=args.multicast, config_file=args.zenoh_config, cfg=args.cfg)


def main(args) -> int:
    import zenoh
    from agv_agent.lifeline import install_stop_handlers

    stop = threading.Event()
    install_stop_handlers(stop)
    try:
        conf = router_config(args)
    except (ValueError, zenoh.ZError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        print(f"error: cannot start the router: {exc}", file=sys.stderr)
        return 1
    with session:
        listen = json.loads(conf.get_json("listen/endpoints") or "[]")
        print(json.dumps({"router": str(session.info.zid()), "listen": listen}), flush=True)
        while not stop.wait(0.5):
            pass
    return 0
