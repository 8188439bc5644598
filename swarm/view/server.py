"""`swarm view [FILE.mcap]`: the swarm in a browser, live or from a recording.

A stdlib ThreadingHTTPServer serves one page from the package (swarm/view/web: plain JS and
canvas, nothing fetched from elsewhere) and pushes Server-Sent Events on /events: a `hello`
snapshot on connect, then `world`, `formation`, `log`, `snapshot` as they change and the
throttled `frame` and `status` (model.py says what is in them). A browser that reads
slowly gets the newest frame, never a backlog. POST /api/control carries a button to the
supervisor's control queryable (kill, stop, resume, formation) as the CLI does; POST
/api/play drives the recording player. Requests whose Host or Origin is not this server are
refused, so that no other web page can command the swarm through the browser.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import sys
import threading
import webbrowser
from collections import deque
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources

from swarm import stop_signals
from swarm.errors import InputError
from swarm.view.model import constants

log = logging.getLogger("swarm.view")
STATIC = {"/": ("index.html", "text/html; charset=utf-8"),
          "/index.html": ("index.html", "text/html; charset=utf-8"),
          "/app.js": ("app.js", "text/javascript; charset=utf-8"),
          "/style.css": ("style.css", "text/css; charset=utf-8")}
PING = 2.0  # s: an SSE comment when nothing else was sent, so a dead browser is noticed
MAX_BODY = 4096


def _dumps(kind: str, data) -> bytes:
    return f"event: {kind}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


class Client:
    """One browser's outbox: `frame` and `status` keep only the newest, the rest queue."""

    def __init__(self):
        self.cond = threading.Condition()
        self.queue: deque[bytes] = deque(maxlen=1000)
        self.latest: dict[str, bytes] = {}

    def put(self, kind: str, blob: bytes, latest: bool) -> None:
        with self.cond:
            if latest:
                self.latest[kind] = blob
            else:
                self.queue.append(blob)
            self.cond.notify()

    def take(self, timeout: float) -> bytes:
        with self.cond:
            if not self.queue and not self.latest:
                self.cond.wait(timeout)
            out = b"".join(self.queue) + b"".join(self.latest.values())
            self.queue.clear()
            self.latest.clear()
            return out


class Hub:
    """Every connected browser; a message is encoded once for all of them."""

    def __init__(self):
        self.lock = threading.Lock()
        self.clients: set[Client] = set()

    def publish(self, kind: str, data, latest: bool = False) -> None:
        blob = _dumps(kind, data)
        with self.lock:
            for c in self.clients:
                c.put(kind, blob, latest)

    def connect(self, hello) -> Client:
        c = Client()
        with self.lock:  # no message can slip between the snapshot and the subscription
            c.put("hello", _dumps("hello", hello()), False)
            self.clients.add(c)
        return c

    def disconnect(self, c: Client) -> None:
        with self.lock:
            self.clients.discard(c)


def make_handler(source, hub: Hub, stopping: threading.Event, static):
    class Handler(BaseHTTPRequestHandler):
        server_version = "swarm-view"

        def log_message(self, fmt, *a):  # quiet: the terminal belongs to the user
            log.debug("%s " + fmt, self.address_string(), *a)

        def _ours(self) -> bool:
            host = self.headers.get("Host", "")
            bound, port = self.server.server_address[:2]
            ok_hosts = {f"{h}:{port}" for h in ("127.0.0.1", "localhost", "[::1]", bound)}
            anywhere = bound in ("0.0.0.0", "::")  # exposed on purpose: any name of this host
            origin = self.headers.get("Origin")
            if (host not in ok_hosts and not anywhere) or (origin is not None
                                                           and origin != f"http://{host}"):
                self._send(403, b"forbidden: not this server's page\n", "text/plain")
                return False
            return True

        def _send(self, code: int, body: bytes, ctype: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, code: int, data) -> None:
            self._send(code, json.dumps(data).encode(), "application/json")

        def do_GET(self):
            if not self._ours():
                return
            path = self.path.split("?", 1)[0]
            if path in STATIC:
                name, ctype = STATIC[path]
                self._send(200, static[name], ctype)
            elif path == "/events":
                self._events()
            elif path == "/favicon.ico":
                self._send(204, b"", "image/x-icon")
            elif path == "/api/hello":
                self._json(200, {**constants(), **source.hello()})
            else:
                self._send(404, b"not found\n", "text/plain")

        def do_POST(self):
            if not self._ours():
                return
            try:
                n = int(self.headers.get("Content-Length") or 0)
            except ValueError:
                n = 0
            if not 0 < n <= MAX_BODY or not self.headers.get("Content-Type", "").startswith(
                    "application/json"):
                return self._json(400, {"ok": False, "error": "a small JSON body is expected"})
            try:
                req = json.loads(self.rfile.read(n))
            except (ValueError, UnicodeDecodeError):
                return self._json(400, {"ok": False, "error": "not JSON"})
            if not isinstance(req, dict):
                return self._json(400, {"ok": False, "error": "a JSON object is expected"})
            path = self.path.split("?", 1)[0]
            if path == "/api/control":
                self._json(*source.control(req))
            elif path == "/api/play" and hasattr(source, "play"):
                self._json(*source.play(req))
            else:
                self._json(404, {"ok": False, "error": "no such command"})

        def _events(self) -> None:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            client = hub.connect(lambda: {**constants(), **source.hello()})
            try:
                self.wfile.write(b"retry: 1000\n\n")
                while not stopping.is_set():
                    self.wfile.write(client.take(PING) or b": ping\n\n")
                    self.wfile.flush()
            except (BrokenPipeError, ConnectionResetError, TimeoutError):
                pass
            finally:
                hub.disconnect(client)

    return Handler


def load_static() -> dict[str, bytes]:
    web = resources.files("swarm.view") / "web"
    return {name: (web / name).read_bytes() for name, _ in set(STATIC.values())}


def _can_open_browser() -> bool:
    # without a display, webbrowser falls back to text browsers that would seize the terminal
    return sys.platform in ("darwin", "win32") or bool(os.environ.get("DISPLAY")
                                                       or os.environ.get("WAYLAND_DISPLAY"))


def main(args) -> int:
    if args.file:
        from swarm.recording import check_file
        from swarm.view.replay import Replay
        source = Replay(check_file(args.file))
        what = f"recording {args.file}"
    else:
        from swarm.view.live import Live
        source = Live(args.connect, args.prefix)
        what = f"live swarm at {args.connect} (prefix {args.prefix})"
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: between 0 and 65535, got {args.port}")
    hub, stopping = Hub(), threading.Event()
    handler = make_handler(source, hub, stopping, load_static())
    server_class = ThreadingHTTPServer
    if ":" in args.host:  # an IPv6 address
        server_class = type("ThreadingHTTPServer6", (ThreadingHTTPServer,),
                            {"address_family": socket.AF_INET6})
    try:
        server = server_class((args.host, args.port), handler)
    except OSError as e:
        if e.errno == errno.EADDRINUSE:
            raise InputError(f"--port: {args.port} on {args.host} is in use "
                             "(another swarm view? use --port)") from None
        raise InputError(f"--host: cannot listen on {args.host}:{args.port} ({e.strerror})") from None
    server.daemon_threads = True
    host, port = server.server_address[:2]
    url = f"http://{host if ':' not in host else f'[{host}]'}:{port}/"
    print(f"view at {url} showing the {what}", flush=True)

    stop_signals.on_stop(stopping.set)
    source.start(hub)
    threading.Thread(target=server.serve_forever, args=(0.2,), daemon=True, name="view-http").start()
    if not args.no_browser and _can_open_browser():
        threading.Thread(target=webbrowser.open, args=(url,), daemon=True).start()
    try:
        while not stopping.wait(0.5):
            pass
    finally:
        source.stop()
        server.shutdown()
        server.server_close()
    return 0
