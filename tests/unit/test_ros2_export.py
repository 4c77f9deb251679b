"""`export --ros2`: decoded by two independent readers (rosbags' and the mcap ROS 2 decoder),
every value checked against the original log."""
import math

import numpy as np
import pytest
from agv_tools.cli import main as cli_main
from agv_tools.ros2_convert import topic_type
from interop_log import (AGENTS, INTRINSICS, ORIGIN, RES, SHAPE, TICKS, depth_image, map_cells,
                         pose, write_log)
from interop_readers import with_mcap_ros2, with_rosbags

TOPICS = {"/tf", "/tf_static", "/rosout"} | {
    f"/{a}/{t}" for a in AGENTS for t in (
        "odom", "ground_truth", "cmd_vel", "plan", "mpc_prediction", "map",
        "camera/depth/image_raw", "camera/depth/camera_info")}


@pytest.fixture(scope="module", params=["file", "dir"])
def bag(request, tmp_path_factory):
    d = tmp_path_factory.mktemp("ros2")
    log = write_log(d / "fleet.mcap")
    dst = d / ("out.mcap" if request.param == "file" else "bag")
    assert cli_main(["export", str(log), "--ros2", "-o", str(dst)]) == 0
    if request.param == "dir":
        assert (dst / "metadata.yaml").exists()
        return dst, next(dst.glob("*.mcap"))
    return dst, dst


def test_both_readers_see_the_same_topics_types_and_stamps(bag):
    path, storage = bag
    a, b = with_rosbags(path), with_mcap_ros2(storage)
    assert set(a) == set(b) == TOPICS
    for topic in TOPICS:
        assert [(t, ty) for t, ty, _ in a[topic]] == [(t, ty) for t, ty, _ in b[topic]]
        assert all(ty == topic_type(topic) for _, ty, _ in a[topic])


def stamp_s(s) -> float:
    return s.sec + s.nanosec * 1e-9


@pytest.mark.parametrize("reader", [with_rosbags, with_mcap_ros2])
def test_values_match_the_log(bag, reader):
    path, storage = bag
    msgs = reader(path if reader is with_rosbags else storage)
    odom = [m for _, _, m in msgs["/agv1/odom"]]
    assert len(odom) == TICKS + 1
    for k, o in enumerate(odom):
        x, y, th = pose("agv1", k)
        assert stamp_s(o.header.stamp) == pytest.approx(0.1 * k)
        assert o.header.frame_id == "world" and o.child_frame_id == "agv1/base_link"
        assert (o.pose.pose.position.x, o.pose.pose.position.y) == pytest.approx((x, y))
        q = o.pose.pose.orientation
        assert 2 * math.atan2(q.z, q.w) == pytest.approx(th)
        assert (o.twist.twist.linear.x, o.twist.twist.angular.z) == pytest.approx(
            (0.5 + 0.01 * k, 0.2))
    cmds = msgs["/agv2/cmd_vel"]
    assert [(m.linear.x, m.angular.z) for _, _, m in cmds] == [
        (0.5 + 0.01 * k, -0.1) for k in range(TICKS + 1)]          # doubles, bit for bit
    assert [t for t, _, _ in cmds] == [round(0.1 * k * 1e9) for k in range(TICKS + 1)]
    tf = msgs["/tf"][-1][2].transforms[0]
    assert tf.header.frame_id == "world" and tf.child_frame_id.endswith("/base_link")
    static = {m.transforms[0].child_frame_id: m.transforms[0] for _, _, m in msgs["/tf_static"]}
    assert set(static) == {"agv1/camera", "agv2/camera"}
    assert static["agv1/camera"].transform.translation.z == pytest.approx(0.3)
    plan = msgs["/agv1/plan"][-1][2]
    assert [p.pose.position.x for p in plan.poses] == pytest.approx(
        [0.05 * TICKS + 0.1 * j for j in range(5)])
    grid = msgs["/agv2/map"][-1][2]
    assert (grid.info.width, grid.info.height) == (SHAPE[1], SHAPE[0])
    assert grid.info.resolution == float(np.float32(RES))          # float32 in the message
    assert (grid.info.origin.position.x, grid.info.origin.position.y) == ORIGIN
    cells = np.asarray(grid.data, np.int8).reshape(SHAPE)
    assert np.array_equal(cells.view(np.uint8), map_cells("agv2", TICKS))
    img = msgs["/agv1/camera/depth/image_raw"][-1][2]
    assert (img.encoding, img.width, img.height, img.step) == ("16UC1", 16, 8, 32)
    assert img.header.frame_id == "agv1/camera"
    depth = np.frombuffer(bytes(img.data), "<u2").reshape(8, 16)
    assert np.array_equal(depth, depth_image(TICKS))
    info = msgs["/agv1/camera/depth/camera_info"][-1][2]
    assert list(info.k) == pytest.approx([INTRINSICS["fx"], 0, INTRINSICS["cx"], 0,
                                          INTRINSICS["fy"], INTRINSICS["cy"], 0, 0, 1])
    logs = [m for _, _, m in msgs["/rosout"]]
    assert [m.msg.split()[0] for m in logs] == ["start", "collision", "run_end"]
    assert logs[1].level == 40
