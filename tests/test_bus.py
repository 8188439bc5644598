"""swarm.bus over real Zenoh: a router process on a free loopback port, clients in this
process and in child processes. Waits are bounded and generous; nothing asserts speed
except that a frozen process is noticed well inside zenoh's default 10 s lease."""

from __future__ import annotations

import logging
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from swarm.bus import Bus, BusError, QueryError, make_config, wait_for_router
from tests.helpers import wait_for

pytestmark = [pytest.mark.e2e, pytest.mark.timing]

CHILD = [sys.executable, "-m", "tests.helpers.bus_child"]  # from the root: Child's cwd


def put_until_received(pub, rx, payload: bytes = b"sync", timeout: float = 10.0):
    """A fresh subscription takes a moment to reach the publisher's side; until then
    samples go nowhere. Publish until one arrives, so the test starts from a known state."""
    msg = wait_for(lambda: (pub.put(payload), rx.recv(timeout=0.05))[1], timeout,
                   "the subscription to become effective", every=0)
    rx.drain()
    return msg


@pytest.fixture
def two(router):
    with Bus(router) as a, Bus(router) as b:
        yield a, b


def test_make_config_sets_lease_and_no_multicast():
    cfg = make_config("client", connect=["tcp/127.0.0.1:7447"], lease_ms=1000)
    assert cfg.get_json("transport/link/tx/lease") == "1000"
    assert cfg.get_json("transport/link/tx/keep_alive") == "4"
    assert cfg.get_json("scouting/multicast/enabled") == "false"
    assert cfg.get_json("mode") == '"client"'
    with pytest.raises(BusError, match="nonsense"):
        make_config("client", connect=["nonsense"])


def test_pubsub_delivers_payload_and_attachment(two):
    a, b = two
    rx = a.subscribe_queue("t/**")
    pub = b.publisher("t/one")
    put_until_received(pub, rx)
    pub.put(b"with", attachment=b"meta")
    pub.put(b"without")
    b.put("t/two", b"one-shot", attachment=b"att2")
    got = [rx.recv(timeout=5) for _ in range(3)]
    assert got == [("t/one", b"with", b"meta"), ("t/one", b"without", None),
                   ("t/two", b"one-shot", b"att2")]


def test_callback_subscriber_gets_key_payload_attachment(two):
    a, b = two
    got, ev = [], threading.Event()
    a.subscribe("cb/*", lambda k, p, at: (got.append((k, p, at)), ev.set()))
    pub = b.publisher("cb/x")
    wait_for(lambda: (pub.put(b"p", attachment=b"a"), ev.wait(0.05))[1], 10,
             "a sample with its attachment", every=0.01)
    assert got[0] == ("cb/x", b"p", b"a")


def test_block_publisher_delivers_10000_in_order(two):
    a, b = two
    n = 10_000
    seen: list[int] = []
    done = threading.Event()

    def on(key, payload, att):
        seen.append(int(payload))
        if len(seen) >= n + 1:
            done.set()

    a.subscribe("lock/step", on)
    pub = b.publisher("lock/step", block=True)
    wait_for(lambda: (pub.put(b"-1"), len(seen) > 0)[1], 10, "a sample", every=0.01)
    seen.clear()
    for i in range(n):
        pub.put(str(i).encode())
    pub.put(b"-2")  # marks the end, so done fires even if the warm-up left extras
    assert done.wait(30), f"only {len(seen)} of {n} arrived"
    tail = [s for s in seen if s >= 0]
    assert tail == list(range(n))


def test_token_vanishes_after_sigkill_of_its_process(router, spawn):
    key = "test/alive/robot/7"
    changes: list[tuple[str, bool]] = []
    lost = threading.Event()

    def on_change(k, alive):
        changes.append((k, alive))
        if not alive:
            lost.set()

    with Bus(router) as watcher:
        watcher.watch_liveliness("test/alive/**", on_change)
        child = spawn([*CHILD, "token", router, key])
        child.expect("ready")
        wait_for(lambda: (key, True) in changes, 10, "the token's arrival", every=0.01)
        # a liveliness query can come back short on a loaded machine: ask until it answers
        wait_for(lambda: watcher.alive_now("test/alive/**") == {key}, 10, "the token alive now", every=0.01)
        os.kill(child.pid, signal.SIGKILL)
        assert lost.wait(10), "token still alive 10 s after SIGKILL"
        assert changes[-1] == (key, False)
        assert watcher.alive_now("test/alive/**") == set()


def test_frozen_process_token_expires_with_short_lease(router, spawn):
    # SIGSTOP keeps the socket open: only the lease (1 s here, 10 s by zenoh's default)
    # can reveal the process is gone.
    key = "test/alive/robot/8"
    lost = threading.Event()
    with Bus(router) as watcher:
        watcher.watch_liveliness(key, lambda k, alive: alive or lost.set())
        child = spawn([*CHILD, "token", router, key])
        child.expect("ready")
        wait_for(lambda: watcher.alive_now(key) == {key}, 10, "the token alive now", every=0.01)
        os.kill(child.pid, signal.SIGSTOP)
        try:
            assert lost.wait(6), "frozen process not noticed within 6 s"
        finally:
            os.kill(child.pid, signal.SIGCONT)


def test_liveliness_history_reports_existing_tokens(two):
    a, b = two
    tok = b.token("hist/1")
    wait_for(lambda: a.alive_now("hist/*") == {"hist/1"}, 10, "hist/1 alive now", every=0.01)
    seen = []
    a.watch_liveliness("hist/*", lambda k, alive: seen.append((k, alive)), history=True)
    wait_for(lambda: ("hist/1", True) in seen, 10, "hist/1 seen arriving", every=0.01)
    tok.undeclare()
    wait_for(lambda: ("hist/1", False) in seen, 10, "hist/1 seen leaving", every=0.01)


def test_query_round_trip(two):
    a, b = two
    b.queryable("svc/upper", lambda p: p.upper())
    wait_for(lambda: _try_query(a, "svc/upper", b"abc") == [b"ABC"], 10, "svc/upper's answer", every=0.01)
    assert a.query("svc/upper") == [b""]


def _try_query(bus, key, payload):
    try:
        return bus.query(key, payload, timeout=0.5)
    except BusError:
        return None


def test_query_handler_raising_gives_query_error(two):
    a, b = two

    def handler(p: bytes) -> bytes:
        raise ValueError(f"bad request {p!r}")

    b.queryable("svc/bad", handler)
    b.queryable("svc/ok", lambda p: b"ok")
    wait_for(lambda: _try_query(a, "svc/ok", b"") == [b"ok"], 10, "svc/ok's answer", every=0.01)
    with pytest.raises(QueryError, match=r"svc/bad.*ValueError: bad request b'zz'"):
        a.query("svc/bad", b"zz")
    assert b.callback_errors == 1
    assert a.query("svc/ok") == [b"ok"]  # the queryable side is still serving


def test_query_without_queryable_raises_bus_error_naming_key(two):
    a, _ = two
    with pytest.raises(BusError, match="nobody/home"):
        a.query("nobody/home", timeout=0.5)


def test_a_callback_publishing_as_the_bus_closes_is_not_an_error(router, caplog):
    """A sample handled while its bus closes (a robot's token going as the run ends) may
    try to publish: that is shutdown, not a failure to report with a traceback."""
    entered, outcome = threading.Event(), []

    def on_sample(key, payload, att):
        entered.set()
        deadline = time.monotonic() + 5.0
        while not a.closed and time.monotonic() < deadline:
            time.sleep(0.01)
        try:
            a.put("late/out", b"x")
        except BusError as e:
            outcome.append(e)
            raise

    with Bus(router) as b:
        a = Bus(router)
        try:
            a.subscribe("late/in", on_sample)
            pub = b.publisher("late/in", block=True)
            wait_for(lambda: (pub.put(b"go"), entered.wait(0.2))[1], 10, "the callback entered", every=0.01)
        finally:
            with caplog.at_level(logging.ERROR, logger="swarm.bus"):
                a.close()
                wait_for(lambda: bool(outcome), 10, "the late publish's outcome", every=0.01)
    assert a.callback_errors == 0
    assert not [r for r in caplog.records if "late/in" in r.getMessage()]


def test_callback_exceptions_are_counted_logged_once_and_do_not_stop_delivery(two, caplog):
    a, b = two
    good: list[bytes] = []

    def flaky(key, payload, att):
        if payload.startswith(b"bad"):
            raise RuntimeError("boom")
        good.append(payload)

    rx = a.subscribe_queue("err/k")
    a.subscribe("err/k", flaky)
    pub = b.publisher("err/k", block=True)
    put_until_received(pub, rx, b"sync")
    with caplog.at_level(logging.ERROR, logger="swarm.bus"):
        for i in range(5):
            pub.put(b"bad%d" % i)
        pub.put(b"after")
        wait_for(lambda: b"after" in good, 10, "the sample after the bad one", every=0.01)
    assert a.callback_errors == 5
    logged = [r for r in caplog.records if "boom" in r.getMessage()]
    assert 1 <= len(logged) <= 2  # once per key per second, not once per sample


def test_receiver_times_out_and_is_woken_by_close(router):
    bus = Bus(router)
    rx = bus.subscribe_queue("q/none")
    assert rx.recv(timeout=0.05) is None
    result = []
    reader = threading.Thread(target=lambda: result.append(rx.recv()))
    reader.start()
    time.sleep(0.1)
    bus.close()
    reader.join(5)
    assert not reader.is_alive() and result == [None] and rx.closed
    bus.close()  # idempotent
    with pytest.raises(BusError, match="closed"):
        bus.put("x", b"")


def test_router_on_port_in_use_exits_2_naming_endpoint(router):
    r = subprocess.run([sys.executable, "-m", "swarm.bus", "--listen", router],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert router in r.stderr and "in use" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_router_with_bad_endpoint_exits_2():
    r = subprocess.run([sys.executable, "-m", "swarm.bus", "--listen", "tcp/127.0.0.1"],
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "tcp/127.0.0.1" in r.stderr


def test_client_without_router_fails_fast(free_port, spawn):
    endpoint = f"tcp/127.0.0.1:{free_port}"
    child = spawn([*CHILD, "open", endpoint])
    line = child.expect("BusError", timeout=20)
    assert f"no router at {endpoint}" in line
    assert child.wait(10) == 3
    with pytest.raises(BusError, match="no router"):
        wait_for_router(endpoint, 0.3)


def test_wait_for_router_returns_when_up(router):
    wait_for_router(router, 5)


def test_usrpwd_auth(start_router, tmp_path):
    users = tmp_path / "users.txt"
    users.write_text("robot:secret\n")
    endpoint = start_router("--auth-file", str(users))
    with Bus(endpoint, user="robot", password="secret") as bus:
        assert not bus.closed
    with pytest.raises(BusError, match="user/password"):
        Bus(endpoint, user="robot", password="wrong", connect_timeout=0.5)


@pytest.mark.parametrize("how", ["close", "forget"])
def test_process_with_callback_subscriber_exits(router, spawn, how):
    # "close" is the contract; "forget" checks the exit hook that saves a process whose
    # author forgot: zenoh's callback threads would otherwise keep it alive forever.
    child = spawn([*CHILD, "subscriber", router, "exit/k", how])
    child.expect("ready")
    with Bus(router) as bus:
        pub = bus.publisher("exit/k")
        wait_for(lambda: (pub.put(b"x"), "got" in child.out)[1], 10,
                 "the child's subscriber to get a sample", every=0.01)
    assert child.wait(15) == 0


def test_slow_queryable_times_out_as_bus_error_not_query_error(two):
    a, b = two
    release = threading.Event()
    b.queryable("svc/slow", lambda p: (release.wait(5), b"late")[1])
    b.queryable("svc/ready", lambda p: b"")
    wait_for(lambda: _try_query(a, "svc/ready", b"") == [b""], 10, "svc/ready's answer", every=0.01)
    try:
        with pytest.raises(BusError, match="no reply to query svc/slow") as info:
            a.query("svc/slow", timeout=0.3)
        assert not isinstance(info.value, QueryError)
    finally:
        release.set()


def test_publisher_is_matched_once_a_subscriber_is_known(two):
    a, b = two
    pub = b.publisher("match/k", block=True)
    assert not pub.matched  # nobody subscribes yet: a put now reaches nobody
    rx = a.subscribe_queue("match/k")
    wait_for(lambda: pub.matched, 10, "the router to tell of the subscriber")
    pub.put(b"first")  # the first put after matching is delivered, no retry
    assert rx.recv(timeout=5) == ("match/k", b"first", None)
    b.close()
    assert not pub.matched


def test_publisher_after_close_raises_bus_error(router):
    bus = Bus(router)
    pub = bus.publisher("closed/k")
    bus.close()
    with pytest.raises(BusError, match="closed/k"):
        pub.put(b"x")
