"""`export --foxglove`: every channel read back with the plain mcap reader and decoded with
Foxglove's published protobuf classes (not the SDK that wrote them), values against the log."""
import json
import math
from collections import defaultdict
from pathlib import Path

import cv2
import numpy as np
import pytest
from agv_tools.cli import main as cli_main
from agv_tools.foxglove_layout import DEPLOY_AGENTS, layout_json
from agv_tools.foxglove_scene import MODE_COLOURS, topics
from foxglove_schemas_protobuf import Log_pb2, PackedElementField_pb2
from interop_log import (AGENTS, INTRINSICS, ORIGIN, RES, SHAPE, TICKS, depth_image, map_cells,
                         pose, write_log)
from interop_readers import read_foxglove


REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    d = tmp_path_factory.mktemp("fox")
    log = write_log(d / "fleet.mcap")
    assert cli_main(["export", str(log), "--foxglove", "-o", str(d / "fox.mcap")]) == 0
    return read_foxglove(d / "fox.mcap")


def test_every_channel_of_the_fleet_is_written(exported):
    assert set(exported) == set(topics(AGENTS))


def test_frame_tree_follows_the_true_poses(exported):
    tfs = exported["/tf"]
    assert len(tfs) == TICKS + 1
    t_ns, last = tfs[-1]
    assert t_ns == round(TICKS * 0.1 * 1e9)
    by_child = {tf.child_frame_id: tf for tf in last.transforms}
    for a in AGENTS:
        tf = by_child[f"{a}/base_link"]
        x, y, th = pose(a, TICKS)
        assert tf.parent_frame_id == "world"
        assert (tf.translation.x, tf.translation.y) == pytest.approx((x, y))
        assert 2 * math.atan2(tf.rotation.z, tf.rotation.w) == pytest.approx(th)
        cam = by_child[f"{a}/camera"]
        assert cam.parent_frame_id == f"{a}/base_link"
        assert cam.translation.z == pytest.approx(INTRINSICS["mount_height"])


def test_each_agv_is_a_scene_of_body_plan_and_reach_region(exported):
    entities = defaultdict(list)
    for _, update in exported["/agv2/scene"]:
        for e in update.entities:
            entities[e.id].append(e)
    body = entities["agv2/body"][-1]
    assert body.frame_id == "agv2/base_link" and body.frame_locked
    assert body.cylinders[0].size.x == pytest.approx(0.4) and len(body.arrows) == 1
    colours = {(round(e.cylinders[0].color.r, 2), round(e.cylinders[0].color.g, 2),
                round(e.cylinders[0].color.b, 2)) for e in entities["agv2/body"]}
    # grey until its first state says the mode, then driving and yielding
    assert colours == {(0.5, 0.5, 0.5), *(tuple(round(c, 2) for c in MODE_COLOURS[m])
                                          for m in ("driving", "yielding"))}
    plan = entities["agv2/plan"][-1]
    assert [len(line.points) for line in plan.lines] == [5, 4]   # DWA and MPC
    assert plan.lines[0].points[0].x == pytest.approx(0.05 * TICKS)
    region = entities["agv2/vd_region"][-1]
    assert region.frame_id == "world" and len(region.lines[0].points) > 3


def test_floor_plan_and_links(exported):
    scene = exported["/world/obstacles"][0][1].entities[0]
    assert len(scene.cylinders) == 1 and len(scene.cubes) == 1 and len(scene.spheres) == 2
    assert scene.cubes[0].size.x == pytest.approx(1.0)
    links = [u.entities[0].lines[0] for _, u in exported["/world/links"]]
    assert len(links[1].points) == 2 and len(links[0].points) == 2
    assert links[1].colors[0].g > links[1].colors[0].r     # both ways: green; one way: orange
    assert links[0].colors[0].r > links[0].colors[0].g


def test_map_grid_holds_the_agents_map(exported):
    grids = exported["/agv1/map"]
    assert len(grids) == TICKS // 5 + 1
    t_ns, g = grids[-1]
    assert t_ns == round(TICKS * 0.1 * 1e9) and g.frame_id == "world"
    assert (g.pose.position.x, g.pose.position.y) == ORIGIN
    assert g.column_count == SHAPE[1] and g.row_stride == SHAPE[1] and g.cell_stride == 1
    assert g.cell_size.x == RES and g.fields[0].name == "occupancy"
    assert g.fields[0].type == PackedElementField_pb2.PackedElementField.INT8
    cells = np.frombuffer(g.data, np.int8).reshape(SHAPE)
    assert np.array_equal(cells.view(np.uint8), map_cells("agv1", TICKS))
    assert set(np.unique(cells)) == {-1, 0, 100}


def test_depth_image_and_calibration(exported):
    images = exported["/agv1/camera/depth"]
    assert len(images) == TICKS // 2 + 1
    img = images[-1][1]
    assert img.format == "png" and img.frame_id == "agv1/camera"
    shown = cv2.imdecode(np.frombuffer(img.data, np.uint8), cv2.IMREAD_UNCHANGED)
    mm = depth_image(TICKS).astype(float)
    far = INTRINSICS["range_max"] * 1000.0
    assert shown.dtype == np.uint8 and shown[0, 0] == 0 and (shown[mm > 0] >= 1).all()
    assert np.array_equal(shown, np.rint(np.where(mm > 0, 1 + 254 * np.minimum(mm / far, 1), 0)))
    cal = exported["/agv1/camera/calibration"][-1][1]
    assert (cal.width, cal.height) == (16, 8)
    assert list(cal.K) == pytest.approx([INTRINSICS["fx"], 0, INTRINSICS["cx"], 0,
                                         INTRINSICS["fy"], INTRINSICS["cy"], 0, 0, 1])


def test_events_are_a_log_and_states_plot(exported):
    logs = [m for _, m in exported["/events"]]
    assert [m.message.split()[0] for m in logs] == ["start", "collision", "run_end"]
    assert logs[1].level == Log_pb2.Log.ERROR and logs[1].message.startswith("collision agv1 agv2")
    states = exported["/agv1/state"]
    assert [s["v"] for _, s in states] == pytest.approx([0.5 + 0.01 * k for k in range(TICKS + 1)])
    gaps = exported["/fleet/gaps"][0][1]
    assert gaps["min_m"] == pytest.approx(1.0 - 0.4)


def test_the_deploy_layout_is_the_generated_one_and_names_real_topics():
    committed = (REPO / "deploy" / "foxglove" / "agv-fleet.json").read_text()
    assert committed == layout_json(DEPLOY_AGENTS), "regenerate: see tools/foxglove_layout.py"
    known = set(topics(DEPLOY_AGENTS))
    text = json.loads(committed)
    refs = set()

    def walk(node):
        if isinstance(node, dict):
            for k, v in node.items():
                if k in ("value", "imageTopic", "calibrationTopic", "topicToRender"):
                    refs.add(v.split(".")[0])
                if k == "topics":
                    refs.update(v)
                walk(v)
        elif isinstance(node, list):
            for v in node:
                walk(v)
    walk(text)
    assert refs and refs <= known, refs - known
