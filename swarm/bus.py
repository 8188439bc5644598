"""The only module that imports zenoh: sessions, pub/sub, liveliness, queries, the router.

Everything above this module speaks bytes and plain callables; zenoh types never leak out
(except the `zenoh.Config` that `make_config` returns, which only this module consumes).

Callbacks (`subscribe`, `watch_liveliness`, `queryable`) run on a Python thread that
zenoh-python starts for each declared callback, one thread per declaration, so one
subscriber's callbacks run one at a time and in arrival order. Keep them short; hand work
to your own thread through `subscribe_queue` if it is slow, or read a `channel` from the
thread that does the work (no Python hand-off at all: zenoh's receive thread wakes it).

What costs CPU here is not Python but a wake-up and a system call per message and hop: an
express sample costs about 30 us of CPU in the sender, the router and the receiver each;
samples sent back to back without `express` go out batched, about 6 us each
(docs/performance.md). Publish a burst without express and let zenoh batch it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import queue
import re
import signal
import socket
import sys
import threading
import time
import weakref
from collections.abc import Callable, Iterable
from typing import Any, NamedTuple

# zenoh's runtime threads are left as zenoh sets them (ZENOH_RUNTIME unset). Fewer threads
# (rx, acc and net handed over to one app worker) cost a round trip 15-20 % less CPU here,
# and tx too about half in the router, but under load they stop delivery: a busy recorder
# got 1 truth sample of 300, and at 96 robots the supervisor stalled for good (zenoh-python
# feeds a slow Python callback from inside the receive task, which then blocks the only
# worker). docs/performance.md has the figures.
import zenoh
import zenoh.ext as zext

from swarm import stop_signals
from swarm.secure import CRED_ENV, acl_items, read_credentials
from swarm.topics import DEFAULT_ENDPOINT

log = logging.getLogger(__name__)

# zenoh's Rust side logs to stdout (where a CLI prints its results), and at error level on
# every refused handshake retry, which BusError already reports. RUST_LOG still wins.
zenoh.init_log_from_env_or("error,zenoh_transport::unicast::establishment=off")

# Looked up once: these run for every sample. (pyo3 enums are fresh objects per access, so
# compare with ==, never `is`.)
_PUT = zenoh.SampleKind.PUT
_BLOCK, _DROP = zenoh.CongestionControl.BLOCK, zenoh.CongestionControl.DROP

_PRIORITIES = ("real_time", "interactive_high", "interactive_low", "data_high", "data",
               "data_low", "background")


class BusError(RuntimeError):
    """A transport failure explained in one line, fit to show a user."""


class QueryError(BusError):
    """The queryable answered with an error (its handler raised)."""


def _why(err: Exception) -> str:
    """zenoh's message without the Rust source location it appends."""
    text = str(err)
    if m := re.search(r'msg: "(.*?)"', text):  # a Json5Err(Message { msg: "..." }) wrapper
        text = m.group(1)
    text = text.split(" at /", 1)[0].strip().rstrip(".!")
    return re.sub(r"\s+", " ", text)


def _endpoints(value: str | Iterable[str]) -> list[str]:
    return [value] if isinstance(value, str) else list(value)


def make_config(mode: str = "client", connect: Iterable[str] = (), listen: Iterable[str] = (),
                lease_ms: int = 1000, multicast: bool = False, user: str | None = None,
                password: str | None = None, extra: dict[str, Any] | None = None,
                connect_timeout_ms: int = 2000) -> zenoh.Config:
    """A session config: no multicast scouting, a short lease, fail fast without a router.

    `lease_ms` is announced to the other side, which drops this process (and its liveliness
    tokens) when it hears nothing for that long: it is what bounds the detection of a
    frozen process. `extra` maps config paths to JSON-able values, inserted last.
    """
    if mode not in ("client", "peer", "router"):
        raise BusError(f"mode must be client, peer or router, not {mode!r}")
    connect, listen = _endpoints(connect), _endpoints(listen)
    items: dict[str, Any] = {
        "mode": mode,
        "scouting/multicast/enabled": multicast,
        # Peers need gossip (relayed by the router) to find each other without multicast;
        # a client only ever talks to its router.
        "scouting/gossip/enabled": mode != "client",
        "transport/link/tx/lease": int(lease_ms),
        # zenoh's own ratio: four keep-alives per lease survive one or two lost ones.
        "transport/link/tx/keep_alive": 4,
    }
    if mode == "router" or not multicast:
        # Opening waits scouting/delay (500 ms) for scouted peers; with nothing to scout
        # that is dead time at every process start.
        items["scouting/delay"] = 0
    if connect:
        items["connect/endpoints"] = connect
        if mode != "router":
            # Keep retrying a refused or silent router for this long, then fail the open:
            # covers a router still starting, and bounds the wait on a dead one.
            # A client that loses its router once open retries for good with these same
            # periods (timeout and exit_on_failure only bound the open), and its declared
            # subscribers, queryables and liveliness tokens come back with it. From a
            # restarted router listening to samples flowing again: 0.09-0.49 s measured
            # (outages of 0.2-25 s), at worst one period_max_ms, as every client lost the
            # router at the same instant and retries in step. tests/test_router_restart.py
            items["connect/timeout_ms"] = int(connect_timeout_ms)
            items["connect/exit_on_failure"] = True
            items["connect/retry"] = {"period_init_ms": 100, "period_max_ms": 500,
                                      "period_increase_factor": 2}
    if listen:
        items["listen/endpoints"] = listen
        items["listen/exit_on_failure"] = True  # a port in use must fail the open
    if user is not None or password is not None:
        items["transport/auth/usrpwd/user"] = user or ""
        items["transport/auth/usrpwd/password"] = password or ""
    items.update(extra or {})
    config = zenoh.Config()
    for path, value in items.items():
        try:
            config.insert_json5(path, json.dumps(value))
        except zenoh.ZError as e:
            if path.endswith("/endpoints"):
                raise BusError(f"bad endpoint in {' '.join(value)}: {_why(e)}") from None
            raise BusError(f"bad zenoh config {path}={value!r}: {_why(e)}") from None
    return config


# Realtime runs send droppable (DROP) traffic: let it wait up to 10 ms for room in a link's
# queue of 8 batches (zenoh's defaults: 1 ms, 2). With the defaults a realtime run of 24
# robots lost a quarter of its sensor messages and commands in the router whenever a tx task
# was not scheduled within the millisecond (54 % of the ticks had a robot missing); with
# these none was lost (0.5 %, docs/performance.md). Lockstep traffic is BLOCK and keeps the
# defaults: there only a flood is droppable, and under a fuzz run of 100 000 bad samples
# the longer wait let a robot's link to the router lapse once in about six runs.
REALTIME_QUEUES = {
    "transport/link/tx/queue/congestion_control/drop/wait_before_drop": 10000,
    "transport/link/tx/queue/size/data": 8,
}


def session_extra(clock: str) -> dict[str, Any]:
    """The config items a process of a run with this clock adds to its sessions."""
    return dict(REALTIME_QUEUES) if clock == "realtime" else {}


def _credentials(path: str) -> tuple[str, str]:
    try:
        return read_credentials(path)
    except (OSError, ValueError) as e:
        raise BusError(f"${CRED_ENV}: cannot log in with {path}: "
                       f"{getattr(e, 'strerror', None) or e}") from None


def _tcp_listening(endpoint: str) -> bool:
    m = re.fullmatch(r"tcp/\[?(.+?)\]?:(\d+)", re.split(r"[?#]", endpoint)[0])
    if not m:
        return False
    try:
        socket.create_connection((m.group(1), int(m.group(2))), timeout=0.5).close()
    except OSError:
        return False
    return True


def _connect_error(endpoints: list[str], err: Exception, timeout: float) -> str:
    where = ", ".join(endpoints) or "(no endpoint)"
    if "Unable to connect" not in str(err):
        return f"cannot connect to {where}: {_why(err)}"
    # zenoh says the same for "nobody there" and "handshake refused"; a bare TCP connect
    # tells them apart, and a refused handshake is most often a wrong user/password.
    if any(_tcp_listening(ep) for ep in endpoints):
        return (f"cannot open a session with {where}: something listens there but did not "
                f"accept within {timeout:g} s (not a zenoh router, or wrong user/password?)")
    return f"no router at {where} (none answered within {timeout:g} s)"


class Msg(NamedTuple):
    key: str
    payload: bytes
    attachment: bytes | None


class Handle:
    """A declared entity; kept alive by its Bus until `undeclare()` or `Bus.close()`."""

    def __init__(self, bus: Bus, entity: Any, key: str):
        self._bus, self._entity, self.key = bus, entity, key

    def undeclare(self) -> None:
        entity, self._entity = self._entity, None
        if entity is not None:
            self._bus._forget(self)
            try:
                entity.undeclare()
            except zenoh.ZError:
                pass  # its session is already closed: nothing left to undeclare


class Publisher(Handle):
    @property
    def matched(self) -> bool:
        """Whether the router has told us of a subscriber to our key (zenoh's matching
        status): a client's put sent before that reaches nobody."""
        try:
            return bool(self._entity.matching_status.matching)
        except (AttributeError, zenoh.ZError):  # undeclared, or the bus closed
            return False

    def put(self, payload: bytes, attachment: bytes | None = None) -> None:
        try:
            self._entity.put(payload, attachment=attachment)
        except AttributeError:  # _entity is None
            raise BusError(f"publisher on {self.key} is undeclared (or its bus closed)") from None
        except zenoh.ZError as e:
            raise BusError(f"cannot publish on {self.key}: {_why(e)}") from None


class Receiver(Handle):
    """Samples queued for a pulling reader. Bounded: when full the oldest sample is dropped
    (and counted in `dropped`) so that zenoh's thread never waits on a slow reader."""

    _CLOSED = object()

    def __init__(self, bus: Bus, key: str, maxsize: int):
        super().__init__(bus, None, key)
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._maxsize, self.dropped, self.closed = maxsize, 0, False

    def _push(self, msg: Msg) -> None:
        self._q.put(msg)
        if self._q.qsize() > self._maxsize:
            try:
                self._q.get_nowait()
                self.dropped += 1
            except queue.Empty:
                pass

    def undeclare(self) -> None:
        super().undeclare()
        self._q.put(self._CLOSED)  # wakes a reader blocked in recv()

    def recv(self, timeout: float | None = None) -> Msg | None:
        """The next sample, or None after `timeout` seconds or once the bus is closed."""
        if self.closed:
            return None
        try:
            msg = self._q.get(timeout=timeout)
        except queue.Empty:
            return None
        if msg is self._CLOSED:
            self.closed = True
            self._q.put(msg)  # wake any other reader too
            return None
        return msg

    def drain(self) -> list[Msg]:
        """Everything queued now, without waiting."""
        out = []
        while (msg := self.recv(timeout=0)) is not None:
            out.append(msg)
        return out

    def __len__(self) -> int:
        return self._q.qsize()


class Channel(Handle):
    """Samples for one reading thread, kept by zenoh itself: `recv()` blocks in zenoh (the
    GIL released) and its receive thread hands each sample straight to the reader.

    `keep="all"` is a FIFO of `size` samples: when it is full zenoh's receive task waits
    for the reader, which stalls the whole session (keep-alives too, so its lease can run
    out): only for keys no one else can flood. `keep="newest"` is a ring of `size` that
    drops the oldest sample instead and never stalls zenoh.
    recv() cannot time out: to stop a reader, close the bus (recv() then returns None; with
    `drain_after_close`, once it has returned every sample still queued: a recorder that
    must lose none)."""

    def __init__(self, bus: Bus, entity: Any, key: str, drain_after_close: bool = False):
        super().__init__(bus, entity, key)
        self._drain_after_close = drain_after_close
        self._rest = None  # drain_after_close: zenoh's queue, read on after the undeclare

    def undeclare(self) -> None:
        entity = self._entity
        if self._drain_after_close and entity is not None:
            self._rest = entity.handler  # zenoh keeps what it queued readable until empty
        super().undeclare()

    def recv(self) -> Msg | None:
        """The next sample, waiting for it; None once the bus (or this channel) is closed."""
        return self._next(wait=True)

    def try_recv(self) -> Msg | None:
        """The next sample if one is there now, else None."""
        return self._next(wait=False)

    def recv_batch(self, limit: int = 4096) -> list[tuple[str, bytes]]:
        """(key, payload) of the next sample, waiting for it, and of every one queued after
        it, up to `limit`, without waiting; [] once the bus (or this channel) is closed
        (with `drain_after_close`, once all that was queued is taken). Attachments are left
        out: the batch is for a reader that keeps payloads (the supervisor's recorder)."""
        first = self._next(wait=True)
        if first is None:
            return []
        out = [(first.key, first.payload)]
        sub = self._entity
        handler = sub.handler if sub is not None else self._rest
        if handler is None:
            return out
        take, put = handler.try_recv, _PUT
        while len(out) < limit:
            try:
                sample = take()
            except zenoh.ZError:  # closed and empty
                break
            if sample is None:
                break
            if sample.kind == put:  # deletes are skipped
                out.append((str(sample.key_expr), sample.payload.to_bytes()))
        return out

    def _next(self, wait: bool) -> Msg | None:
        while True:
            sub = self._entity
            try:
                handler = sub.handler if sub is not None else self._rest
                if handler is None:
                    return None
                sample = handler.recv() if wait else handler.try_recv()
            except (zenoh.ZError, AttributeError):  # closed, and (drain_after_close) empty
                return None
            if sample is None:
                return None
            if sample.kind == _PUT:  # deletes are skipped
                att = sample.attachment
                return Msg(str(sample.key_expr), sample.payload.to_bytes(),
                           None if att is None else att.to_bytes())


_open_buses: weakref.WeakSet[Bus] = weakref.WeakSet()


def _close_open_buses() -> None:
    for bus in list(_open_buses):
        bus.close()


# Each callback declaration owns a non-daemon thread, and interpreter shutdown joins those
# before `atexit` runs: a Bus left open would hang the process forever. This hook runs before
# that join. It is a safety net only; close buses explicitly.
if hasattr(threading, "_register_atexit"):
    threading._register_atexit(_close_open_buses)


# sessions this process has opened: zenoh's runtime threads start with the first, and a
# process forked after it has none of them (swarm/cli/forking.py forks only before)
sessions_opened = 0


class Bus:
    """One zenoh session and everything declared on it. Use as a context manager."""

    def __init__(self, connect: str | Iterable[str] = (DEFAULT_ENDPOINT,), mode: str = "client",
                 lease_ms: int = 1000, user: str | None = None, password: str | None = None,
                 connect_timeout: float = 2.0, extra: dict[str, Any] | None = None,
                 timestamping: bool = False):
        """`timestamping` stamps every sample sent (needed by publishers with `cache`).
        Without `user`, the credentials file named by $SWARM_CREDENTIALS (one line
        user:password, as `swarm up --secure` writes them) logs the session in."""
        self.endpoints = _endpoints(connect)
        if user is None and password is None and os.environ.get(CRED_ENV):
            user, password = _credentials(os.environ[CRED_ENV])
        if timestamping:
            extra = {"timestamping/enabled": True, **(extra or {})}
        config = make_config(mode, connect=self.endpoints, lease_ms=lease_ms, user=user,
                             password=password, extra=extra,
                             connect_timeout_ms=int(connect_timeout * 1000))
        global sessions_opened
        sessions_opened += 1
        try:
            self._session = zenoh.open(config)
        except zenoh.ZError as e:
            raise BusError(_connect_error(self.endpoints, e, connect_timeout)) from None
        self._lock = threading.RLock()  # _keep may undeclare, which re-enters
        self._handles: set[Handle] = set()
        self._closed = False
        self.callback_errors = 0
        self._last_logged: dict[str, float] = {}
        _open_buses.add(self)

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> None:
        """Undeclare everything and close the session; safe to call twice or from a callback."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            handles, self._handles = list(self._handles), set()
        for h in handles:
            h.undeclare()
        try:
            self._session.close()
        except zenoh.ZError as e:
            log.debug("closing zenoh session: %s", _why(e))
        _open_buses.discard(self)

    # -- bookkeeping ------------------------------------------------------------------------

    def _keep(self, handle: Handle) -> Handle:
        with self._lock:
            if self._closed:
                handle.undeclare()
                raise BusError("bus is closed")
            self._handles.add(handle)
        return handle

    def _forget(self, handle: Handle) -> None:
        with self._lock:
            self._handles.discard(handle)

    def _declare(self, what: str, key: str, fn: Callable[[], Any]) -> Any:
        if self._closed:
            raise BusError("bus is closed")
        try:
            return fn()
        except zenoh.ZError as e:
            raise BusError(f"cannot declare {what} on {key!r}: {_why(e)}") from None

    def _callback_failed(self, key: str, err: BaseException) -> None:
        # Counted always, logged at most once a second per key: a callback failing on every
        # sample at 50 Hz must not flood the log.
        with self._lock:
            if self._closed and isinstance(err, BusError):
                return  # a sample that came as the bus closed, whose handling publishes
            self.callback_errors += 1
            now = time.monotonic()
            if now - self._last_logged.get(key, -1e9) < 1.0:
                return
            self._last_logged[key] = now
        log.error("callback for %s raised %s: %s (%d callback errors so far)",
                  key, type(err).__name__, err, self.callback_errors, exc_info=err)

    # -- publish / subscribe ----------------------------------------------------------------

    def publisher(self, key: str, block: bool = False, express: bool = False,
                  priority: str | None = None, cache: int = 0) -> Publisher:
        """A declared publisher. `block=True` waits for room instead of dropping under load:
        use it for traffic that a lockstep tick waits for. `express` sends each sample at
        once rather than batched with what follows (see the module's note on cost).
        `priority` is one of _PRIORITIES. With `cache` > 0 the last `cache` samples are kept
        for subscribers that declare later with `history` (zenoh's advanced publisher; the
        session needs `timestamping=True`)."""
        opts: dict[str, Any] = {"express": express,
                                "congestion_control": _BLOCK if block else _DROP}
        if priority is not None:
            if priority not in _PRIORITIES:
                raise BusError(f"priority must be one of {', '.join(_PRIORITIES)}")
            opts["priority"] = zenoh.Priority[priority.upper()]
        if cache > 0:
            pub = self._declare("a caching publisher", key, lambda: zext.declare_advanced_publisher(
                self._session, key, cache=zext.CacheConfig(max_samples=cache), **opts))
        else:
            pub = self._declare("a publisher", key,
                                lambda: self._session.declare_publisher(key, **opts))
        return self._keep(Publisher(self, pub, key))

    def put(self, key: str, payload: bytes, block: bool = False,
            attachment: bytes | None = None) -> None:
        if self._closed:
            raise BusError("bus is closed")
        try:
            self._session.put(key, payload, congestion_control=_BLOCK if block else _DROP,
                              attachment=attachment)
        except zenoh.ZError as e:
            raise BusError(f"cannot publish on {key!r}: {_why(e)}") from None

    def subscribe(self, key_expr: str,
                  callback: Callable[[str, bytes, bytes | None], Any],
                  history: int = 0) -> Handle:
        """Call `callback(key, payload, attachment)` on zenoh's thread for each sample.

        Exceptions are counted in `callback_errors` and logged, never propagated; later
        samples still arrive. DELETE samples are ignored (the swarm never deletes). With
        `history` > 0 the last `history` samples cached by publishers declared with `cache`
        arrive first (shortly after: they are fetched by a query), possibly also live.

        (zenoh's `Callback(indirect=False)`, which would run the callback on zenoh's own
        receive thread, is not cheaper: that thread has no Python thread state, so every
        call creates and destroys one, with an mmap and munmap each time.)"""
        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != _PUT:
                return
            key = str(sample.key_expr)
            att = sample.attachment
            try:
                callback(key, sample.payload.to_bytes(), None if att is None else att.to_bytes())
            except Exception as e:
                self._callback_failed(key, e)

        if history > 0:
            sub = self._declare("a subscriber", key_expr, lambda: zext.declare_advanced_subscriber(
                self._session, key_expr, on_sample,
                history=zext.HistoryConfig(max_samples=history)))
        else:
            sub = self._declare("a subscriber", key_expr,
                                lambda: self._session.declare_subscriber(key_expr, on_sample))
        return self._keep(Handle(self, sub, key_expr))

    def channel(self, key_expr: str, keep: str = "all", size: int = 4096,
                history: int = 0, drain_after_close: bool = False) -> Channel:
        """Samples on `key_expr` for one reading thread: `recv()` (blocking) and
        `try_recv()`; see Channel. `keep` is "all" (FIFO) or "newest" (ring). Unlike a
        callback subscriber this wakes no thread per sample: a reader that drains it when it
        needs to pays nothing until then. `history` as for `subscribe`. With
        `drain_after_close` the samples queued when it is undeclared (or the bus closed) are
        still read, then None."""
        if keep not in ("all", "newest"):
            raise BusError(f"keep must be all or newest, not {keep!r}")
        handler = zenoh.handlers.FifoChannel(size) if keep == "all" else \
            zenoh.handlers.RingChannel(size)
        if history > 0:
            sub = self._declare("a subscriber", key_expr, lambda: zext.declare_advanced_subscriber(
                self._session, key_expr, handler,
                history=zext.HistoryConfig(max_samples=history)))
        else:
            sub = self._declare("a subscriber", key_expr,
                                lambda: self._session.declare_subscriber(key_expr, handler))
        return self._keep(Channel(self, sub, key_expr, drain_after_close))

    def subscribe_queue(self, key_expr: str, maxsize: int = 4096) -> Receiver:
        """Samples for a pulling reader: `recv(timeout) -> Msg | None`, `drain()`.

        A Python queue fed from a zenoh callback, not zenoh's FIFO channel: the FIFO handler
        is ~25 us faster per message here, but its recv() cannot time out and a full FIFO
        stalls zenoh's receive thread, hence every other subscriber of the session."""
        rx = Receiver(self, key_expr, maxsize)
        handle = self.subscribe(key_expr, lambda k, p, a: rx._push(Msg(k, p, a)))
        # the receiver owns the subscriber: undeclaring either undeclares both
        self._forget(handle)
        rx._entity = handle._entity
        return self._keep(rx)

    # -- liveliness -------------------------------------------------------------------------

    def token(self, key: str) -> Handle:
        """Declare a liveliness token: watchers see `key` alive until undeclare/close, or
        until this process dies or freezes (after its lease)."""
        tok = self._declare("a liveliness token", key,
                            lambda: self._session.liveliness().declare_token(key))
        return self._keep(Handle(self, tok, key))

    def watch_liveliness(self, key_expr: str, on_change: Callable[[str, bool], Any],
                         history: bool = True) -> Handle:
        """`on_change(key, alive)` for each token appearing or vanishing under `key_expr`;
        with `history` the tokens already present are reported first. It can miss a return
        after a partition heals: re-check with `alive_now` now and then."""
        def on_sample(sample: zenoh.Sample) -> None:
            key = str(sample.key_expr)
            try:
                on_change(key, sample.kind == _PUT)
            except Exception as e:
                self._callback_failed(key, e)

        sub = self._declare("a liveliness subscriber", key_expr,
                            lambda: self._session.liveliness().declare_subscriber(
                                key_expr, on_sample, history=history))
        return self._keep(Handle(self, sub, key_expr))

    def alive_now(self, key_expr: str, timeout: float = 1.0) -> set[str]:
        """The keys of the liveliness tokens present now under `key_expr`."""
        replies = self._declare("a liveliness query", key_expr,
                                lambda: self._session.liveliness().get(key_expr,
                                                                       timeout=timeout))
        return {str(r.ok.key_expr) for r in replies if r.ok is not None}

    # -- queries ----------------------------------------------------------------------------

    def queryable(self, key: str, handler: Callable[[bytes], bytes]) -> Handle:
        """Answer queries on `key` with `handler(payload)`. If it raises, the querier gets
        an error reply carrying "ExceptionType: message" (`query` raises QueryError)."""
        def on_query(q: zenoh.Query) -> None:
            with q:  # a query not dropped leaves its querier waiting for the timeout
                reply_key = key if "*" not in key else str(q.key_expr)
                try:
                    result = handler(b"" if q.payload is None else q.payload.to_bytes())
                    if not isinstance(result, bytes | bytearray | memoryview):
                        raise TypeError(f"handler returned {type(result).__name__}, not bytes")
                    ok, body = True, bytes(result)
                except Exception as e:
                    self._callback_failed(key, e)
                    ok, body = False, f"{type(e).__name__}: {e}"
                try:
                    if ok:
                        q.reply(reply_key, body)
                    else:
                        q.reply_err(body)
                except zenoh.ZError as e:  # e.g. the session closed while the handler ran
                    log.warning("cannot reply to a query on %s: %s", key, _why(e))

        qbl = self._declare("a queryable", key,
                            lambda: self._session.declare_queryable(key, on_query))
        return self._keep(Handle(self, qbl, key))

    def query(self, key: str, payload: bytes = b"", timeout: float = 2.0) -> list[bytes]:
        """Ask every queryable on `key`; their answers. BusError when none answers within
        `timeout` s, QueryError when one answers with an error."""
        replies = self._declare("a query", key, lambda: self._session.get(
            key, payload=payload or None, timeout=timeout))
        out, errors = [], []
        for r in replies:
            if r.ok is not None:
                out.append(r.ok.payload.to_bytes())
            else:
                errors.append(r.err.payload.to_bytes().decode(errors="replace"))
        # A queryable that is there but too slow yields zenoh's own error reply "Timeout";
        # ours always read "ExceptionType: message".
        errors = [e for e in errors if e != "Timeout"]
        if errors:
            raise QueryError(f"query {key} failed: {'; '.join(errors)}")
        if not out:
            raise BusError(f"no reply to query {key} within {timeout:g} s "
                           "(is the process that answers it running?)")
        return out


# -- router -----------------------------------------------------------------------------------

def _listen_error(endpoints: list[str], err: Exception) -> str:
    text = str(err)
    named = [ep for ep in endpoints if ep in text]
    where = ", ".join(named or endpoints)
    if "Address already in use" in text:
        return f"cannot listen on {where}: address in use"
    if "Cannot assign requested address" in text:
        return f"cannot listen on {where}: no such address on this host"
    return f"cannot listen on {where}: {_why(err)}"


def run_router(listen: str | Iterable[str], lease_ms: int = 1000,
               stop: threading.Event | None = None,
               ready: Callable[[list[str]], Any] | None = None,
               extra: dict[str, Any] | None = None,
               watch: tuple[str, Callable[[str, bool], Any]] | None = None,
               connect: Iterable[str] = ()) -> None:
    """Be a zenoh router on `listen` until `stop` is set or SIGTERM/SIGINT arrives.

    `ready(endpoints)` is called once the listeners are bound. BusError names the endpoint
    if one cannot be bound (zenoh-python 1.10 does fail the open on a port in use).
    `watch = (key_expr, on_change)` reports the liveliness tokens under key_expr appearing
    and vanishing, seen from the router itself (who has joined, who has left).
    `connect`: other routers to join (a mesh); zenoh keeps retrying one that is not up."""
    endpoints = _endpoints(listen)
    if not endpoints:
        raise BusError("a router needs at least one endpoint to listen on")
    config = make_config("router", listen=endpoints, connect=connect, lease_ms=lease_ms,
                         extra=extra)
    global sessions_opened
    sessions_opened += 1
    try:
        session = zenoh.open(config)
    except zenoh.ZError as e:
        raise BusError(_listen_error(endpoints, e)) from None
    stop = stop or threading.Event()
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = stop_signals.on_stop(stop.set)
    try:
        if watch is not None:
            expr, on_change = watch

            def on_sample(sample: zenoh.Sample) -> None:
                try:
                    on_change(str(sample.key_expr), sample.kind == _PUT)
                except Exception:  # noqa: BLE001 - a printing callback never stops a router
                    log.exception("router: liveliness callback failed")

            session.liveliness().declare_subscriber(expr, on_sample, history=True)
        if ready is not None:
            ready(endpoints)
        while not stop.wait(0.5):  # a timed wait lets signal handlers run promptly
            pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        session.close()


def wait_for_router(endpoint: str, timeout: float, user: str | None = None,
                    password: str | None = None) -> None:
    """Return once a client can open a session on `endpoint`; BusError after `timeout` s."""
    try:
        Bus(endpoint, connect_timeout=timeout, user=user, password=password).close()
    except BusError:
        raise BusError(f"no router at {endpoint} after {timeout:g} s") from None


def main_router(argv: list[str] | None = None) -> int:
    """`python -m swarm.bus --listen tcp/127.0.0.1:7447`: a router process."""
    parser = argparse.ArgumentParser(prog="python -m swarm.bus",
                                     description="Run a zenoh router for the swarm.")
    parser.add_argument("--listen", action="append", metavar="ENDPOINT",
                        help=f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT})")
    parser.add_argument("--lease-ms", type=int, default=1000,
                        help="lease announced to clients (default 1000)")
    parser.add_argument("--auth-file", metavar="FILE",
                        help="usrpwd dictionary file (user:password per line)")
    parser.add_argument("--realtime", action="store_true",
                        help="queue settings for a realtime run (longer wait before a drop)")
    parser.add_argument("--acl", metavar="FILE",
                        help='access-control list, JSON {"access_control": {...}} '
                             "(as swarm/secure.py writes it)")
    args = parser.parse_args(argv)
    extra: dict[str, Any] = session_extra("realtime" if args.realtime else "lockstep")
    if args.auth_file:
        extra["transport/auth/usrpwd/dictionary_file"] = args.auth_file
    if args.acl:
        try:
            extra.update(acl_items(args.acl))
        except (OSError, ValueError, KeyError, TypeError) as e:
            print(f"swarm.bus: --acl {args.acl}: not an access-control file ({e})",
                  file=sys.stderr)
            return 2
    endpoints = args.listen or [DEFAULT_ENDPOINT]

    def ready(eps: list[str]) -> None:
        print(f"router listening on {' '.join(eps)}", flush=True)

    try:
        run_router(endpoints, lease_ms=args.lease_ms, ready=ready, extra=extra or None)
    except BusError as e:
        print(f"swarm.bus: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main_router(sys.argv[1:]))
