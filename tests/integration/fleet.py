"""Helpers for integration tests: real processes, real Zenoh sessions on loopback.

Every wait is a bounded wait on a condition (a message arriving, a process exiting), sized for
a loaded 2-core machine; nothing sleeps to synchronise.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import zenoh

from agv_agent import protocol
from agv_agent.protocol import Keys
from agv_agent.transport import zenoh_config

RUN_TIMEOUT_S = 300          # one whole `agv-fleet run` of a paper scenario, loaded machine


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "agv_tools.cli", *args]


def run(*args: str, timeout: float = RUN_TIMEOUT_S) -> subprocess.CompletedProcess:
    return subprocess.run(cli(*args), capture_output=True, text=True, timeout=timeout, check=False,
                          env=dict(os.environ, PYTHONUNBUFFERED="1"))


def run_fleet(scenario: str, out: Path, *flags: str) -> dict:
    p = run("run", scenario, "--out", str(out), "--quiet", *flags)
    assert p.returncode == 0, f"exit {p.returncode}\n{p.stdout}\n{p.stderr}"
    return json.loads((out / "summary.json").read_text())


def children_of(pid: int) -> set[int]:
    """Direct children of a process, from /proc (no psutil needed)."""
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.add(int(entry.name))
    return out


def alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def wait_matched(session: zenoh.Session, key: str, timeout: float = 20.0) -> None:
    """Return once a subscriber somewhere matches `key` for this session. A subscriber's
    declaration reaches the other sessions (through a router) a little after it is made;
    a put before that reaches nobody, which a test then waits out in vain."""
    pub = session.declare_publisher(key)
    matched = threading.Event()
    listener = pub.declare_matching_listener(lambda status: status.matching and matched.set())
    try:
        if not pub.matching_status.matching:
            assert matched.wait(timeout), f"no subscriber matched {key} within {timeout:.0f} s"
    finally:
        listener.undeclare()
        pub.undeclare()


class Bus:
    """A test's own Zenoh session that collects decoded messages by key."""

    def __init__(self, session: zenoh.Session, ns: str = "agv"):
        self.session = session
        self.keys = Keys(ns)
        self.cond = threading.Condition()
        self.messages: list[tuple[str, str, dict]] = []
        self.alive: set[str] = set()
        self._subs = [
            session.declare_subscriber(self.keys.all, self._on),
            session.liveliness().declare_subscriber(self.keys.all_alive, self._on_alive,
                                                    history=True),
        ]

    def _on(self, sample):
        key = str(sample.key_expr)
        t = self.keys.message_type(key)
        if t is None:
            return
        msg = protocol.decode(t, sample.payload.to_bytes())
        if msg is not None:
            with self.cond:
                self.messages.append((key, t, msg))
                self.cond.notify_all()

    def _on_alive(self, sample):
        name = self.keys.agent_of(sample.key_expr)
        with self.cond:
            if sample.kind == zenoh.SampleKind.PUT:
                self.alive.add(name)
            else:
                self.alive.discard(name)
            self.cond.notify_all()

    def wait_for(self, predicate, timeout: float, what: str):
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                result = predicate(self)
                if result:
                    return result
                left = deadline - time.monotonic()
                assert left > 0, f"timed out after {timeout:.0f} s waiting for {what}"
                self.cond.wait(min(left, 0.5))

    def events(self, kind: str) -> list[dict]:
        return [m for _, t, m in self.messages if t == "events" and m["kind"] == kind]

    def of_type(self, msg_type: str) -> list[tuple[str, dict]]:
        return [(k, m) for k, t, m in self.messages if t == msg_type]


@contextmanager
def bus_session(connect: str, ns: str = "agv"):
    conf = zenoh_config("peer", connect=[connect], listen=["tcp/127.0.0.1:0"])
    with zenoh.open(conf) as session:
        yield Bus(session, ns)


@contextmanager
def running_fleet(scenario: Path, out: Path, *flags: str, start_timeout_s: float = 60.0):
    """`agv-fleet run SCENARIO --out OUT --quiet FLAGS` in the background, for tests that act on
    a fleet while it runs (`agv-fleet inject`). Yields the launcher once it has written
    OUT/endpoint (where the fleet listens); on exit a launcher still running is killed. The
    test waits for the launcher itself (`fleet.wait(timeout=...)`) and checks its exit code."""
    fleet = subprocess.Popen(cli("run", str(scenario), "--out", str(out), "--quiet", *flags),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + start_timeout_s
        while not (out / "endpoint").exists():        # polling a file the launcher writes
            assert fleet.poll() is None and time.monotonic() < deadline, fleet.communicate()
            time.sleep(0.1)
        yield fleet
    finally:
        if fleet.poll() is None:
            fleet.kill()
            fleet.wait()


@contextmanager
def processes(*argvs: list[str], logdir: Path):
    """Start processes; on exit, end any still running (they are ours)."""
    logdir.mkdir(parents=True, exist_ok=True)
    procs = []
    try:
        for i, argv in enumerate(argvs):
            with open(logdir / f"p{i}.log", "wb") as log:
                procs.append(subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT,
                                              stdin=subprocess.DEVNULL))
        yield procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
