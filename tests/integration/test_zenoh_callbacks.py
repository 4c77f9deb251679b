"""How samples reach the fleet's callbacks: `transport.direct` runs a
subscriber's callback in the Zenoh thread that received the sample, not in a Python thread of
its own per subscriber (zenoh-python's default for a plain callable). Two real sessions on
loopback, explicit endpoints, no scouting."""
import queue
import threading
import time

import pytest
import zenoh
from agv_tools.launcher import free_port

from agv_agent.transport import direct, zenoh_config

pytestmark = pytest.mark.integration

WAIT_S = 10.0        # bounded wait for the route, sized for a loaded 2-core machine


def _thread_of_a_sample(pub_session, sub_session, handler) -> threading.Thread:
    """The thread that ran the subscriber's callback for a sample put by the other session."""
    seen: queue.Queue = queue.Queue()
    sub = sub_session.declare_subscriber("t/cb", handler(
        lambda s: seen.put((threading.current_thread(), s.payload.to_bytes()))))
    pub = pub_session.declare_publisher("t/cb")
    deadline = time.monotonic() + WAIT_S
    try:
        while time.monotonic() < deadline:   # until the route exists: early puts are lost
            pub.put(b"x")
            try:
                thread, payload = seen.get(timeout=0.2)
            except queue.Empty:
                continue
            assert payload == b"x"
            return thread
        raise AssertionError(f"no sample within {WAIT_S} s")
    finally:
        sub.undeclare()
        pub.undeclare()


def test_a_direct_callback_runs_in_the_receiving_zenoh_thread():
    port = free_port()
    with zenoh.open(zenoh_config(listen=[f"tcp/127.0.0.1:{port}"])) as a, \
            zenoh.open(zenoh_config(connect=[f"tcp/127.0.0.1:{port}"])) as b:
        plain = _thread_of_a_sample(a, b, lambda f: f)
        fast = _thread_of_a_sample(a, b, direct)
    # zenoh-python's default for a callable: a Python thread the binding started for it
    assert not isinstance(plain, threading._DummyThread)
    assert plain is not threading.main_thread()
    # direct: Zenoh's own (Rust) thread, which Python knows only as a dummy thread
    assert isinstance(fast, threading._DummyThread)
