"""`agv-fleet secure`: credentials, an access-control list and one Zenoh config per process.

  agv-fleet secure paper-random --out secure/ --router 10.0.0.1:7447 [--no-tls]

Topology (deploy/secure/README.md): every process is a Zenoh *client* of one router, and the
router is the only place that enforces the ACL. Clients never connect to each other, so no
message can bypass the router, and only the router holds the password dictionary: a stolen
AGV knows its own password, not the others'. (In a peer mesh every peer would have to hold
every password to authenticate the others, so any one compromised AGV could impersonate all.)

Authentication: zenoh user/password (`transport/auth/usrpwd`), one random password per process;
the usernames are the identities the ACL binds. Links are TLS by default: a generated CA and a
router certificate for the router's address (the `openssl` command), so traffic is encrypted and
a client refuses a fake router. `--no-tls` gives user/password over plain TCP: still no access
without a password, but the traffic can be read, and a man in the middle on the LAN could
relay a login; use it only on a segment you trust.

ACL (on the router, default deny), per role, `ingress` = what a process may send:
  world      put sim/*/sense, sim/links, sim/events, sim/truth; reply + queryable sim/*/config;
             subscribes sim/*/cmd, sim/faults; token alive/world
  agent k    put sim/k/cmd, fleet/k/*; query sim/k/config; subscribes sim/k/sense,
             fleet/*/state, sim/events; token alive/k
  operator   put sim/faults; subscribes sim/events
  recorder   subscribes ns/** (read only); tokens alive/recorder, alive/launcher
and everybody may watch liveliness alive/* and receive (`egress`) anything under ns/**.
Passwords come from `secrets` (the OS CSPRNG), deliberately not from a seeded generator.
"""
from __future__ import annotations

import argparse
import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from agv_agent.protocol import DEFAULT_NS, Keys, valid_agent_id

ROLES = ("router", "world", "operator", "recorder")   # process names besides the agents
DICTIONARY = "credentials.txt"
TLS_DIR = "tls"
DEFAULT_ROUTER = "127.0.0.1:7447"
RECORDER_TOKENS = ("recorder", "launcher")            # liveliness names a recorder may hold
ALL_MESSAGES = ("put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                "liveliness_token", "liveliness_query", "declare_liveliness_subscriber")
CERT_DAYS = 825                                       # validity of the generated certificates


class SecureError(ValueError):
    """Bad input to the generator (exit 2)."""


@dataclass(frozen=True)
class SecureParams:
    ns: str = DEFAULT_NS
    router: str = DEFAULT_ROUTER        # HOST:PORT the clients connect to
    listen: str = ""                    # HOST:PORT the router listens on ("" = 0.0.0.0:PORT)
    tls: bool = True                    # TLS links with a generated CA (needs `openssl`)
    install_dir: str = ""               # where DIR will be on the hosts ("" = DIR itself)
    password_bytes: int = 24            # entropy per password [bytes]


# --------------------------------------------------------------------------------- the ACL
def _rule(rule_id: str, messages, keys, flows=("ingress",)) -> dict:
    return {"id": rule_id, "permission": "allow", "flows": list(flows),
            "messages": list(messages), "key_exprs": sorted(set(keys))}


def role_rules(name: str, agents: tuple[str, ...], ns: str) -> list[dict]:
    """The ingress rules of one process: exactly the keys its code publishes, subscribes,
    queries, answers and announces (agv_agent/node.py, world_sim/node.py docstrings)."""
    k = Keys(ns)
    watch = _rule(f"{name}.watch", ("declare_liveliness_subscriber", "liveliness_query"),
                  [k.all_alive])
    if name == "world":
        config = f"{ns}/sim/*/config"
        return [_rule("world.put", ["put"], [k.sense("*"), k.links, k.events, k.truth]),
                _rule("world.sub", ["declare_subscriber"], [k.all_cmds, k.faults]),
                _rule("world.config", ["declare_queryable", "reply"], [config]),
                _rule("world.token", ["liveliness_token"], [k.alive("world")]), watch]
    if name == "operator":
        return [_rule("operator.put", ["put"], [k.faults]),
                _rule("operator.sub", ["declare_subscriber"], [k.events]), watch]
    if name == "recorder":
        return [_rule("recorder.sub", ["declare_subscriber"], [k.all]),
                _rule("recorder.token", ["liveliness_token"],
                      [k.alive(n) for n in RECORDER_TOKENS]), watch]
    if name in agents:
        return [_rule(f"{name}.put", ["put"], [k.cmd(name), f"{ns}/fleet/{name}/*"]),
                _rule(f"{name}.sub", ["declare_subscriber"],
                      [k.sense(name), k.all_states, k.events]),
                _rule(f"{name}.query", ["query"], [k.config(name)]),
                _rule(f"{name}.token", ["liveliness_token"], [k.alive(name)]), watch]
    raise SecureError(f"no role {name!r}")


def access_control(agents: tuple[str, ...], ns: str = DEFAULT_NS) -> dict:
    """The router's `access_control` section: default deny; one subject per username."""
    names = ("world", "operator", "recorder", *agents)
    receive = _rule("receive", ALL_MESSAGES, [f"{ns}/**"], flows=("egress",))
    rules, subjects, policies = [receive], [], []
    for name in names:
        own = role_rules(name, agents, ns)
        rules += own
        subjects.append({"id": name, "usernames": [name]})
        policies.append({"id": name, "subjects": [name],
                         "rules": [r["id"] for r in own] + ["receive"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": subjects, "policies": policies}


# ----------------------------------------------------------------------------- the configs
def _endpoint(hostport: str, tls: bool) -> str:
    return f"{'tls' if tls else 'tcp'}/{hostport}"


def _split(hostport: str) -> tuple[str, str]:
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise SecureError(f"{hostport!r}: expected HOST:PORT")
    return host.strip("[]"), port


def client_config(name: str, password: str, p: SecureParams, files: Path) -> dict:
    conf = {
        "mode": "client",
        "connect": {"endpoints": [_endpoint(p.router, p.tls)], "timeout_ms": -1,
                    "exit_on_failure": False},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": name, "password": password}}},
    }
    if p.tls:
        conf["transport"]["link"] = {"tls": {
            "root_ca_certificate": str(files / TLS_DIR / "ca.pem"),
            "verify_name_on_connect": True}}
    return conf


def router_config(password: str, p: SecureParams, agents: tuple[str, ...], files: Path) -> dict:
    listen = p.listen or f"0.0.0.0:{_split(p.router)[1]}"
    conf = {
        "mode": "router",
        "listen": {"endpoints": [_endpoint(listen, p.tls)]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"user": "router", "password": password,
                                          "dictionary_file": str(files / DICTIONARY)}}},
        "access_control": access_control(agents, p.ns),
    }
    if p.tls:
        conf["transport"]["link"] = {"tls": {
            "listen_private_key": str(files / TLS_DIR / "router.key"),
            "listen_certificate": str(files / TLS_DIR / "router.pem")}}
    return conf


def dumps(obj, depth: int = 0) -> str:
    """JSON (valid JSON5) with short lists of scalars kept on one line, for reading."""
    pad = "  " * depth
    if isinstance(obj, dict) and obj:
        items = [f"{pad}  {json.dumps(k)}: {dumps(v, depth + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + f"\n{pad}}}"
    if isinstance(obj, list) and obj:
        flat = json.dumps(obj)
        if not any(isinstance(x, (dict, list)) for x in obj) and len(flat) + len(pad) < 90:
            return flat
        items = [f"{pad}  {dumps(v, depth + 1)}" for v in obj]
        return "[\n" + ",\n".join(items) + f"\n{pad}]"
    return json.dumps(obj)


def _write_secret(path: Path, text: str) -> None:
    """Create the file readable by its owner only, before any secret is in it."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.chmod(path, 0o600)


def _openssl(*argv: str) -> None:
    p = subprocess.run(["openssl", *argv], capture_output=True, text=True, check=False)
    if p.returncode != 0:
        raise RuntimeError(f"openssl {argv[0]} failed: {p.stderr.strip()[-400:]}")


def make_tls(out: Path, router_host: str) -> None:
    """A CA and a router certificate for `router_host` (DNS name or IP), with `openssl`.
    The CA key is used once and not kept: regenerate the set to add a process."""
    if shutil.which("openssl") is None:
        raise SecureError("TLS needs the openssl command (apt-get install openssl), "
                          "or give --no-tls")
    d = out / TLS_DIR
    d.mkdir(parents=True, exist_ok=True)
    is_ip = router_host.replace(".", "").isdigit() or ":" in router_host
    san = f"IP:{router_host}" if is_ip else f"DNS:{router_host}"
    with tempfile.TemporaryDirectory() as tmp:
        t = Path(tmp)
        ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes")
        _openssl("req", "-x509", *ec, "-keyout", str(t / "ca.key"), "-out", str(d / "ca.pem"),
                 "-days", str(CERT_DAYS), "-subj", "/CN=agv-fleet CA",
                 "-addext", "basicConstraints=critical,CA:TRUE",
                 "-addext", "keyUsage=critical,keyCertSign,cRLSign")
        _openssl("req", *ec, "-keyout", str(t / "router.key"), "-out", str(t / "router.csr"),
                 "-subj", f"/CN={router_host}")
        (t / "ext.cnf").write_text(
            f"subjectAltName={san}\nbasicConstraints=CA:FALSE\n"
            "keyUsage=critical,digitalSignature\nextendedKeyUsage=serverAuth\n")
        _openssl("x509", "-req", "-in", str(t / "router.csr"), "-CA", str(d / "ca.pem"),
                 "-CAkey", str(t / "ca.key"), "-CAcreateserial",
                 "-CAserial", str(t / "ca.srl"),
                 "-out", str(d / "router.pem"),
                 "-days", str(CERT_DAYS), "-extfile", str(t / "ext.cnf"))
        _write_secret(d / "router.key", (t / "router.key").read_text())


def generate(agents: tuple[str, ...], out: Path, p: SecureParams = SecureParams()) -> dict:
    """Write DIR/credentials.txt, DIR/<process>.json5 (and DIR/tls/ with --tls); return a
    manifest {process: config path}. Raises SecureError on bad input."""
    agents = tuple(agents)
    for a in agents:
        if not valid_agent_id(a):
            raise SecureError(f"{a!r} is not a valid agent id")
        if a in ROLES:
            raise SecureError(f"agent id {a!r} collides with the {a} process's username")
    if len(set(agents)) != len(agents) or not agents:
        raise SecureError("need at least one agent, each id once")
    host, _ = _split(p.router)
    if p.listen:
        _split(p.listen)
    out.mkdir(parents=True, exist_ok=True)
    os.chmod(out, 0o700)
    files = Path(p.install_dir) if p.install_dir else out.resolve()
    names = ("router", "world", "operator", "recorder", *agents)
    passwords = {n: secrets.token_urlsafe(p.password_bytes) for n in names}
    if p.tls:
        make_tls(out, host)
    # the dictionary the router checks clients against: one `user:password` per line
    _write_secret(out / DICTIONARY,
                  "".join(f"{n}:{passwords[n]}\n" for n in names if n != "router"))
    manifest = {}
    for n in names:
        conf = (router_config(passwords[n], p, agents, files) if n == "router"
                else client_config(n, passwords[n], p, files))
        path = out / f"{n}.json5"
        _write_secret(path, f"// agv-fleet secure: {n} (generated; holds a secret)\n"
                            + dumps(conf) + "\n")
        manifest[n] = str(path)
    return manifest


def usage(manifest: dict, agents: tuple[str, ...], scenario: str, p: SecureParams) -> str:
    d = Path(manifest["router"]).parent
    tls = " and tls/ca.pem" if p.tls else ""
    lines = [(f"secured fleet configs in {d}/ (copy each host only its own file{tls}; "
              "credentials.txt stays on the router):"),
             f"  router:   agv-fleet router --zenoh-config {d}/router.json5",
             f"  world:    agv-fleet world {scenario} --realtime --zenoh-config {d}/world.json5"]
    for a in agents:
        lines.append(f"  {a + ':':<9} agv-fleet agent --id {a} --zenoh-config {d}/{a}.json5")
    lines += [(f"  record:   agv-fleet record run.mcap --until-end --zenoh-config "
               f"{d}/recorder.json5"),
              (f"  operator: agv-fleet inject blackout --agents {agents[0]} --zenoh-config "
               f"{d}/operator.json5")]
    if p.ns != DEFAULT_NS:
        lines.append(f"  (add --ns {p.ns} to every command)")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------ CLI
def add_arguments(parser) -> None:
    parser.add_argument("scenario", nargs="?",
                        help="scenario name or file whose agents get credentials")
    parser.add_argument("--ids", metavar="ID[,ID]",
                        help="agent ids instead of a scenario's (e.g. for generated fleets)")
    parser.add_argument("--out", required=True, metavar="DIR", help="where to write the files")
    parser.add_argument("--ns", default=DEFAULT_NS, help="fleet key prefix (default: agv)")
    parser.add_argument("--router", default=DEFAULT_ROUTER, metavar="HOST:PORT",
                        help=f"router address the clients connect to (default {DEFAULT_ROUTER})")
    parser.add_argument("--listen", default="", metavar="HOST:PORT",
                        help="router listen address (default 0.0.0.0 and --router's port)")
    parser.add_argument("--tls", action=argparse.BooleanOptionalAction, default=True,
                        help="TLS links with a generated CA and router certificate (openssl; "
                             "default); --no-tls: user/password over plain TCP")
    parser.add_argument("--install-dir", default="", metavar="PATH",
                        help="directory the files will have on the hosts (paths in configs)")


def main(args) -> int:
    if args.ids:
        agents = tuple(a for a in args.ids.split(",") if a)
        label = args.scenario or "SCENARIO"
    elif args.scenario:
        from world_sim.scenario import ScenarioError, load_scenario

        try:
            agents = tuple(a.id for a in load_scenario(args.scenario).agents)
        except ScenarioError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        label = args.scenario
    else:
        print("error: give a SCENARIO or --ids", file=sys.stderr)
        return 2
    p = SecureParams(ns=args.ns, router=args.router, listen=args.listen, tls=args.tls,
                     install_dir=args.install_dir)
    try:
        manifest = generate(agents, Path(args.out), p)
    except SecureError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(usage(manifest, agents, label, p))
    return 0
