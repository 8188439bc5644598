"""The parts of a recording that `swarm view FILE.mcap` shows, read once, compactly.

Read with swarm/recording.py (the one MCAP reader) in a background thread, appended to while
the file loads: truth samples as their raw msgpack (decoded when shown), IR ranges in flat
float arrays per robot, modes only where they change, the formation error every
ERROR_PERIOD of sim time. The S in force at a truth sample is the newest one recorded before
it, as for the robots (Run.in_force).
"""

from __future__ import annotations

import bisect
import threading
from array import array
from pathlib import Path

from swarm import messages as m
from swarm.view import model as vm

KEYS = ["**/world/truth", "**/world/info", "**/formation", "**/event",
        "**/robot/*/sensors", "**/robot/*/state"]


class Recording:
    """The parts of a recording the page shows, appended to while the file loads."""

    def __init__(self, path: Path):
        self.path = path
        self.lock = threading.Lock()
        self.tick, self.t, self.wall = array("q"), array("d"), array("q")  # per truth sample
        self.raw: list[bytes] = []
        self.info: m.WorldInfo | None = None
        self.forms: list[tuple[int, m.FormationMsg]] = []  # (first truth index it governs, S)
        self.teams: list[list] = []
        self.events: list[m.Event] = []
        self.ir: dict[int, tuple[array, array]] = {}  # robot -> (ticks, flat ranges)
        self.nir: dict[int, int] = {}
        self.modes: dict[int, tuple[array, list]] = {}  # robot -> (ticks, [(mode, leader)])
        self.err_t: list[float] = []
        self.err_e: list[list] = []
        self.done, self.error, self.count, self.bad = False, None, 0, 0

    def load(self) -> None:
        from swarm import recording  # the one MCAP reader; imported here: only replays need it

        end = recording.ReadEnd()
        try:
            for s in recording.samples(self.path, keys=KEYS, end=end):
                self.count += 1
                try:
                    self._add(s.key, s.data, s.log_time)
                except (m.DecodeError, KeyError, TypeError, ValueError, IndexError):
                    self.bad += 1
        except Exception as e:  # noqa: BLE001 - reported on the page, never a crash
            self.error = f"{type(e).__name__}: {e}"
        if end.error and not end.complete:
            self.error = f"the file ends early ({end.error}); shown up to its last complete chunk"
        self.done = True

    def _add(self, key: str, data: bytes, log_ns: int) -> None:
        if key.endswith("/sensors") or key.endswith("/state"):
            rid = int(key.split("/")[-2])
            d = m.unpack(data)
            tick = int(d["tick"])
            if key.endswith("/sensors"):
                ir = [float(x) for x in d["ir"]]
                if rid not in self.ir:
                    self.ir[rid], self.nir[rid] = (array("q"), array("f")), len(ir)
                ticks, flat = self.ir[rid]
                if len(ir) == self.nir[rid] and (not ticks or tick > ticks[-1]):
                    with self.lock:
                        flat.extend(ir)
                        ticks.append(tick)
            else:
                now = (str(d["mode"]), int(d["leader"]))
                ticks, modes = self.modes.setdefault(rid, (array("q"), []))
                if not modes or modes[-1] != now:
                    with self.lock:
                        modes.append(now)
                        ticks.append(tick)
        elif key.endswith("world/truth"):
            d = m.unpack(data)
            tick, t = int(d["tick"]), float(d["t"])
            with self.lock:
                if self.t and t < self.t[-1]:
                    raise ValueError("truth going back in time")
                self.raw.append(data)
                self.tick.append(tick)
                self.t.append(t)
                self.wall.append(log_ns)
            if not self.err_t or t >= self.err_t[-1] + vm.ERROR_PERIOD - 1e-9:
                tr = m.Truth.from_wire(data)
                with self.lock:
                    self.err_t.append(t)
                    self.err_e.append(vm.team_errors(self.teams[-1] if self.teams else [], tr.robots))
        elif key.endswith("/formation"):
            f = m.FormationMsg.from_wire(data)
            with self.lock:
                if not self.forms or f.version > self.forms[-1][1].version:
                    self.forms.append((len(self.raw), f))
                    self.teams.append(vm.teams_of(f))
        elif key.endswith("/event"):
            ev = m.Event.from_wire(data)
            with self.lock:
                self.events.append(ev)
        elif key.endswith("world/info"):
            self.info = self.info or m.WorldInfo.from_wire(data)

    # --- looking things up at a truth index ------------------------------------------------------
    def index_at(self, t: float) -> int:
        return max(0, bisect.bisect_right(self.t, t + 1e-9) - 1)

    def formation_at(self, i: int) -> int:
        """Index into forms/teams of the S in force at truth sample i, or -1."""
        return bisect.bisect_right([n for n, _ in self.forms], i) - 1

    def ir_at(self, tick: int) -> dict[int, tuple]:
        out = {}
        with self.lock:
            for rid, (ticks, flat) in self.ir.items():
                j = bisect.bisect_right(ticks, tick) - 1
                if j >= 0 and tick - ticks[j] <= 25:
                    k = self.nir[rid]
                    out[rid] = tuple(flat[j * k:(j + 1) * k])
        return out

    def modes_at(self, tick: int) -> dict[int, tuple[str, int]]:
        out = {}
        with self.lock:
            for rid, (ticks, modes) in self.modes.items():
                j = bisect.bisect_right(ticks, tick) - 1
                if j >= 0:
                    out[rid] = modes[j]
        return out

    def people_at(self, t: float) -> tuple[dict[int, bool], set[int]]:
        """Alive and halted robots by the events recorded up to sim time t."""
        alive: dict[int, bool] = {}
        halted: set[int] = set()
        for ev in self.events:
            if ev.ends_run():
                break  # after the world's end report the robots are shut down, not failing
            if ev.robot is None or ev.t > t + 1e-9:
                continue
            if ev.kind in ("robot_up", "robot_lost", "kill"):
                alive[ev.robot] = ev.kind == "robot_up"
            elif ev.kind in ("stop", "resume"):
                (halted.add if ev.kind == "stop" else halted.discard)(ev.robot)
        return alive, halted

    def rate_at(self, i: int) -> float | None:
        """Ticks per second of wall time as recorded, over about a second around sample i."""
        j = max(0, i - 50)
        dt = (self.wall[i] - self.wall[j]) / 1e9
        return (self.tick[i] - self.tick[j]) / dt if dt > 0 else None
