"""trajectories.png is drawn on a Figure of its own, never through pyplot's global state, so
eval's worker threads can draw at once and each gets exactly the picture a lone caller gets."""
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from agv_tools.plot import plot_run
from agv_tools.summarize_cli import builder_from_log

LOG = Path(__file__).resolve().parent.parent / "fixtures" / "wire-v1.mcap"


def test_plots_drawn_by_many_threads_at_once_equal_one_drawn_alone(tmp_path):
    builder, _ = builder_from_log(LOG)
    plot_run(builder, tmp_path / "alone.png")
    alone = (tmp_path / "alone.png").read_bytes()
    paths = [tmp_path / f"t{i}.png" for i in range(8)]
    with ThreadPoolExecutor(max_workers=8) as pool:
        list(pool.map(lambda p: plot_run(builder, p), paths))
    assert all(p.read_bytes() == alone for p in paths)


def test_the_plotting_modules_do_not_import_pyplot():
    code = ("import sys, agv_tools.plot, agv_tools.viewer, agv_tools.launcher, "
            "agv_tools.evaluate; print('matplotlib.pyplot' in sys.modules)")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       check=True)
    assert p.stdout.strip() == "False"
