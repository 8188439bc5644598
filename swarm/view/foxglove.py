"""`swarm foxglove [FILE.mcap]`: a running swarm, or a recording, live in the Foxglove app.

A Foxglove WebSocket server (the foxglove-sdk package's, in this process) serves the
channels a recording has (swarm/view/foxglove_feed.py): `/viz/scene` (foxglove.SceneUpdate),
`/viz/metrics`, and the swarm's own keys as JSON with their JSON Schemas. Live, the samples
come from Zenoh: callbacks only queue them, one thread feeds them through in order. From a
file (swarm/recording.py), a thread plays them at the pace of their simulated time times
`--rate`. Either way messages go out stamped with the wall clock when they are sent, so that
Foxglove sees one live stream, also across `--loop`. A channel nobody is subscribed to costs
no encoding.
"""

from __future__ import annotations

import json
import logging
import math
import queue
import sys
import threading
import time
from collections import deque
from pathlib import Path

from swarm import messages as m
from swarm import stop_signals
from swarm.errors import InputError
from swarm.topics import DEFAULT_ENDPOINT, Topics
from swarm.view import foxglove_feed as ff

log = logging.getLogger("swarm.foxglove")
RETRY = 2.0  # s between two attempts to reach the router
QUEUE = 20_000  # samples waiting for the feeding thread; more and the oldest are dropped
AGAIN = 1.0  # s: how often the last scene is sent again once a recording has ended
# Published when they change, which may be long before a client comes: the last one goes out
# again when a client subscribes (to every subscriber: a repeated S or arena is harmless).
LATCHED = ("/formation", "world/info")


class Server:
    """The WebSocket server and its channels, created as their topics first appear."""

    def __init__(self, host: str, port: int):
        import foxglove  # here: `swarm --help` and the other commands do not load the SDK

        self._fg = foxglove
        self.ctx = foxglove.Context()
        self.lock = threading.Lock()
        self.subs: dict[int, set[int]] = {}  # client id -> channel ids it subscribes to
        self.channels: dict[str, object] = {}
        self.latched: dict[str, bytes] = {}  # topic -> its last message
        self.sent = 0
        self.host = host
        try:
            self.ws = foxglove.start_server(name="swarm", host=host, port=port, context=self.ctx,
                                            server_listener=self)
        except RuntimeError as e:
            if "in use" in str(e).lower():
                raise InputError(f"--port: {port} on {host} is in use (another swarm foxglove? "
                                 "use --port)") from None
            raise InputError(f"--host: cannot serve on {host}:{port} ({e})") from None
        self.port = self.ws.port

    # the SDK's ServerListener, called on its threads
    def on_subscribe(self, client, channel) -> None:
        with self.lock:
            self.subs.setdefault(client.id, set()).add(channel.id)
        last = self.latched.get(channel.topic)
        if last is not None:  # the SDK has the subscription by now: this reaches the client
            self.channels[channel.topic].log(last, log_time=time.time_ns())

    def on_unsubscribe(self, client, channel) -> None:  # also when a client goes
        with self.lock:
            chans = self.subs.get(client.id, set())
            chans.discard(channel.id)
            if not chans:
                self.subs.pop(client.id, None)

    @property
    def clients(self) -> int:
        """Clients subscribed to something (the SDK tells of subscriptions, not connections;
        the Foxglove app subscribes as soon as a panel shows a topic)."""
        with self.lock:
            return len(self.subs)

    def channel(self, topic: str):
        ch = self.channels.get(topic)
        if ch is None:
            name, sch = ff.schema(topic)
            ch = self._fg.Channel(topic, message_encoding="json", context=self.ctx,
                                  schema=self._fg.Schema(name=name, encoding="jsonschema",
                                                         data=json.dumps(sch).encode()))
            self.channels[topic] = ch
        return ch

    def wanted(self, topic: str) -> bool:
        # Only the busy per-tick families of --everything are skipped while nobody listens:
        # the SDK's has_sinks() was once seen False for a subscribed truth channel under load
        # (a client got scenes but no truth for 8 s), and the default channels are cheap
        if not topic.endswith(ff.BUSY_FAMILIES):
            self.channel(topic)
            return True
        return self.channel(topic).has_sinks()

    def send(self, messages: list[tuple[str, bytes]], log_ns: int) -> None:
        for topic, data in messages:
            if topic.endswith(LATCHED):
                self.latched[topic] = data
            self.channel(topic).log(data, log_time=log_ns)
            self.sent += 1

    def stop(self) -> None:
        self.ws.stop()


class Rate:
    """Scenes sent per second over the last few seconds, for the status line."""

    def __init__(self, window: float = 5.0):
        self.window, self.times = window, deque()  # appended by one thread, read by another

    def tick(self, now: float) -> None:
        self.times.append(now)

    def per_s(self, now: float) -> float:
        while self.times and self.times[0] <= now - self.window:
            self.times.popleft()
        return len(self.times) / self.window


class Source:
    """What both sources share: the feed, the server, the counters of the status line."""

    def __init__(self, server: Server, everything: bool):
        self.server, self.feed = server, ff.Feed(everything)
        self.stopping = threading.Event()
        self.scenes = Rate()
        self.note: str | None = None
        self.thread: threading.Thread | None = None

    def emit(self, key: str, payload: bytes, now_ns: int | None = None) -> None:
        now_ns = time.time_ns() if now_ns is None else now_ns
        out = self.feed.feed(key, payload, now_ns, self.server.wanted)
        if any(topic == ff.viz.SCENE for topic, _ in out):
            self.scenes.tick(time.monotonic())
        self.server.send(out, now_ns)

    def start(self) -> None:
        self.thread = threading.Thread(target=self.run, daemon=True, name=f"foxglove-{self.mode}")
        self.thread.start()

    def stop(self) -> None:
        self.stopping.set()
        if self.thread is not None:
            self.thread.join(timeout=RETRY + 3.0)

    def status(self) -> str:
        tr = self.feed.last_truth
        now = time.monotonic()
        where = f"tick {tr.tick} t {tr.t:.1f} s" if tr is not None else "no tick yet"
        bad = f" | {self.feed.bad} bad samples dropped" if self.feed.bad else ""
        note = f" | {self.note}" if self.note else ""
        return (f"ws://{_url_host(self.server.host)}:{self.server.port} | {self.server.clients} "
                f"client(s) | {where} | {self.scenes.per_s(now):.1f} scenes/s{bad}{note}")


class Live(Source):
    mode = "live"

    def __init__(self, server: Server, connect: str, prefix: str, everything: bool):
        super().__init__(server, everything)
        self.endpoint, self.t = connect, Topics(prefix)
        # the channels every run has, made before any client connects, so that a client
        # finds them in its first advertisement: made as their first sample came, a truth
        # channel was once subscribed to and delivered nothing for 8 s (the SDK, under load)
        t = self.t
        for topic in (ff.viz.SCENE, ff.viz.METRICS, t.truth, t.world_info, t.formation, t.event):
            server.channel(topic)
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.dropped = 0
        self.note = f"connecting to {connect}..."

    def on_sample(self, key, payload, attachment) -> None:  # zenoh's thread: keep it short
        self.q.put((key, payload, time.time_ns()))
        if self.q.qsize() > QUEUE:  # the feeding thread cannot keep up: drop the oldest
            try:
                self.q.get_nowait()
                self.dropped += 1
            except queue.Empty:
                pass

    def _connect(self):
        from swarm.bus import Bus, BusError

        while not self.stopping.is_set():
            try:
                bus = Bus(self.endpoint, connect_timeout=RETRY)
            except BusError as e:
                self.note = f"{e}; retrying"
                self.stopping.wait(RETRY)
                continue
            t, p = self.t, self.t.prefix
            keys = ([t.everything] if self.feed.everything else
                    [t.truth, t.world_info, t.formation, t.event, f"{p}/robot/*/state",
                     f"{p}/robot/*/control"])
            for k in keys:
                bus.subscribe(k, self.on_sample)
            self.note = None
            self.ask_formation(bus)
            return bus
        return None

    def ask_formation(self, bus) -> None:
        """S is published when it changes: one that started before us is asked for."""
        from swarm.bus import BusError

        try:
            for reply in bus.query(self.t.query_formation, timeout=1.0):
                if reply:
                    self.q.put((self.t.formation, reply, time.time_ns()))
        except BusError:
            pass  # no supervisor yet: S comes with its first publication

    def run(self) -> None:
        bus = self._connect()
        if bus is None:
            return
        try:
            while not self.stopping.is_set():
                try:
                    key, payload, ns = self.q.get(timeout=0.2)
                except queue.Empty:
                    continue
                self.emit(key, payload, ns)
        finally:
            bus.close()

    def status(self) -> str:
        lost = f" | {self.dropped} samples dropped (too slow)" if self.dropped else ""
        return f"{super().status()}{lost}"


class Replay(Source):
    mode = "replay"

    def __init__(self, server: Server, path, rate: float, loop: bool, everything: bool):
        super().__init__(server, everything)
        self.path, self.rate, self.loop = path, rate, loop
        self.passes = 0
        self.ended = False

    def run(self) -> None:
        from swarm.recording import VIZ_KEYS, ReadEnd, samples

        while not self.stopping.is_set():
            self.feed.restart()
            end = ReadEnd()
            t0_wall = t0_sim = None
            for s in samples(self.path, exclude=[VIZ_KEYS], end=end):
                if self.stopping.is_set():
                    return
                if s.key.endswith("world/truth"):
                    t_sim = _sim_time(s.data)
                    if t_sim is not None:
                        if t0_sim is None:
                            t0_wall, t0_sim = time.monotonic(), t_sim
                        due = t0_wall + (t_sim - t0_sim) / self.rate
                        delay = due - time.monotonic()
                        if delay > 0:
                            self.stopping.wait(delay)
                        elif delay < -1.0:  # far behind (a busy machine): no burst to catch up
                            t0_wall -= delay
                if ff.served(s.key, self.feed.everything):
                    self.emit(s.key, s.data)
            self.passes += 1
            if end.error:
                self.note = f"the file ends early ({end.error})"
            if self.feed.last_truth is None:
                self.note = "no truth samples in the recording: nothing to draw"
                break
            if not self.loop:
                break
        self.ended = True
        while not self.stopping.wait(AGAIN):  # so that a client that comes now sees the end
            scene = self.feed.scene_again(time.time_ns())
            if scene is not None:
                self.server.send([(ff.viz.SCENE, scene)], time.time_ns())

    def status(self) -> str:
        where = " | played to its end" if self.ended else ""
        loops = f" | pass {self.passes + 1}" if self.loop else ""
        return f"{super().status()}{loops}{where}"


def _sim_time(payload: bytes) -> float | None:
    try:
        t = m.unpack(payload)["t"]
    except (m.DecodeError, KeyError, TypeError):
        return None
    return float(t) if isinstance(t, int | float) and math.isfinite(t) else None


def _url_host(host: str) -> str:
    return f"[{host}]" if ":" in host else host


def main(args) -> int:
    if args.layout:
        from swarm.view import foxglove_layout

        text = foxglove_layout.dumps(args.robots, args.teams, args.prefix)
        try:
            Path(args.layout).write_text(text)
        except OSError as e:
            raise InputError(f"--layout: cannot write {args.layout}: {e.strerror}") from None
        print(f"wrote {args.layout}: in Foxglove, Layouts > Import from file")
        return 0
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: between 0 and 65535, got {args.port}")
    if not (math.isfinite(args.rate) and 0.01 <= args.rate <= 100):
        raise InputError(f"--rate: a speed factor between 0.01 and 100, got {args.rate}")
    if args.file:
        from swarm.recording import check_file

        if args.connect is not None:
            raise InputError("--connect: a recording plays from its file, not from a swarm; "
                             "give FILE.mcap or --connect, not both")
        path = check_file(args.file)
    elif args.loop or args.rate != 1.0:
        raise InputError(f"--{'loop' if args.loop else 'rate'}: only when playing a recording "
                         "(FILE.mcap)")
    server = Server(args.host, args.port)
    if args.file:
        source: Source = Replay(server, path, args.rate, args.loop, args.everything)
        what = f"recording {args.file} (x{args.rate:g}{', looped' if args.loop else ''})"
    else:
        connect = args.connect or DEFAULT_ENDPOINT
        source = Live(server, connect, args.prefix, args.everything)
        what = f"live swarm at {connect} (prefix {args.prefix})"
    print(f"foxglove at ws://{_url_host(args.host)}:{server.port} serving the {what}; in "
          "Foxglove: Open connection > Foxglove WebSocket", flush=True)
    stopping = threading.Event()

    stop_signals.on_stop(stopping.set)
    # eager, so that a client sees the scene advertised before the first sample comes
    for topic in (ff.viz.SCENE, ff.viz.METRICS):
        server.channel(topic)
    source.start()
    tty = sys.stderr.isatty()
    last, width = time.monotonic(), 0
    try:
        while not stopping.wait(0.5):
            now = time.monotonic()
            if not args.quiet and (tty or now - last >= 5.0):
                line = source.status()
                print(("\r" + line.ljust(width)) if tty else line, end="" if tty else "\n",
                      file=sys.stderr, flush=True)
                last, width = now, len(line)
    finally:
        source.stop()
        server.stop()
        if not args.quiet:
            line = source.status()
            print(("\r" + line.ljust(width)) if tty else line, file=sys.stderr, flush=True)
    return 0
