"""How a process stops: on SIGINT/SIGTERM (`install_stop_handlers`), and when the process that
started it is gone, however it died (`Lifeline`, `watch`).

The parent holds the write end of a pipe and each child inherits the read end. Nothing is ever
written: when the parent exits, even by SIGKILL, the kernel closes its end and the child's read
returns end-of-file. The child then stops as on SIGTERM (its own clean shutdown), and exits
outright if that takes longer than `grace_s`. Unlike PR_SET_PDEATHSIG this does not depend on
which of the parent's threads started the child, and works on any POSIX system.
"""
from __future__ import annotations

import os
import signal
import sys
import threading


class Lifeline:
    """The parent's side: the pipe whose read end the children get (`fd`, for `pass_fds`)."""

    def __init__(self):
        self.fd, self._write = os.pipe()     # both non-inheritable; pass_fds passes only `fd`

    def close(self) -> None:
        for fd in (self.fd, self._write):
            try:
                os.close(fd)
            except OSError:
                pass


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set `stop`: the process ends its loop and shuts down cleanly."""
    def handler(signum, frame):
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)


def watch(fd: int, grace_s: float = 5.0) -> threading.Thread:
    """The child's side: SIGTERM to itself when `fd` reaches end-of-file, then exit 1 if it is
    still running `grace_s` later."""

    def run() -> None:
        try:
            while os.read(fd, 1):
                pass
        except OSError:
            pass
        print("the process that started this one is gone: stopping", file=sys.stderr,
              flush=True)
        os.kill(os.getpid(), signal.SIGTERM)
        threading.Event().wait(grace_s)
        os._exit(1)

    t = threading.Thread(target=run, name="lifeline", daemon=True)
    t.start()
    return t


def watch_parent(parent_pid: int, period_s: float = 0.5) -> threading.Thread:
    """A pool worker's lifeline: a spawn pool hands its workers no pipe of ours, so the worker
    looks at its parent's pid every `period_s` and exits once it has been re-parented (the
    parent is gone, however it died). Killed by SIGTERM, `eval --in-process` left its workers
    running on for minutes."""
    tick = threading.Event()

    def run() -> None:
        while os.getppid() == parent_pid:
            tick.wait(period_s)
        os._exit(1)

    t = threading.Thread(target=run, name="parent-watch", daemon=True)
    t.start()
    return t
