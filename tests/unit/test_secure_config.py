"""`agv-fleet secure`: the ACL says who may send what; the files hold one secret each."""
import argparse
import json
import shutil
import stat
from pathlib import Path

import pytest
import zenoh
from agv_tools import secure
from agv_tools.secure import SecureError, SecureParams, access_control, generate

AGENTS = ("agv1", "agv2", "agv3")
ROOT = Path(__file__).resolve().parents[2]
needs_openssl = pytest.mark.skipif(shutil.which("openssl") is None, reason="no openssl")


def _rules_of(acl, subject):
    [policy] = [p for p in acl["policies"] if p["subjects"] == [subject]]
    by_id = {r["id"]: r for r in acl["rules"]}
    return [by_id[i] for i in policy["rules"]]


def _allowed(acl, subject, message, flow="ingress"):
    return {k for r in _rules_of(acl, subject) if message in r["messages"]
            and flow in r["flows"] for k in r["key_exprs"]}


def _load(path):
    return json.loads(Path(path).read_text().split("\n", 1)[1])


def test_acl_is_default_deny_with_one_subject_per_username():
    acl = access_control(AGENTS)
    assert acl["enabled"] and acl["default_permission"] == "deny"
    names = [s["usernames"] for s in acl["subjects"]]
    assert sorted(n for [n] in names) == sorted(("world", "operator", "recorder", *AGENTS))
    assert all(r["permission"] == "allow" for r in acl["rules"])


def test_each_role_publishes_only_its_own_keys():
    acl = access_control(AGENTS)
    assert _allowed(acl, "world", "put") == {"agv/sim/*/sense", "agv/sim/links",
                                             "agv/sim/events", "agv/sim/truth"}
    assert _allowed(acl, "operator", "put") == {"agv/sim/faults"}
    assert _allowed(acl, "recorder", "put") == set()
    for a in AGENTS:
        assert _allowed(acl, a, "put") == {f"agv/sim/{a}/cmd", f"agv/fleet/{a}/*"}
        assert _allowed(acl, a, "liveliness_token") == {f"agv/alive/{a}"}
        assert _allowed(acl, a, "query") == {f"agv/sim/{a}/config"}
        assert _allowed(acl, a, "reply") == set() and _allowed(acl, a, "declare_queryable") == set()
    # only the world answers config queries or holds the world's token
    assert _allowed(acl, "world", "reply") == {"agv/sim/*/config"}
    assert _allowed(acl, "world", "liveliness_token") == {"agv/alive/world"}
    # everybody may receive anything of the fleet (states are broadcast anyway)
    for s in ("world", "operator", "recorder", *AGENTS):
        assert _allowed(acl, s, "put", flow="egress") == {"agv/**"}


def test_namespace_prefixes_every_key():
    acl = access_control(("a",), ns="site7")
    keys = {k for r in acl["rules"] for k in r["key_exprs"]}
    assert keys and all(k.startswith("site7/") for k in keys)


@needs_openssl
def test_generate_writes_one_secret_per_file(tmp_path):
    out = tmp_path / "conf"
    manifest = generate(AGENTS, out, SecureParams(router="10.1.2.3:7447"))
    assert set(manifest) == {"router", "world", "operator", "recorder", *AGENTS}
    secrets_files = [*manifest.values(), out / "credentials.txt", out / "tls" / "router.key"]
    for f in secrets_files:
        assert stat.S_IMODE(Path(f).stat().st_mode) == 0o600, f
    assert not list(out.rglob("ca.key")) and not list(out.rglob("*.srl"))
    users = dict(line.split(":", 1) for line in (out / "credentials.txt").read_text().split())
    assert set(users) == set(manifest) - {"router"}
    assert len(set(users.values())) == len(users) and min(map(len, users.values())) >= 24
    for name in set(manifest) - {"router"}:
        conf = _load(manifest[name])
        text = Path(manifest[name]).read_text()
        assert conf["mode"] == "client" and conf["connect"]["endpoints"] == ["tls/10.1.2.3:7447"]
        assert conf["transport"]["auth"]["usrpwd"] == {"user": name, "password": users[name]}
        assert not [u for u, pw in users.items() if u != name and pw in text]   # only its own
        assert conf["transport"]["link"]["tls"]["root_ca_certificate"].endswith("tls/ca.pem")
        assert json.loads(zenoh.Config.from_file(manifest[name]).get_json("mode")) == "client"
    router = _load(manifest["router"])
    assert router["listen"]["endpoints"] == ["tls/0.0.0.0:7447"]
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(
        (out / "credentials.txt").resolve())
    assert router["access_control"] == access_control(AGENTS)
    assert json.loads(zenoh.Config.from_file(manifest["router"]).get_json("mode")) == "router"


def test_plain_tcp_and_install_dir(tmp_path):
    m = generate(("a",), tmp_path / "c", SecureParams(router="host:9000", listen="10.0.0.1:9000",
                                                     tls=False, install_dir="/etc/x"))
    assert _load(m["a"])["connect"]["endpoints"] == ["tcp/host:9000"]
    assert "link" not in _load(m["a"])["transport"]
    r = _load(m["router"])
    assert r["listen"]["endpoints"] == ["tcp/10.0.0.1:9000"]
    assert r["transport"]["auth"]["usrpwd"]["dictionary_file"] == "/etc/x/credentials.txt"
    assert not (tmp_path / "c" / "tls").exists()


@pytest.mark.parametrize("agents, router", [(("world",), "h:1"), (("a b",), "h:1"),
                                            (("a", "a"), "h:1"), ((), "h:1"),
                                            (("a",), "nohost"), (("a",), "h:port")])
def test_bad_input_is_refused(tmp_path, agents, router):
    with pytest.raises(SecureError):
        generate(agents, tmp_path / "c", SecureParams(router=router, tls=False))


def _args(*argv):
    p = argparse.ArgumentParser()
    secure.add_arguments(p)
    return p.parse_args(argv)


def test_cli_prints_how_to_start_each_process(tmp_path, capsys):
    assert secure.main(_args("pillar", "--out", str(tmp_path / "c"), "--no-tls")) == 0
    out = capsys.readouterr().out
    assert f"--zenoh-config {tmp_path / 'c'}/agv1.json5" in out
    assert "agv-fleet router --zenoh-config" in out and "agv-fleet world pillar" in out
    assert secure.main(_args("--ids", "x,y", "--out", str(tmp_path / "d"), "--no-tls")) == 0
    assert (tmp_path / "d" / "y.json5").exists()
    assert secure.main(_args("no-such-scenario", "--out", str(tmp_path / "e"))) == 2
    assert secure.main(_args("--out", str(tmp_path / "f"))) == 2


def test_shipped_example_matches_the_generator():
    """deploy/secure/router.example.json5 is what the generator writes for agv1..agv3."""
    path = ROOT / "deploy" / "secure" / "router.example.json5"
    text = path.read_text()
    assert json.loads(text[text.index("{"):])["access_control"] == access_control(AGENTS)
    assert json.loads(zenoh.Config.from_file(str(path)).get_json("mode")) == "router"
    agent = zenoh.Config.from_file(str(ROOT / "deploy" / "secure" / "agent.example.json5"))
    assert json.loads(agent.get_json("transport/auth/usrpwd/user")) == "agv2"
