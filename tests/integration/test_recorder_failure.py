"""A recording that fails is not a silent loss: `agv-fleet run` says so on stderr, exits 1, puts
the error in summary.json and leaves the partial fleet.mcap readable. The disk fills up (an
injected ENOSPC) after the recorder's first flush of a real fleet run."""
import json
import threading

import pytest
from agv_tools.launcher import EXIT_INTERNAL, RunOptions, run_fleet
from agv_tools.mcap_log import McapLog
from full_disk import full_disk_open

from agv_agent import protocol
from world_sim.scenario import load_scenario

pytestmark = pytest.mark.integration

SHORT = """
name = "short"
duration_s = 4.0
seed = 1
[world]
bounds = [-1.0, -2.5, 8.0, 2.5]
[[agents]]
id = "agv1"
start = [0.0, 0.5, 0.0]
goal = [6.0, 0.5]
[[agents]]
id = "agv2"
start = [6.0, -0.5, 3.1416]
goal = [0.0, -0.5]
"""


def test_a_full_disk_during_a_run_is_reported_and_the_partial_log_reads(tmp_path, monkeypatch,
                                                                        capsys):
    import functools

    import agv_tools.mcap_log

    monkeypatch.setattr(agv_tools.mcap_log, "open", full_disk_open(after_flushes=1), raising=False)
    # flush every 20 ms: at the default 1 s, a quiet machine ran the whole 4 s lockstep fleet
    # within the first second, the one flush came at close, and the disk never filled
    monkeypatch.setattr(agv_tools.mcap_log, "RecorderParams", functools.partial(
        agv_tools.mcap_log.RecorderParams, flush_interval_s=0.02))
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    opts = RunOptions(scenario_arg=str(path), out=out, progress=False)
    code, summary = run_fleet(load_scenario(str(path)), opts, threading.Event())
    err = capsys.readouterr().err
    assert code == EXIT_INTERNAL
    assert "error: recording" in err and "No space left on device" in err and "--recover" in err
    # the run itself completed and is summarised, with the error in it
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["end_reason"] == summary["end_reason"] == "timeout"
    assert len(on_disk["errors"]) == 1 and "No space left on device" in on_disk["errors"][0]
    assert on_disk["timing"]["recorder"]["error"].startswith("OSError")
    log = McapLog(out / "fleet.mcap")
    part = list(log.messages())
    assert log.truncated and len(part) > 0             # the first chunk, whole
    assert all(protocol.decode(m.msg_type, m.data) is not None for m in part)
    assert on_disk["timing"]["recorder"]["written"] >= len(part)
