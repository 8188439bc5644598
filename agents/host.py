"""The robot process: one robot (`swarm robot --id I`, the default) or a host of several
(`swarm robot --ids 1-10`, as ROS 2 composes nodes in one container) in one Zenoh session.

Each robot of a host keeps its own keys, publishers, subscriptions and liveliness token, and
still hears only its leader (agents/robot.py): what they share is the interpreter (imported
once, one set of zenoh's and numpy's pages) and one cycle thread. That thread sleeps in
zenoh on the first live robot's sensors ring (no Python hand-over, as a lone robot does);
a world sends a tick's sensors in one burst, so on waking it finds the other robots'
samples in their rings and runs their cycles too, one after another, polling briefly for
any still on the way. So a tick costs a host one wake-up, not one a robot.

`swarm kill ID` retires that robot alone (its token goes, then everything it declared); the
last robot of a host, or a lone robot, ends its process as a crash does (SIGKILL). A host
killed or frozen is its robots failing: their tokens go with its session.
"""

from __future__ import annotations

import logging
import math
import os
import signal
import sys
import threading
import time

from agents.cycle import DeadReckoning
from agents.robot import Robot, bus_options
from swarm import scenario as sc
from swarm import stop_signals
from swarm.bus import Bus, BusError
from swarm.topics import Topics

log = logging.getLogger("swarm.robot")
# s, realtime: how long the cycle thread polls for a host robot's sample of the burst it woke
# for before sleeping on the first robot's ring again (a sample the router dropped waits for
# the next burst, one dt). Lockstep polls until every robot has its tick: the world sends one
# to each every tick and waits for all their commands, so a robot left behind would be a
# stalled run, not a late tick.
BURST_POLL = 0.005
POLL_MAX = 1e-3  # s, the longest pause between two polls of the rings


class Host:
    def __init__(self, ids: list[int], scenario: sc.Scenario, bus: Bus, topics: Topics):
        self.lockstep = scenario.clock == "lockstep"
        self.bus = bus
        self.robots = [Robot(rid, scenario, bus, topics) for rid in ids]
        self.stopping = threading.Event()
        self.wake = threading.Event()  # a robot to retire, or the end
        self.exit_lock = threading.Lock()
        self.failure: BaseException | None = None
        if len(ids) > 1:
            for r in self.robots:
                r.on_exit = self.exit_robot

    def live(self) -> list[Robot]:
        return [r for r in self.robots if not r.stopping.is_set()]

    def exit_robot(self, robot: Robot) -> None:
        """`swarm kill` of one robot (its control callback): from now on the cycle thread
        passes it by; the main thread undeclares it. The last one ends the process."""
        with self.exit_lock:
            if self.live() == [robot]:
                os.kill(os.getpid(), signal.SIGKILL)
            robot.stopping.set()
        with robot.cond:
            robot.cond.notify_all()  # a wait for its S or its leader ends now
        self.wake.set()

    def stop(self, *_) -> None:
        self.stopping.set()
        self.wake.set()

    def run(self) -> int:
        for r in self.robots:
            r.declare()
        give_back_memory()
        worker = threading.Thread(target=self._cycles, name="cycle", daemon=True)
        worker.start()
        while not self.stopping.is_set():
            self.wake.wait(0.05)  # a timed wait lets signal handlers run
            self.wake.clear()
            for r in self.robots:
                if r.stopping.is_set():
                    if r.handles and not self.stopping.is_set():
                        r.retire()
                else:
                    r.watchdog()
                    r._ask_new_supervisor()
            if not self.live():
                self.stopping.set()
        for r in self.robots:
            r.stopping.set()
            with r.cond:
                r.cond.notify_all()
        self.bus.close()  # ends the cycle thread's wait for sensors
        worker.join(5.0)
        for r in self.robots:
            r.closing_stats()
        if self.failure is not None:
            raise self.failure
        return 0

    def _take(self, r: Robot, msg) -> None:
        try:
            r.take(msg)
        except BusError:
            if not r.stopping.is_set():  # retired while it published: as a crash would
                raise

    def _behind(self, live: list[Robot]) -> list[Robot]:
        """The robots that have not yet taken the newest tick any of them has."""
        ticks = [r.sensor_tick for r in live if r.sensor_tick is not None]
        if not ticks:
            return []
        newest = max(ticks)
        return [r for r in live if r.sensor_tick is None or r.sensor_tick < newest]

    def _cycles(self) -> None:
        """The cycle thread: every robot's sensors, one robot after another."""
        try:
            pause, since = 0.0, None
            while not self.stopping.is_set():
                live = self.live()
                if not live:
                    return
                took = False
                for r in live:
                    if (msg := r.rx.try_recv()) is not None:
                        self._take(r, msg)
                        took = True
                if took:
                    pause, since = 0.0, None
                    continue
                now = time.monotonic()
                since = now if since is None else since
                behind = self._behind(live)
                if behind and (self.lockstep or now - since < BURST_POLL):
                    pause = min(2 * pause or 2e-5, POLL_MAX)
                    time.sleep(pause)
                    continue
                # the burst is served: sleep in zenoh until the next one
                anchor = live[0]
                msg = anchor.rx.recv()
                if msg is None:
                    if anchor.stopping.is_set():
                        continue  # retired while we slept on it
                    return  # the bus closed
                self._take(anchor, msg)
                pause, since = 0.0, None
        except BusError:
            if not self.stopping.is_set():
                raise
        except BaseException as e:  # noqa: BLE001 - reported by run(), in the main thread
            self.failure = e
        finally:
            self.stop()


def give_back_memory() -> None:
    """Hand the C heap's free pages back to the kernel (glibc's malloc_trim), once the
    robots are declared: memory that start-up allocated and freed (imports, the scenario,
    the session) stays resident otherwise, in holes the heap cannot shrink past. Measured
    on a robot process of a 24-robot run: PSS 23.9 -> 22.6 MB (docs/performance.md).
    Nothing in use moves; where the C library has no malloc_trim, nothing happens."""
    try:
        import ctypes  # numpy has imported it already

        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):
        pass


def start_poses(specs: list[str], ids: list[int]) -> dict[int, tuple[float, float, float]]:
    """--at ID=X,Y,PHI: the pose dead reckoning starts from instead of the scenario's start
    (a robot rejoining a running swarm: its new process knows its pose as the first one knew
    the start, Sect. 5.2)."""
    out = {}
    for spec in specs:
        rid, _, pose = spec.partition("=")
        try:
            rid_i, xyz = int(rid), tuple(float(v) for v in pose.split(","))
        except ValueError:
            raise sc.ScenarioError(f"--at: expected ID=X,Y,PHI, got {spec!r}") from None
        if len(xyz) != 3 or not all(map(math.isfinite, xyz)):
            raise sc.ScenarioError(f"--at: expected ID=X,Y,PHI (finite), got {spec!r}")
        if rid_i not in ids:
            raise sc.ScenarioError(f"--at: robot {rid_i} is not one of this process's")
        out[rid_i] = xyz
    return out


def main(args) -> int:
    from swarm.ids import parse_ids

    scenario = sc.from_args(args)
    ids = parse_ids(args.ids) if args.ids else [args.id]
    flag = "--ids" if args.ids else "--id"
    missing = [i for i in ids if i not in scenario.robots]
    if missing:
        raise sc.ScenarioError(f"{flag}: robot {missing[0]} is not in the scenario (robots: "
                               f"{', '.join(map(str, scenario.robots))})")
    name = f"robot {ids[0]}" if len(ids) == 1 else f"robots {args.ids}"
    at = start_poses(getattr(args, "at", None) or [], ids)
    try:
        with Bus(args.connect, **bus_options(scenario)) as bus:
            host = Host(ids, scenario, bus, Topics(args.prefix))
            for r in host.robots:  # a robot started into a running swarm is told where it is
                if r.id in at:
                    r.rc.dr = DeadReckoning(*at[r.id])
            stop_signals.on_stop(host.stop)
            return host.run()
    except BusError as e:
        print(f"swarm {name}: {e}", file=sys.stderr)
        return 1
