"""Where a result came from: the command, the commit, the date and the machine.

Every result file a benchmark or an evaluation writes carries this block, so a number in the
docs can be traced to what produced it and rerun (`agv-fleet results` renders the tables).
"""
from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], cwd=Path(__file__).resolve().parent,
                             capture_output=True, text=True, timeout=10, check=False)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return out.stdout.strip() if out.returncode == 0 else None


def provenance(argv: list[str] | None = None) -> dict:
    """The command line (as `agv-fleet ...`), the checkout's commit (with `dirty` when it has
    uncommitted changes), the UTC date and the machine."""
    argv = list(sys.argv[1:] if argv is None else argv)
    commit = _git("rev-parse", "HEAD")
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no")) if commit else None
    return {
        "command": "agv-fleet " + shlex.join(argv),
        "commit": commit, "dirty": dirty,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "machine": {"system": platform.system(), "release": platform.release(),
                    "machine": platform.machine(), "cpus": os.cpu_count(),
                    "python": platform.python_version()},
    }
