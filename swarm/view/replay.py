"""`swarm view FILE.mcap`: the page plays a recording, with play, pause, seek and speed.

One player for every browser: a thread advances the position by the wall clock times the
speed and pushes the frame of the truth sample there (at most FPS a second); a seek sends a
`snapshot` (trails, strip chart and log as they stand at the new position). Playing can
start while the file still loads (recording.py); the seek bar grows with it.
"""

from __future__ import annotations

import bisect
import math
import threading
import time
from pathlib import Path

from swarm import messages as m
from swarm.view import model as vm
from swarm.view.recording import Recording

SPEEDS = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)


class Replay:
    mode = "replay"

    def __init__(self, path: str | Path):
        self.rec = Recording(Path(path))
        self.lock = threading.RLock()
        self.stopping = threading.Event()
        self.hub = None
        self.playing, self.speed, self.pos = True, 1.0, 0.0
        self.shown = -1  # truth index last framed
        self.trails, self.errors = vm.Trails(), vm.ErrorHistory()
        self.world_sent = self.form_sent = None
        self.logged_to = -math.inf  # sim time up to which events went to the page's log
        self.log = vm.Log()
        # Messages are queued under self.lock and published after it is released: the hub
        # calls hello() (self.lock) under its own lock, so publishing under self.lock could
        # deadlock with a browser connecting.
        self.outbox: list[tuple[str, dict, bool]] = []
        self.frame: dict | None = None  # the last one, for a browser that connects when paused

    # --- the hub's side ------------------------------------------------------------------------
    def hello(self) -> dict:
        with self.lock:
            rec = self.rec
            fi = rec.formation_at(max(self.shown, 0))
            return {"mode": self.mode, "source": rec.path.name, "world": vm.world_msg(rec.info),
                    "formation": vm.formation_msg(rec.forms[fi][1]) if fi >= 0 else None,
                    **self._snapshot(), "replay": self._clock(), "frame": self.frame}

    def start(self, hub) -> None:
        self.hub = hub
        threading.Thread(target=self.rec.load, daemon=True, name="view-load").start()
        threading.Thread(target=self._run, daemon=True, name="view-play").start()

    def stop(self) -> None:
        self.stopping.set()

    def _emit(self, kind: str, data: dict, latest: bool = False) -> None:
        self.outbox.append((kind, data, latest))

    def _flush(self) -> None:
        with self.lock:
            out, self.outbox = self.outbox, []
        for kind, data, latest in out:
            self.hub.publish(kind, data, latest)

    def _clock(self) -> dict:
        rec = self.rec
        return {"playing": self.playing, "speed": self.speed, "t": round(self.pos, 3),
                "t0": rec.t[0] if rec.t else 0.0, "t1": rec.t[-1] if rec.t else 0.0,
                "loaded": rec.done, "samples": rec.count, "error": rec.error, "speeds": SPEEDS}

    def _snapshot(self) -> dict:
        """Trails, strip chart and log as they stand at the playing position (after a seek)."""
        rec, t = self.rec, self.pos
        self.trails.reset()
        if rec.t:  # the points a player running up to t would have taken
            g = math.floor(t / vm.TRAIL_PERIOD + 1e-6) - vm.TRAIL_POINTS + 1
            for k in range(g, g + vm.TRAIL_POINTS):
                j = bisect.bisect_left(rec.t, k * vm.TRAIL_PERIOD - 1e-9)
                if j < len(rec.t) and rec.t[j] <= t + 1e-9:
                    self.trails.feed(m.Truth.from_wire(rec.raw[j]))
        with rec.lock:
            lo = bisect.bisect_left(rec.err_t, t - vm.ERROR_PERIOD * vm.ERROR_POINTS)
            hi = bisect.bisect_right(rec.err_t, t + 1e-9)
            self.errors.t, self.errors.e = list(rec.err_t[lo:hi]), list(rec.err_e[lo:hi])
        self.log = vm.Log()
        for ev in rec.events:
            if ev.t <= t + 1e-9:
                self.log.feed(ev)
        self.logged_to = t
        return {"trails": self.trails.snapshot(), "errors": self.errors.snapshot(),
                "log": list(self.log.lines)}

    # --- the player ----------------------------------------------------------------------------
    def _run(self) -> None:
        last_wall, next_status = time.monotonic(), 0.0
        while not self.stopping.wait(1.0 / vm.FPS):
            now = time.monotonic()
            with self.lock:
                rec = self.rec
                if rec.t:
                    if self.playing:
                        self.pos = min(self.pos + (now - last_wall) * self.speed, rec.t[-1])
                        if self.pos >= rec.t[-1] and rec.done:
                            self.playing = False
                    self.pos = max(self.pos, rec.t[0])
                    self._show(rec.index_at(self.pos))
                if now >= next_status:
                    next_status = now + vm.STATUS_PERIOD
                    self._status()
            self._flush()
            last_wall = now

    def _show(self, i: int) -> None:
        rec = self.rec
        if rec.info is not None and self.world_sent is not rec.info:
            self.world_sent = rec.info
            self._emit("world", vm.world_msg(rec.info))
        fi = rec.formation_at(i)
        if fi >= 0 and self.form_sent != fi:
            self.form_sent = fi
            self._emit("formation", vm.formation_msg(rec.forms[fi][1]))
        if i == self.shown:
            return
        self.shown = i
        tr = m.Truth.from_wire(rec.raw[i])
        for ev in rec.events:
            if self.logged_to < ev.t <= tr.t and (line := self.log.feed(ev)):
                self._emit("log", line)
        self.logged_to = max(self.logged_to, tr.t)
        f = vm.frame(tr, rec.teams[fi] if fi >= 0 else [], rec.ir_at(tr.tick), self.trails.feed(tr))
        self.errors.feed(tr.t, f["e"])
        self.frame = f
        self._emit("frame", f, latest=True)

    def _status(self) -> None:
        rec = self.rec
        i = self.shown
        if i < 0:
            note = "loading the recording..." if not rec.done else (rec.error or "no truth samples")
            self._emit("status", vm.status(None, None, None, None, [], {}, {}, {}, set(), note,
                                           replay=self._clock()), latest=True)
            return
        tr = m.Truth.from_wire(rec.raw[i])
        alive, halted = rec.people_at(tr.t)
        fi = rec.formation_at(i)
        note = None if rec.done else f"loading the recording... {rec.count} samples so far"
        st = vm.status(tr.tick, tr.t, rec.rate_at(i), None,
                       sorted(set(tr.robots) | set(rec.info.robots if rec.info else ())),
                       rec.modes_at(tr.tick), alive,
                       vm.position_errors(rec.teams[fi] if fi >= 0 else [], tr.robots), halted,
                       note or rec.error, replay=self._clock())
        self._emit("status", st, latest=True)

    # --- the page's buttons --------------------------------------------------------------------
    def play(self, req: dict) -> tuple[int, dict]:
        try:
            return self._play(req)
        finally:
            self._flush()

    def _play(self, req: dict) -> tuple[int, dict]:
        op = req.get("op")
        with self.lock:
            if op in ("play", "pause", "toggle"):
                self.playing = {"play": True, "pause": False}.get(op, not self.playing)
                if self.playing and self.rec.t and self.pos >= self.rec.t[-1] and self.rec.done:
                    self.pos = self.rec.t[0]  # play at the end: from the start again
                    self._emit("snapshot", self._snapshot())
            elif op == "speed":
                sp = req.get("speed")
                if isinstance(sp, bool) or not isinstance(sp, int | float) or not 0.01 <= sp <= 100:
                    return 400, {"ok": False, "error": "speed: a number between 0.01 and 100"}
                self.speed = float(sp)
            elif op == "seek":
                t = req.get("t")
                if isinstance(t, bool) or not isinstance(t, int | float) or not math.isfinite(t):
                    return 400, {"ok": False, "error": "t: a time in seconds"}
                if self.rec.t:
                    self.pos = min(max(float(t), self.rec.t[0]), self.rec.t[-1])
                    self.shown = -1
                    self._emit("snapshot", self._snapshot())
                    self._show(self.rec.index_at(self.pos))
            else:
                return 400, {"ok": False, "error": "op: play, pause, toggle, seek or speed"}
            self._status()
            return 200, {"ok": True, **self._clock()}

    def control(self, req: dict) -> tuple[int, dict]:
        return 409, {"ok": False, "error": "a recording plays: there is no swarm to command"}
