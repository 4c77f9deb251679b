"""`bench fleet` without --out: each fleet runs in a scratch folder that is removed after a
good run and kept after a failed one, whose row names its logs (the launcher's error message
points there). The fleet run itself is faked: this tests the bench's bookkeeping only."""
import argparse
import shutil
from pathlib import Path

import pytest
from agv_tools.bench import fleet


def _args(**kw):
    p = argparse.ArgumentParser()
    fleet.add_arguments(p)
    a = p.parse_args(["--agents", "2", "--seconds", "1"])
    for k, v in kw.items():
        setattr(a, k, v)
    return a


def test_a_failed_fleet_keeps_its_scratch_folder_and_names_its_logs(monkeypatch):
    seen = []

    def failing_run(sc, opts, stop):
        seen.append(Path(opts.out))
        (Path(opts.out) / "logs").mkdir(parents=True)
        (Path(opts.out) / "logs" / "world.log").write_text("boom\n")
        return 1, None

    monkeypatch.setattr("agv_tools.launcher.run_fleet", failing_run)
    (row,) = fleet.run(_args())["rows"]
    try:
        assert row["error"] == "run failed (exit 1)"
        assert Path(row["logs"]) == seen[0] / "logs"
        assert (Path(row["logs"]) / "world.log").read_text() == "boom\n"
    finally:
        shutil.rmtree(seen[0].parent, ignore_errors=True)


def test_a_fleet_that_never_ran_leaves_no_scratch_folder(monkeypatch):
    seen = []

    def interrupted(sc, opts, stop):
        seen.append(Path(opts.out))
        raise KeyboardInterrupt

    monkeypatch.setattr("agv_tools.launcher.run_fleet", interrupted)
    with pytest.raises(KeyboardInterrupt):
        fleet.run(_args())
    assert seen and not seen[0].parent.exists()

