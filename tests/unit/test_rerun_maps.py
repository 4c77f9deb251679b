"""The rerun recording shows each AGV's map and its depth image."""
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from agv_tools.viewer import convert, map_image
from interop_log import map_cells, write_log


def test_map_image_is_north_up_grey_levels():
    img = map_image(map_cells("agv1", 4))
    assert set(np.unique(img)) == {0, 128, 255}
    assert (img[-1] == 0).all()         # the origin's row (all occupied) at the bottom


def test_view_logs_maps_and_depth_images(tmp_path):
    out = tmp_path / "fleet.rrd"
    convert(write_log(tmp_path / "fleet.mcap"), out)
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if rerun is None:
        pytest.skip("rerun CLI not installed")
    v = subprocess.run([rerun, "rrd", "verify", str(out)], check=False, capture_output=True,
                       text=True, timeout=120)
    assert v.returncode == 0, v.stdout + v.stderr
    printed = subprocess.run([rerun, "rrd", "print", str(out)], check=False, capture_output=True,
                             text=True, timeout=120).stdout
    for path in ("/maps/agv1", "/maps/agv2", "/cameras/agv1/depth", "/cameras/agv2/depth"):
        assert f" {path} " in printed, path
