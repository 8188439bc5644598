"""`swarm view` on a running swarm: subscribe on Zenoh, push throttled frames to the hub.

Zenoh callbacks only store the latest raw payload per key (a dict assignment), so 100 robots
at 50 Hz cost little; a frame thread decodes what is newest FPS times a second. The
supervisor's status query (1 Hz) says which robots are alive; its control queryable carries
out the page's buttons, exactly as `swarm kill|stop|resume|formation set` do. Without a
router the view keeps retrying, and says so on the page.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections import deque

from swarm import messages as m
from swarm.bus import Bus, BusError
from swarm.decoding import Decoder
from swarm.formation_intake import FormationIntake
from swarm.tick_course import TickCourse
from swarm.topics import Topics
from swarm.view import model as vm

log = logging.getLogger("swarm.view")
OPS = ("kill", "stop", "resume", "formation")
RETRY = 2.0  # s between two attempts to reach the router
POLL = 1.0  # s between two status queries to the supervisor


class Live:
    mode = "live"

    def __init__(self, connect: str, prefix: str = "swarm"):
        self.endpoint, self.t = connect, Topics(prefix)
        self.lock = threading.RLock()
        self.stopping = threading.Event()
        self.bus: Bus | None = None
        self.hub = None
        self.note: str | None = f"connecting to {connect}..."
        # written by zenoh callbacks (latest raw payload), read by the frame thread
        self.truth_raw: bytes | None = None
        self.truth_at: float | None = None
        self.ticks: deque[tuple[float, int]] = deque(maxlen=120)
        # the world's course of ticks: a new run's first tick is confirmed by its next
        self.course = TickCourse(lockstep=True)
        self.ir_raw: dict[int, bytes] = {}
        self.state_raw: dict[int, bytes] = {}
        # decoded, under self.lock
        self.info: m.WorldInfo | None = None
        self.formation: m.FormationMsg | None = None
        self.teams: list = []
        # the S shown is the one robots follow (the same rule; any robot ids: the view does
        # not know the scenario, and the world's info is no more to be trusted than S)
        self.intake = FormationIntake(Decoder("view", log_every=math.inf))
        self.alive: dict[int, bool] = {}
        self.halted: set[int] = set()
        self.modes: dict[int, tuple[str, int]] = {}
        self.log = vm.Log()
        self.trails, self.errors = vm.Trails(), vm.ErrorHistory()
        self.last: m.Truth | None = None
        self.status_ids: frozenset[int] = frozenset()  # robots of the truth the last status had
        self.frame: dict | None = None  # the last one, so that a new browser shows something
        self.supervisor: dict | None = None
        self.misses = 0  # status queries unanswered in a row
        self.bad = 0

    # --- the hub's side ------------------------------------------------------------------------
    def hello(self) -> dict:
        with self.lock:
            return {"mode": self.mode, "source": self.endpoint, "world": vm.world_msg(self.info),
                    "formation": vm.formation_msg(self.formation), "trails": self.trails.snapshot(),
                    "errors": self.errors.snapshot(), "log": list(self.log.lines),
                    "frame": self.frame}

    def start(self, hub) -> None:
        self.hub = hub
        self.thread = threading.Thread(target=self._run, daemon=True, name="view-live")
        self.thread.start()

    def stop(self) -> None:
        """Stop and close the session (a process with a subscriber open does not exit)."""
        self.stopping.set()
        self.thread.join(timeout=RETRY + 3.0)

    # --- zenoh callbacks: keep them short ------------------------------------------------------
    def on_truth(self, key, payload, attachment) -> None:
        now = time.monotonic()
        try:
            tick = int(m.unpack(payload)["tick"])
        except (m.DecodeError, KeyError, TypeError, ValueError):
            self.bad += 1
            return
        if not self.course.fits(tick):  # junk that decodes: not the world's
            self.bad += 1
            return
        if self.course.last is not None and tick < self.course.last:
            self.ticks.clear()  # a new run on the same router
        self.course.take(tick)
        self.truth_raw, self.truth_at = payload, now
        self.ticks.append((now, tick))

    def on_robot(self, key, payload, attachment) -> None:
        rid = self.t.robot_id_of(key)
        if rid is not None:
            (self.ir_raw if key.endswith("/sensors") else self.state_raw)[rid] = payload

    def on_info(self, key, payload, attachment) -> None:
        info = self._decode(m.WorldInfo, payload)
        if info is None:
            return
        with self.lock:
            same = self.info is not None and vm.world_msg(info) == vm.world_msg(self.info)
            self.info = info
        if not same:
            self.hub.publish("world", vm.world_msg(info))

    def on_formation(self, key, payload, attachment, queried: bool = False) -> None:
        with self.lock:
            before = self.intake.decoder.total_bad
            f = self.intake.offer(key, payload)
            self.bad += self.intake.decoder.total_bad - before
        self._show(f)

    def on_supervisor(self, key, alive) -> None:
        with self.lock:
            f = self.intake.token(key, alive)
        self._show(f)

    def _show(self, f: m.FormationMsg | None) -> None:
        if f is None:
            return
        with self.lock:
            self.formation, self.teams = f, vm.teams_of(f)
            msg = vm.formation_msg(f)
        self.hub.publish("formation", msg)

    def on_event(self, key, payload, attachment) -> None:
        ev = self._decode(m.Event, payload)
        if ev is None:
            return
        with self.lock:
            if ev.robot is not None:
                if ev.kind in ("robot_up", "robot_lost", "kill"):
                    self.alive[ev.robot] = ev.kind == "robot_up"
                elif ev.kind in ("stop", "resume"):
                    (self.halted.add if ev.kind == "stop" else self.halted.discard)(ev.robot)
            line = self.log.feed(ev)
        if line is not None:
            self.hub.publish("log", line)

    def _decode(self, cls, payload):
        try:
            return cls.from_wire(payload)
        except m.DecodeError as e:
            self.bad += 1
            log.debug("view: dropped a bad %s: %s", cls.__name__, e)
            return None

    # --- threads -------------------------------------------------------------------------------
    def _connect(self) -> Bus | None:
        while not self.stopping.is_set():
            try:
                bus = Bus(self.endpoint, connect_timeout=RETRY)
            except BusError as e:
                self.note = f"{e}; retrying"
                self._push_status()
                self.stopping.wait(RETRY)
                continue
            t = self.t
            bus.subscribe(t.truth, self.on_truth)
            bus.subscribe(t.world_info, self.on_info)
            bus.watch_liveliness(t.alive_role("supervisor"), self.on_supervisor)
            bus.subscribe(t.formation, self.on_formation)
            bus.subscribe(t.event, self.on_event)
            bus.subscribe(f"{t.prefix}/robot/*/sensors", self.on_robot)
            bus.subscribe(f"{t.prefix}/robot/*/state", self.on_robot)
            self.note = None
            try:
                for reply in bus.query(t.query_formation, timeout=1.0):
                    if reply:
                        self.on_formation(t.query_formation, reply, None, queried=True)
            except BusError:
                pass  # no supervisor yet: S arrives with its first publication
            return bus
        return None

    def _run(self) -> None:
        self.bus = self._connect()
        if self.bus is None:
            return
        threading.Thread(target=self._poll, daemon=True, name="view-poll").start()
        last_raw, next_status = None, 0.0
        try:
            while not self.stopping.wait(1.0 / vm.FPS):
                raw = self.truth_raw
                shown = None
                if raw is not None and raw is not last_raw:
                    last_raw = raw
                    shown = self._frame(raw)
                # a frame with other robots than the panel's goes out with a status: the
                # panel never lists fewer robots than the arena shows
                if time.monotonic() >= next_status or (shown is not None
                                                       and shown != self.status_ids):
                    next_status = time.monotonic() + vm.STATUS_PERIOD
                    self._push_status()
        finally:
            self.bus.close()

    def _frame(self, raw: bytes) -> frozenset[int] | None:
        """Publish the frame of a truth sample; the ids of its robots (None if undecodable)."""
        tr = self._decode(m.Truth, raw)
        if tr is None:
            return None
        ir = {}
        for rid, p in list(self.ir_raw.items()):
            s = self._decode(m.Sensors, p)
            if s is not None and s.tick >= tr.tick - 25:  # half a second old at most
                ir[rid] = s.ir
        with self.lock:
            self.last = tr
            trail = self.trails.feed(tr)
            f = vm.frame(tr, self.teams, ir, trail)
            self.errors.feed(tr.t, f["e"])
            self.frame = f
        self.hub.publish("frame", f, latest=True)
        return frozenset(tr.robots)

    def _poll(self) -> None:
        """The supervisor's word on who is alive; 'not answering' goes to the page."""
        while not self.stopping.wait(POLL):
            try:
                reply = m.unpack(self.bus.query(self.t.query_control, m.pack({"op": "status"}),
                                                timeout=2.0)[0])
            except (BusError, m.DecodeError, IndexError):
                self.misses += 1
                if self.misses >= 3:  # one slow answer on a loaded machine is no news
                    self.supervisor = None
                continue
            self.misses = 0
            if isinstance(reply, dict) and isinstance(reply.get("robots"), dict):
                with self.lock:
                    self.supervisor = reply
                    for rid, r in reply["robots"].items():
                        if str(rid).isdigit() and isinstance(r, dict) and "alive" in r:
                            self.alive[int(rid)] = bool(r["alive"])

    def _push_status(self) -> None:
        if self.hub is None:
            return
        for rid, p in list(self.state_raw.items()):
            st = self._decode(m.State, p)
            if st is not None:
                self.modes[rid] = (st.mode, st.leader)
        now = time.monotonic()
        with self.lock:
            tr = self.last
            robots = sorted(set(tr.robots if tr else ()) | set(self.info.robots if self.info else ()))
            self.status_ids = frozenset(tr.robots if tr else ())
            rate = None
            if len(self.ticks) > 1 and now - self.ticks[-1][0] < 1.0:
                (w0, k0), (w1, k1) = self.ticks[0], self.ticks[-1]
                rate = (k1 - k0) / (w1 - w0) if w1 > w0 else None
            note = self.note
            if note is None and self.bus is not None and self.supervisor is None:
                note = "the supervisor does not answer (commands will fail)"
            st = vm.status(tr.tick if tr else None, tr.t if tr else None, rate,
                           None if self.truth_at is None else now - self.truth_at, robots,
                           self.modes, self.alive, vm.position_errors(self.teams, tr.robots) if tr else {},
                           self.halted, note, connected=self.bus is not None, bad=self.bad)
        self.hub.publish("status", st, latest=True)

    # --- the page's buttons --------------------------------------------------------------------
    def control(self, req: dict) -> tuple[int, dict]:
        """One supervisor command from the page: (HTTP status, reply for the page)."""
        op = req.get("op")
        if op not in OPS:
            return 400, {"ok": False, "error": f"op: one of {', '.join(OPS)}"}
        if op == "formation":
            spec, team = req.get("spec"), req.get("team", 1)
            if not isinstance(spec, str) or not spec or len(spec) > 64:
                return 400, {"ok": False, "error": "spec: a formation name"}
            if isinstance(team, bool) or not isinstance(team, int):
                return 400, {"ok": False, "error": "team: an integer"}
            query = {"op": op, "spec": spec, "team": team}
        else:
            rid = req.get("id")
            if isinstance(rid, bool) or not isinstance(rid, int):
                return 400, {"ok": False, "error": "id: a robot id"}
            query = {"op": op, "id": rid}
        if self.bus is None:
            return 503, {"ok": False, "error": self.note or "not connected"}
        try:
            reply = m.unpack(self.bus.query(self.t.query_control, m.pack(query), timeout=5.0)[0])
        except (BusError, m.DecodeError, IndexError) as e:
            return 502, {"ok": False, "error": f"{e} (is the supervisor running?)"}
        if not isinstance(reply, dict):
            return 502, {"ok": False, "error": "the supervisor's reply is not a map"}
        out = {k: reply[k] for k in ("ok", "did", "error", "version") if k in reply}
        out.setdefault("ok", True)
        return (200 if out["ok"] else 400), out
