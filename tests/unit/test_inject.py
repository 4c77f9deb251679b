"""`agv-fleet inject`: flags -> one valid `faults` message, bad input -> exit 2 with one line."""
import argparse

import pytest
from agv_tools import inject
from agv_tools.cli import build_parser, main
from agv_tools.inject import InjectError, fault_message, message_from_args, parse_pair

from agv_agent import protocol


def _args(*words):
    return build_parser(["inject", *words]).parse_args(["inject", *words])


def _wire(msg: dict) -> dict:
    """What the world receives: encoded, then decoded against the schema."""
    out = protocol.decode("faults", protocol.encode("faults", **msg))
    assert out is not None
    out.pop(protocol.VERSION_KEY)
    return out


@pytest.mark.parametrize("words, expected", [
    (["blackout", "--agents", "agv1", "--duration", "3"],
     {"kind": "blackout", "agents": ["agv1"], "duration": 3.0}),
    (["drop", "--pair", "agv1:agv2", "--pair", "agv3:agv1", "--at", "4"],
     {"kind": "drop", "pairs": [["agv1", "agv2"], ["agv3", "agv1"]], "at": 4.0,
      "duration": 10.0}),
    (["loss", "--probability", "0.25"], {"kind": "loss", "probability": 0.25, "duration": 10.0}),
    (["delay", "--delay-ms", "300", "--agents", "agv1,agv2"],
     {"kind": "delay", "delay_ms": 300.0, "agents": ["agv1", "agv2"], "duration": 10.0}),
    (["partition", "--group", "agv1", "--group", "agv2,agv3", "--duration", "2"],
     {"kind": "partition", "groups": [["agv1"], ["agv2", "agv3"]], "duration": 2.0}),
    (["kill_agent", "--agents", "agv2", "--restart", "--duration", "4"],
     {"kind": "kill_agent", "agents": ["agv2"], "restart": True, "duration": 4.0}),
    (["kill_world"], {"kind": "kill_world", "duration": 10.0}),
    (["clear"], {"kind": "clear"}),
])
def test_flags_make_the_message_the_world_expects(words, expected):
    msg = message_from_args(_args(*words))
    assert msg == expected
    assert _wire(msg) == expected


@pytest.mark.parametrize("kwargs, needle", [
    ({"kind": "partition", "groups": ["a"]}, "two --group"),
    ({"kind": "drop"}, "--pair"),
    ({"kind": "loss"}, "--probability"),
    ({"kind": "loss", "probability": 1.5}, "--probability"),
    ({"kind": "delay"}, "--delay-ms"),
    ({"kind": "kill_agent"}, "--agents"),
    ({"kind": "blackout", "restart": True}, "--restart"),
    ({"kind": "blackout", "agents": ["agv/1"]}, "valid agent id"),
    ({"kind": "blackout", "duration": -1.0}, "--duration"),
    ({"kind": "blackout", "at": -1.0}, "--at"),
    ({"kind": "meteor"}, "not one of"),
])
def test_bad_faults_are_refused_with_a_reason(kwargs, needle):
    with pytest.raises(InjectError, match=needle.replace("-", r"\-")):
        fault_message(**kwargs)


def test_pairs_are_sender_colon_receiver():
    assert parse_pair("agv1:agv2") == ["agv1", "agv2"]
    for bad in ("agv1", "agv1:", ":agv2", "a*:b"):
        with pytest.raises(InjectError):
            parse_pair(bad)


def test_run_dir_gives_the_endpoint(tmp_path):
    with pytest.raises(InjectError, match="endpoint"):
        inject.endpoint_of_run(str(tmp_path))
    (tmp_path / "endpoint").write_text("tcp/127.0.0.1:4242\n")
    assert inject.endpoint_of_run(str(tmp_path)) == "tcp/127.0.0.1:4242"


def test_cli_exits_2_on_bad_input_without_touching_the_network(tmp_path, capsys):
    assert main(["inject", "partition", "--group", "a", "--connect", "tcp/127.0.0.1:1"]) == 2
    assert main(["inject", "loss", "--probability", "0.1", "--run", str(tmp_path)]) == 2
    assert main(["inject", "blackout"]) == 2          # nowhere to send it
    err = capsys.readouterr().err
    assert err.count("error:") == 3 and "Traceback" not in err


def test_every_protocol_fault_kind_is_a_choice():
    p = argparse.ArgumentParser()
    inject.add_arguments(p)
    for kind in protocol.FAULT_KINDS:
        assert p.parse_args([kind]).kind == kind
