"""`swarm up`: an embedded router, the supervisor, the world and N robot processes.

Every process is a separate OS process talking only over Zenoh; the launcher watches them,
shows a progress line and stops all of them cleanly on Ctrl-C, SIGTERM, the end of the run
or the death of a vital process (router, world). A robot dying is part of the experiment,
not a reason to stop; nor is the supervisor's death: the robots keep their last S.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from swarm import formation as fm
from swarm import kernel, stop_signals
from swarm import messages as m
from swarm import scenario as sc
from swarm.decoding import Decoder
from swarm.errors import InputError
from swarm.formation_intake import FormationIntake
from swarm.ids import hosts, per_process
from swarm.ids import ranges as _ranges
from swarm.run_seal import RunSeal
from swarm.tick_course import AHEAD, TickCourse
from swarm.topics import Topics

if TYPE_CHECKING:  # imported where used: `--engine inproc` needs no bus (start-up time)
    from swarm.bus import Bus

PY = sys.executable


def _die_with_parent() -> None:
    """Child side: get SIGTERM if the launcher dies, so no process is ever left behind."""
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def _port_free(endpoint: str) -> bool:
    proto, _, addr = endpoint.partition("/")
    if proto != "tcp":
        return True
    host, _, port = addr.rpartition(":")
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host.strip("[]"), int(port)))
        except OSError:
            return False
    return True


def how_ended(p: subprocess.Popen) -> str:
    """'exit 1' or 'killed by SIGKILL' for a child that has ended."""
    if p.returncode is not None and p.returncode < 0:
        try:
            return f"killed by {signal.Signals(-p.returncode).name}"
        except ValueError:
            return f"killed by signal {-p.returncode}"
    return f"exit {p.returncode}"


def child_args(args, endpoint: str) -> list[str]:
    """The arguments every process of a run is started with (the same scenario for all)."""
    out = ["--connect", endpoint, "--prefix", args.prefix]
    if args.scenario:
        out += ["--scenario", str(sc.locate(args.scenario).resolve())]
    else:
        formation = args.formation or "hexagon"
        path = sc.formation_file(formation)
        if path is None or args.n is not None:
            out += ["--n", str(args.n or 6)]
        out += ["--formation", str(path.resolve()) if path else formation]
    for flag in ("clock", "seed", "sensing", "duration", "dt", "robot", "assign", "radio_outages"):
        if getattr(args, flag, None) is not None:
            out += [f"--{flag.replace('_', '-')}", str(getattr(args, flag))]
    return out


def event_of(payload: bytes) -> m.Event | None:
    """An event heard by a launcher; junk is not ours to count (the recorder keeps it)."""
    try:
        return m.Event.from_wire(payload)
    except m.DecodeError:
        return None


class Children:
    """Child processes of one command (`swarm up`, `swarm robots`): each in its own session,
    killed with us, under --secure logged in with its own credentials file; a progress line;
    stopped in groups on the way out."""

    prog = "swarm up"

    def __init__(self, args):
        self.args = args
        self.procs: dict[str, subprocess.Popen] = {}
        self.stop_reason: str | None = None
        self.stopping = threading.Event()
        self.secrets = None  # swarm.secure.RunSecrets under --secure / --secure-dir
        self.own_secrets = False  # made by us, so removed at the end
        self.tty = sys.stderr.isatty()
        self.last_shown = 0.0
        self.ended: set[str] = set()

    def spawn(self, name: str, argv: list[str], stdout=subprocess.DEVNULL,
              user: str | None = None) -> subprocess.Popen:
        """Start a child; under --secure it logs in as `user` (swarm/bus.py reads the file)."""
        login = self._login(user)
        env = {**os.environ, **login} if login else None
        p = subprocess.Popen([PY, "-m", *argv], stdout=stdout, stdin=subprocess.DEVNULL,
                             start_new_session=True, preexec_fn=_die_with_parent, env=env)
        self.procs[name] = p
        return p

    def _login(self, user: str | None) -> dict[str, str]:
        """The environment a child needs to log in as `user` under --secure, else none."""
        if self.secrets is None or user is None:
            return {}
        from swarm.secure import CRED_ENV

        return {CRED_ENV: str(self.secrets.credentials(user))}

    def spawn_robots(self, ids, k: int, common: list[str]) -> list[str]:
        """The robots, k to a process (`swarm robot --ids`, agents/host.py); their names.
        Forked from this process where that is safe (swarm/cli/forking.py), else spawned."""
        from swarm.cli import forking

        names = []
        for group in hosts(ids, k):
            if len(group) == 1:
                name, which = f"robot {group[0]}", ["--id", str(group[0])]
            else:
                name, which = f"robots {_ranges(group)}", ["--ids", _ranges(group)]
            user = f"robot-{group[0]}"
            if forking.usable():
                self.procs[name] = forking.fork(["robot", *which, *common], self._login(user))
            else:
                self.spawn(name, ["swarm.cli", "robot", *which, *common], user=user)
            names.append(name)
        return names

    def use_secure_dir(self, d: str) -> None:
        """Credentials made elsewhere (`swarm router --secure-dir`): DIR/<user>.cred."""
        from swarm.secure import RunSecrets

        path = Path(d)
        if not path.is_dir():
            raise InputError(f"--secure-dir: {d} is not a folder")
        self.secrets = RunSecrets(path, path / "users.txt", path / "acl.json", {})

    def login(self, user: str) -> dict:
        """Bus arguments for the command's own sessions."""
        if self.secrets is None:
            return {}
        from swarm.secure import read_credentials

        try:
            u, pw = read_credentials(self.secrets.credentials(user))
        except (OSError, ValueError) as e:
            raise InputError(f"--secure-dir: {e}") from None
        return {"user": u, "password": pw}

    def forget_secrets(self) -> None:
        if self.secrets is not None and self.own_secrets:
            shutil.rmtree(self.secrets.dir, ignore_errors=True)

    def newly_ended(self, names) -> list[tuple[str, subprocess.Popen]]:
        """The children among `names` that have ended since the last call."""
        out = []
        for n in names:
            p = self.procs.get(n)
            if p is not None and n not in self.ended and p.poll() is not None:
                self.ended.add(n)
                out.append((n, p))
        return out

    def say(self, text: str) -> None:
        """A line of its own, clear of the progress line."""
        print(f"{chr(13) if self.tty else ''}{self.prog}: {text}", file=sys.stderr, flush=True)

    def line_due(self) -> bool:
        """Whether `show` would print now (so the line is made only then)."""
        return time.monotonic() - self.last_shown >= (0.5 if self.tty else 5.0)

    def show(self, line: str, force: bool = False) -> None:
        """The progress line: rewritten twice a second on a terminal, every 5 s in a log."""
        now = time.monotonic()
        if force or self.line_due():
            print(("\r" + line) if self.tty else line, end="" if self.tty and not force else "\n",
                  file=sys.stderr, flush=True)
            self.last_shown = now

    def stop_groups(self, groups: list[list[str]]) -> None:
        """SIGTERM each group in turn; SIGKILL whatever does not go within its grace time."""
        for group in groups:
            live = [self.procs[n] for n in group if n in self.procs and self.procs[n].poll() is None]
            for p in live:
                p.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + 5.0
            for p in live:
                try:
                    p.wait(max(0.1, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait(5)

    def shutdown(self) -> None:
        self.stop_groups([list(self.procs)])

    def run(self, start, watch) -> int:
        """start(), then watch() until the end or a signal; the children stopped in any case.
        BusError: one line, exit 1."""
        from swarm.bus import BusError

        def on_signal():
            self.stop_reason = "signal"
            self.stopping.set()

        stop_signals.on_stop(on_signal)
        try:
            start()
            return watch()
        except BusError as e:
            print(f"{self.prog}: {e}", file=sys.stderr)
            return 1
        finally:
            self.shutdown()
            self.forget_secrets()


class Launcher(Children):
    def __init__(self, args, scenario: sc.Scenario):
        super().__init__(args)
        self.sc = scenario
        self.topics = Topics(args.prefix)
        self.truth: m.Truth | None = None
        self.truth_rx = None  # a ring of the newest truth sample, read when the line is shown
        # only the world's truth is shown (junk on a plain bus may decode as truth); the
        # line reads the ring seldom, so a tick off course is confirmed within AHEAD
        self.truth_course = TickCourse(scenario.clock == "lockstep", follows=AHEAD)
        self.robot_ids = frozenset(scenario.robots)
        self.formation: m.FormationMsg | None = None
        # the S shown is the one the robots follow (the same rule), silently: they log drops
        self.intake = FormationIntake(Decoder("swarm up", log_every=math.inf), scenario.robots)
        self.s_lock = threading.Lock()
        self.stats: dict | None = None
        self.seal = RunSeal()  # which closing report is our world's (swarm/run_seal.py)
        self.first_seen: tuple[float, int, float] | None = None  # (monotonic, tick, t) of the
        # first truth read: the rate shown is counted from there
        self.lost: list[int] = []
        self.supervisor_lost = False
        self.monitor: Bus | None = None  # the launcher's own session, once open
        self.common: list[str] = []  # every child's arguments (child_args)
        self.segment = 0  # the recording segment of the supervisor running now
        self.state_dir: str | None = None  # --restart-supervisor: the supervisors' state file
        self.restarts = 0
        self.extra_listen: list[str] = []  # more endpoints for the router (swarm chaos)
        self.router_argv: list[str] = []
        self.restarting: set[str] = set()  # vital children stopped on purpose, back soon

    def start(self) -> None:
        a = self.args
        if getattr(a, "secure_dir", None):
            if not a.connect:
                raise InputError("--secure-dir: joins a secured router, so give --connect "
                                 "(or --secure for a router of its own)")
            self.use_secure_dir(a.secure_dir)
        if a.connect:
            self.endpoint = a.connect
        else:
            self.endpoint = a.listen
            if not _port_free(a.listen):
                raise InputError(f"--listen: {a.listen} is in use (another swarm running? "
                                 f"use --listen tcp/127.0.0.1:PORT or --connect)")
            # `swarm router` itself, quiet: its presence lines would fill an unread pipe
            router_argv = ["swarm.cli", "router", "--listen", a.listen, "--quiet",
                           "--clock", self.sc.clock, "--prefix", a.prefix]
            for ep in self.extra_listen:
                router_argv += ["--listen", ep]
            if getattr(a, "secure", False):
                router_argv += self.make_secrets()
            self.router_argv = router_argv
            router = self.spawn("router", router_argv, subprocess.PIPE)
            # before the others: started beside nine importing processes, the router took
            # over 2 s to accept a session on a loaded machine (tests/test_control_e2e.py)
            line = _readline(router, 15.0)
            if "listening" not in line:
                from swarm.bus import BusError

                raise BusError(f"router did not start on {a.listen}: {line.strip() or 'no output'}")
        if getattr(a, "view", False):
            self.start_view()
        if getattr(a, "foxglove", False):
            self.start_foxglove()
        common = child_args(a, self.endpoint)
        if getattr(a, "no_robots", False):
            self.open_monitor()  # before the supervisor: its first S is not asked for again
        self.common = common
        self.spawn_supervisor()
        if getattr(a, "no_robots", False):
            # lockstep: the world starts ticking only with every robot there, and waits for
            # them a limited time: start it once they have all joined
            if not self.wait_robots():
                return
        else:
            self.spawn_robots(self.sc.robots, getattr(a, "robots_per_process", None) or 1, common)
        self.spawn("world", ["swarm.cli", "world", *common], None, user="world")

    def spawn_supervisor(self) -> subprocess.Popen:
        """The supervisor; under --restart-supervisor each one after the first takes the
        swarm over from the state file and records into the next segment."""
        a = self.args
        sup = ["swarm.cli", "supervisor", *self.common]
        self.segment += 1
        if a.record:
            from swarm.recording import segment_path

            sup += ["--record", str(segment_path(a.record, self.segment))]
        if a.on_failure:
            sup += ["--on-failure", a.on_failure]
        if getattr(a, "restart_supervisor", False):
            if self.state_dir is None:
                self.state_dir = tempfile.mkdtemp(prefix="swarm-state-")
            sup += ["--state", str(Path(self.state_dir) / "supervisor.json")]
        self.ended.discard("supervisor")
        return self.spawn("supervisor", sup, user="supervisor")

    def supervisor_died(self, sup: subprocess.Popen) -> None:
        """Not vital: robots keep the S they hold and the world keeps ticking; only
        re-planning and recording pause. Started again under --restart-supervisor."""
        if getattr(self.args, "restart_supervisor", False) and not self.stopping.is_set():
            self.restarts += 1
            self.say(f"the supervisor died ({how_ended(sup)}); starting it again "
                     f"(restart {self.restarts}: it takes the swarm over)")
            self.spawn_supervisor()
            return
        # the file is readable up to here
        self.supervisor_lost = True
        self.say(f"the supervisor died ({how_ended(sup)}); the robots keep their "
                 "last S, without re-planning or recording")

    def wait_robots(self) -> bool:
        """--no-robots: wait for the scenario's robots to join from elsewhere, showing which
        are missing; False if stopped first (a signal, or the supervisor or router died)."""
        want = set(self.sc.robots)
        here: set[int] = set()
        lock = threading.Lock()

        def on_robot(key, alive):
            rid = self.topics.robot_id_of(key)
            if rid in want:
                with lock:
                    (here.add if alive else here.discard)(rid)

        watcher = self.open_monitor().watch_liveliness(self.topics.alive_role("robot"), on_robot)
        try:
            while not self.stopping.wait(0.2):
                with lock:
                    missing = sorted(want - here)
                if not missing:
                    self.show(f"all {len(want)} robots here; starting the world", force=True)
                    return True
                for name, p in self.newly_ended(["supervisor", "router"]):
                    self.stop_reason = f"{name} died ({how_ended(p)})"
                    return False
                self.show(f"waiting for robots: {len(want) - len(missing)}/{len(want)} here; "
                          f"missing {_ranges(missing)}")
            return False
        finally:
            watcher.undeclare()

    def open_monitor(self) -> Bus:
        """The launcher's session: truth, S and events for the progress line, from the
        start of the run (S goes out once, when the supervisor starts)."""
        if self.monitor is None:
            from swarm.bus import Bus

            bus = self.monitor = Bus(self.endpoint, **self.login("monitor"))
            # a ring that zenoh fills, not a callback: the line needs the newest truth twice a
            # second at most, and a callback woke a thread of ours at every tick
            self.truth_rx = bus.channel(self.topics.truth, keep="newest", size=1)
            bus.watch_liveliness(self.topics.alive_role("supervisor"), self.on_supervisor)
            bus.subscribe(self.topics.formation, self.on_formation)
            bus.subscribe(self.topics.world_info, lambda k, p, a: self.seal.take_info_payload(p))
            bus.subscribe(self.topics.event, self.on_event)
        return self.monitor

    def make_secrets(self) -> list[str]:
        """--secure: this run's credentials and ACL, in a private folder removed at the end."""
        from swarm import secure

        if self.args.connect:
            raise InputError("--secure: starts its own locked-down router, so it cannot "
                             "--connect; to join a secured router, give --secure-dir DIR "
                             "with the credentials `swarm router --secure-dir` made")
        d = tempfile.mkdtemp(prefix="swarm-secure-")
        self.secrets = secure.make_run_secrets(d, list(self.sc.robots), self.args.prefix)
        self.own_secrets = True
        print(f"swarm up: secure bus; to send commands: export {secure.CRED_ENV}="
              f"{self.secrets.credentials('control')}", file=sys.stderr, flush=True)
        return ["--secure-dir", str(d)]

    def start_view(self) -> None:
        """`swarm view` on this run: one more child, not vital (its failure stops nothing)."""
        a = self.args
        view = self.spawn("view", ["swarm.cli", "view", "--connect", self.endpoint, "--prefix",
                                   a.prefix, "--port", str(a.view_port)], subprocess.PIPE,
                          user="control")
        line = _readline(view, 15.0).strip()
        print(f"swarm up: {line}" if line.startswith("view at") else
              f"swarm up: the view did not start ({line or 'no output'}); running without it",
              file=sys.stderr, flush=True)

    def start_foxglove(self) -> None:
        """`swarm foxglove` on this run: as the view, one more child that is not vital."""
        a = self.args
        fox = self.spawn("foxglove", ["swarm.cli", "foxglove", "--connect", self.endpoint,
                                      "--prefix", a.prefix, "--port", str(a.foxglove_port),
                                      "--quiet"], subprocess.PIPE, user="monitor")
        line = _readline(fox, 15.0).strip()
        print(f"swarm up: {line}" if line.startswith("foxglove at") else
              f"swarm up: Foxglove's server did not start ({line or 'no output'}); running "
              "without it", file=sys.stderr, flush=True)

    # --- watching ----------------------------------------------------------------------------
    def latest_truth(self) -> m.Truth | None:
        msg = self.truth_rx.try_recv() if self.truth_rx is not None else None
        if msg is not None:
            try:
                tr = m.Truth.from_wire(msg.payload)
            except m.DecodeError:
                return self.truth
            if not (set(tr.robots) <= self.robot_ids and self.truth_course.fits(tr.tick)):
                return self.truth
            self.truth = tr
            self.truth_course.take(tr.tick)
            if self.first_seen is None:
                self.first_seen = (time.monotonic(), self.truth.tick, self.truth.t)
        return self.truth

    def on_formation(self, key, payload, attachment):
        if self.stats is not None:  # the run is over: robots stopped elsewhere are no re-plan
            return
        with self.s_lock:
            if self.intake.offer(key, payload) is not None:
                self.formation = self.intake.newest()

    def on_supervisor(self, key, alive):
        with self.s_lock:
            if self.intake.token(key, alive) is not None:
                self.formation = self.intake.newest()

    def on_event(self, key, payload, attachment):
        e = event_of(payload)
        if e is None:
            return
        if self.seal.ends(e):  # another session's closing report ends nothing
            self.stats = e.info
        elif e.kind == "robot_lost" and e.robot is not None and self.stats is None:
            self.lost.append(e.robot)
        elif e.kind == "robot_up" and e.robot in self.lost:  # back (a new process, a link)
            self.lost = [r for r in self.lost if r != e.robot]

    def error_now(self) -> float:
        if self.latest_truth() is None or self.formation is None:
            return math.nan
        return error_now(self.formation, self.truth.robots)

    def progress(self, t0: float, tty: bool) -> str:
        tr = self.latest_truth()
        if tr is None or self.first_seen is None:
            return "waiting for the first tick..."
        wall0, tick0, sim0 = self.first_seen
        alive = len(self.sc.robots) - len(set(self.lost))
        return progress_text(tr, self.error_now(), time.monotonic() - wall0, self.sc, alive,
                             tick0, sim0)

    def watch(self) -> int:
        if "world" not in self.procs:  # stopped while waiting for the robots
            return 0 if self.stop_reason in (None, "signal") else 1
        t0 = time.monotonic()
        with self.open_monitor():
            # 20 polls a second: the end of the run is seen within 50 ms (a poll is cheap)
            while not self.stopping.wait(0.05):
                world = self.procs["world"]
                if world.poll() is not None:
                    if world.returncode == 0:
                        self.stop_reason = "done"
                    else:
                        # robots stop by themselves once their sensors go silent, and the
                        # supervisor records the world's loss: let both happen first
                        self.stop_reason = f"world died ({how_ended(world)})"
                        time.sleep(1.0)
                    break
                router = self.procs.get("router")
                if router is not None and router.poll() is not None and "router" not in self.restarting:
                    self.stop_reason = f"router died ({how_ended(router)})"
                    break
                for _, sup in self.newly_ended(["supervisor"]):
                    self.supervisor_died(sup)
                self.tend()
                self.latest_truth()  # 20 a second: where the rate shown counts from
                if not self.args.quiet and self.line_due():
                    self.show(self.progress(t0, self.tty))
            # let the world's last events arrive: its closing report goes out before it exits,
            # so it is nearly always here already; a world that died sends none
            deadline = time.monotonic() + 0.3
            while self.stats is None and time.monotonic() < deadline:
                time.sleep(0.01)
            if not self.args.quiet:
                self.show(self.progress(t0, self.tty), force=True)
        if self.supervisor_lost and self.stop_reason in (None, "done", "signal"):
            self.stop_reason = "the supervisor died during the run"
        return 0 if self.stop_reason in (None, "done", "signal") else 1

    def tend(self) -> None:
        """Once per poll of watch(): for a subclass to act on the run (swarm chaos)."""

    def shutdown(self) -> None:
        """World first (no more ticks), then robots, then the supervisor (it closes the
        recording), the router last."""
        if self.monitor is not None:
            self.monitor.close()
        robots = [n for n in self.procs if n.startswith("robot")]
        self.stop_groups([["world", "view", "foxglove"], robots, ["supervisor"], ["router"]])
        if self.state_dir is not None:
            shutil.rmtree(self.state_dir, ignore_errors=True)


def error_now(formation: m.FormationMsg, robots: dict) -> float:
    """The formation error (36) now, averaged over the teams of S that have one."""
    errs = []
    for team in formation.teams:
        try:
            f = fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()})
        except fm.FormationError:
            continue
        e = fm.formation_error(f, robots)
        if not math.isnan(e):
            errs.append(e)
    return sum(errs) / len(errs) if errs else math.nan


def progress_text(tr: m.Truth, error: float, wall: float, scenario: sc.Scenario,
                  alive: int, tick0: int = 0, sim0: float = 0.0) -> str:
    """The progress line of `swarm up` (either engine): rates since (tick0, sim0), seen
    `wall` seconds ago."""
    rate = (tr.tick - tick0) / wall if wall > 0 else 0.0
    rtf = (tr.t - sim0) / wall if wall > 0 else 0.0
    dur = f"/{scenario.duration:.0f}" if scenario.duration else ""
    return (f"t {tr.t:7.1f}{dur} s | tick {tr.tick:6d} | {rate:6.0f} ticks/s "
            f"(x{rtf:4.1f} real time) | formation error {error:6.3f} m | "
            f"robots {alive}/{len(scenario.robots)}")


INPROC_NOT = ("connect", "no_robots", "secure", "secure_dir", "view", "foxglove")


def run_inproc(args, s: sc.Scenario, t_start: float) -> int:
    """`swarm up --engine inproc`: the whole lockstep run in this process (swarm/engine)."""
    from swarm.engine.inproc import InProc, unsupported

    for flag in INPROC_NOT:
        if getattr(args, flag, None):
            raise InputError(f"--{flag.replace('_', '-')}: not with --engine inproc (one "
                             "process, no bus); use --engine distributed")
    why = unsupported(s)
    if why:
        raise InputError(why)
    rec = None
    if args.record:
        from swarm.supervisor.recorder import Recorder

        rec = Recorder(args.record, {"scenario": s.name, "seed": s.seed, "clock": s.clock,
                                     "sensing": s.sensing, "robot": s.robot, "dt": s.dt,
                                     "engine": "inproc", "pose_source": s.poses_from,
                                     "odometry_drift": list(s.drift)})
    out = Children(args)  # its progress line and messages only: no child is started
    stop: list[str] = []

    def on_signal(signum, frame):
        stop.append("signal")

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        eng = InProc(s, args.on_failure, rec, args.prefix)
        period = 0.5 if out.tty else 5.0
        shown = [time.monotonic()]

        def show(e: InProc, force: bool = False) -> None:
            now = time.monotonic()
            if e.truth is None or not (force or now - shown[0] >= period):
                return
            shown[0] = now
            err = error_now(e.form, e.truth.robots) if e.form is not None else math.nan
            out.last_shown = 0.0  # throttled here already
            out.show(progress_text(e.truth, err, now - e.wall0, s,
                                   len(s.robots) - len(set(e.lost))), force=force)

        st = eng.run(None if args.quiet else show, lambda: bool(stop))
        if not args.quiet:
            show(eng, force=True)
    finally:
        if rec is not None:
            rec.close()
    wall = time.monotonic() - t_start
    print(f"swarm up: {st['ticks']} ticks, {st['sim_s']} s simulated in {st['wall_s']} s: "
          f"{st['tick_rate']} ticks/s (one process, --engine inproc, kernel {kernel.summary()}; "
          f"{wall:.2f} s in all)",
          file=sys.stderr)
    if args.record:
        print(f"swarm up: recording in {args.record} (wall time {wall:.1f} s)", file=sys.stderr)
    return 0


def _readline(p: subprocess.Popen, timeout: float) -> str:
    out: list[str] = []
    t = threading.Thread(target=lambda: out.append(p.stdout.readline().decode(errors="replace")),
                         daemon=True)
    t.start()
    t.join(timeout)
    return out[0] if out else ""


def main(args) -> int:
    t_start = time.monotonic()
    s = sc.from_args(args)
    if args.record:
        parent = Path(args.record).resolve().parent
        if not parent.is_dir() or not os.access(parent, os.W_OK):
            raise InputError(f"--record: cannot write in {parent}")
    if getattr(args, "engine", "distributed") == "inproc":
        return run_inproc(args, s, t_start)
    if getattr(args, "no_robots", False) and not args.connect:
        raise InputError("--no-robots: the robots join from elsewhere, so give --connect EP "
                         "(the router they join)")
    k = per_process(getattr(args, "robots_per_process", None), "--robots-per-process")
    if k > 1 and (args.secure or args.secure_dir):
        raise InputError("--robots-per-process: not with --secure (each robot logs in as "
                         "itself, and a host's robots share one session)")
    launcher = Launcher(args, s)
    t0 = time.monotonic()
    code = launcher.run(launcher.start, launcher.watch)
    wall = time.monotonic() - t0
    st = launcher.stats
    if st:
        print(f"swarm up: {st.get('ticks')} ticks, {st.get('sim_s')} s simulated in "
              f"{st.get('wall_s')} s: {st.get('tick_rate')} ticks/s; sensor->command latency "
              f"p50 {st.get('latency_p50_ms')} ms, p99 {st.get('latency_p99_ms')} ms; "
              f"late ticks {st.get('late_ticks')}", file=sys.stderr)
    if launcher.stop_reason not in (None, "done", "signal"):
        print(f"swarm up: stopped: {launcher.stop_reason}", file=sys.stderr)
    if args.record:
        print(f"swarm up: recording in {args.record} (wall time {wall:.1f} s)", file=sys.stderr)
    return code
