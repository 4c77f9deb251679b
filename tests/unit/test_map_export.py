"""The map message, its codec, the agent's map accessor and `export-map` (map_server format)."""
import shutil

import cv2
import msgpack
import numpy as np
import pytest
from agv_tools.cli import main as cli_main
from agv_tools.map_export import cells_from_pgm, pgm_pixels, pick
from interop_log import K, ORIGIN, RES, SHAPE, map_cells, traffic, write_log

from agv_agent import map_codec, protocol


def test_map_key_and_schema_round_trip():
    assert K.map("agv1") == "agv/fleet/agv1/map"
    assert K.message_type(K.map("agv1")) == "map" and K.agent_of(K.map("agv1")) == "agv1"
    cells = map_cells("agv1", 3)
    payload = protocol.encode("map", id="agv1", tick=3, t=0.3, resolution=RES,
                              origin=list(ORIGIN), width=SHAPE[1], height=SHAPE[0],
                              cells=map_codec.encode_cells(cells))
    gm = map_codec.decode_map(protocol.decode("map", payload))
    assert np.array_equal(gm.cells, cells) and gm.origin == ORIGIN and gm.resolution == RES
    assert "map" in protocol.json_schema("map")["title"]


@pytest.mark.parametrize("change", [
    {"resolution": 0.0}, {"width": 0}, {"origin": [0.0]}, {"cells": "png"}, {"id": "a/b"}])
def test_a_bad_map_message_is_dropped_and_counted(change):
    fields = dict(id="agv1", tick=1, t=0.1, resolution=0.05, origin=[0.0, 0.0], width=2,
                  height=2, cells=map_codec.encode_cells(np.zeros((2, 2), np.uint8)))
    fields.update(change)
    raw = msgpack.packb({protocol.VERSION_KEY: 1, **fields}, use_bin_type=True)
    drops = protocol.DropCounter()
    assert protocol.decode("map", raw, drops) is None and drops.dropped["map"] == 1


def test_decode_map_refuses_cells_that_do_not_match_the_message():
    good = dict(id="agv1", tick=1, t=0.1, resolution=0.05, origin=[0.0, 0.0], width=3, height=2)
    assert map_codec.decode_map({**good, "cells": b"\x89PNG garbage"}) is None
    wrong_shape = map_codec.encode_cells(np.zeros((3, 3), np.uint8))
    assert map_codec.decode_map({**good, "cells": wrong_shape}) is None
    odd_values = map_codec.encode_cells(np.full((2, 3), 7, np.uint8))
    assert map_codec.decode_map({**good, "cells": odd_values}) is None


def test_unknown_wins_over_occupied_in_the_cells():
    occ = np.array([[True, False], [True, False]])
    known = np.array([[True, True], [False, False]])
    assert map_codec.cells_of(occ, known).tolist() == [[100, 0], [255, 255]]
    assert map_codec.cells_of(occ).tolist() == [[100, 0], [100, 0]]


def test_pgm_is_north_up_and_reads_back_as_map_server_reads_it():
    cells = map_cells("agv1", 7)
    px = pgm_pixels(cells)
    assert set(np.unique(px)) == {0, 205, 254}
    assert (px[-1] == 0).all()             # row 0 (y = origin, all occupied) is the bottom
    assert np.array_equal(cells_from_pgm(px), cells)


def test_pick_takes_the_last_map_at_or_before_t():
    maps = [map_codec.GridMap(np.zeros((1, 1), np.uint8), (0, 0), 1.0, t) for t in (0, 1, 2)]
    assert pick(maps, None).t == 2 and pick(maps, 1.5).t == 1 and pick(maps, -1) is None


def test_export_map_writes_pgm_and_yaml_of_the_chosen_map(tmp_path, capsys):
    log = write_log(tmp_path / "run" / "fleet.mcap")
    assert cli_main(["export-map", str(tmp_path / "run"), "--agent", "agv2",
                     "-o", str(tmp_path / "maps" / "agv2")]) == 0
    px = cv2.imread(str(tmp_path / "maps" / "agv2.pgm"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cells_from_pgm(px), map_cells("agv2", 20))
    yml = (tmp_path / "maps" / "agv2.yaml").read_text().splitlines()
    assert "image: agv2.pgm" in yml and "mode: trinary" in yml
    assert f"resolution: {RES}" in yml and f"origin: [{ORIGIN[0]}, {ORIGIN[1]}, 0.0]" in yml
    assert "occupied_thresh: 0.65" in yml and "free_thresh: 0.196" in yml
    assert cli_main(["export-map", str(log), "--agent", "agv1", "--at", "1.2",
                     "-o", str(tmp_path / "maps" / "early")]) == 0
    px = cv2.imread(str(tmp_path / "maps" / "early.pgm"), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(cells_from_pgm(px), map_cells("agv1", 10))


def one_error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_export_map_bad_input_is_exit_2_with_one_line(tmp_path, capsys):
    log = write_log(tmp_path / "fleet.mcap")
    out = str(tmp_path / "m")
    assert cli_main(["export-map", str(log), "--agent", "agv9", "-o", out]) == 2
    line = one_error_line(capsys)
    assert str(log) in line and "agv9" in line and "agv1, agv2" in line
    no_maps = write_log(tmp_path / "nomaps.mcap",
                        [(k, p) for k, p in traffic() if K.message_type(k) != "map"])
    assert cli_main(["export-map", str(no_maps), "--agent", "agv1", "-o", out]) == 2
    assert "no map messages" in one_error_line(capsys)
    assert cli_main(["export-map", str(log), "--agent", "agv1", "--at", "-1", "-o", out]) == 2
    assert "at or before" in one_error_line(capsys)
    assert cli_main(["export-map", str(tmp_path / "none"), "--agent", "agv1", "-o", out]) == 2
    assert "no such file" in one_error_line(capsys)
    assert not list(tmp_path.glob("m.*"))


def test_a_truncated_log_exports_the_last_map_it_holds_and_says_so(tmp_path, capsys):
    log = write_log(tmp_path / "fleet.mcap")
    cut = tmp_path / "cut.mcap"
    shutil.copy(log, cut)
    with open(cut, "r+b") as f:
        f.truncate(int(log.stat().st_size * 0.7))
    assert cli_main(["export-map", str(cut), "--agent", "agv1", "-o",
                     str(tmp_path / "m")]) == 0
    captured = capsys.readouterr()
    assert "truncated" in captured.err and '"truncated_input": true' in captured.out
    assert (tmp_path / "m.pgm").exists()


@pytest.mark.parametrize("mapping", ["prior", "camera"])
def test_the_brain_hands_out_the_map_it_plans_on(mapping):
    from agv_agent.brain import AgentBrain
    from world_sim.scenario import agent_config, load_scenario

    brain = AgentBrain(agent_config(load_scenario("pillar").with_overrides(mapping=mapping),
                                    "agv1"))
    occupied, known, origin, res = brain.map_now()
    cells = map_codec.cells_of(occupied, known)
    assert origin == (-1.0, -2.5) and res == 0.05 and cells.shape == (100, 180)
    if mapping == "prior":      # the floor plan: known everywhere, the pillar at (3, 0.05)
        assert known is None and np.array_equal(occupied, brain.field.occupied)
        assert cells[round((0.05 + 2.5) / res), round((3.0 + 1.0) / res)] == map_codec.OCCUPIED
    else:                       # nothing seen yet
        assert (cells == map_codec.UNKNOWN).all()
