"""`swarm` command line: argument parsing only, dispatching to each module's main.

Exit codes: 0 done, 2 bad input (one line naming the field), 1 failure.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from swarm import __version__
from swarm.errors import InputError
from swarm.topics import DEFAULT_ENDPOINT


def _connect(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", metavar="ENDPOINT", default=DEFAULT_ENDPOINT,
                   help=f"Zenoh router to join (default {DEFAULT_ENDPOINT})")
    p.add_argument("--prefix", default="swarm", help="key prefix of the swarm (default swarm)")


def _plugin(p: argparse.ArgumentParser) -> None:
    p.add_argument("--plugin", metavar="MODULE", action="append",
                   help="use the formations, terms and platforms of this importable module, "
                        "besides the installed plugins (repeatable; the processes started get "
                        "it too, through SWARM_PLUGINS; docs/extending.md)")


def _cluster(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cluster", metavar="ADDRESS",
                   help="run each run as a task on this Dask distributed scheduler "
                        "(tcp://HOST:PORT; `dask scheduler` there, `dask worker ADDRESS` on "
                        "each host), or local:N for N worker processes here; --jobs is then "
                        "the workers' business. Needs pip install 'swarm[cluster]' "
                        "(docs/multi-host.md)")
    p.add_argument("--fetch-recordings", action="store_true",
                   help="with --cluster: send each run's recording back from its worker and "
                        "write it here (by default it stays under the out folder on the worker)")


def _run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--clock", choices=("realtime", "lockstep"), help="world clock")
    p.add_argument("--seed", type=int, help="seed of every random generator")
    p.add_argument("--sensing", choices=("radio", "vision"), help="how followers locate leaders")
    p.add_argument("--duration", type=float, help="simulated seconds to run (default: forever)")
    p.add_argument("--dt", type=float, help="cycle time in seconds (default 0.02)")
    p.add_argument("--robot", help="platform: paper-sim, khepera, gusmao, or a plugin's")
    p.add_argument("--assign", choices=("auto", "fixed"),
                   help="auto: followers take the slots nearest them, at the start, when "
                        "stalled and at a switch (a scenario's default); fixed: the ids keep "
                        "the rows as written (the default of --n/--formation, whose line "
                        "start is laid out slot by slot already)")
    p.add_argument("--radio-outages", metavar="T0-T1,...",
                   help="sim-time windows in which every radio broadcast is lost (a "
                        "scenario's radio.outages; `swarm chaos` draws them)")


def _scenario_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scenario", metavar="FILE",
                   help="scenario TOML file, or the name of a shipped one (hexagon-random; "
                        "`swarm scenario list` lists them)")
    p.add_argument("--n", type=int, help="number of robots (default 6; a scenario sets its own): "
                   "up to 500, a process each, or 2000 with --engine inproc")
    p.add_argument("--formation", metavar="NAME|FILE.toml",
                   help="preset or generator name (default hexagon; `swarm formation list`), "
                        "or a formation file (rows = [[leader, dpsi, l], ...], as `swarm "
                        "formation set` takes; as many robots as rows)")
    _plugin(p)


class _Skip:
    """Stands for the parser of a command other than the one being run: takes every
    argument and subparser and keeps none (see build_parser's `command`)."""

    def __getattr__(self, name):
        return lambda *a, **k: self


class _Only:
    """The subparsers of build_parser(command): only that command's parser is real."""

    def __init__(self, sub, command: str):
        self.sub, self.command = sub, command

    def add_parser(self, name, **kw):
        return self.sub.add_parser(name, **kw) if name == self.command else _Skip()


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The whole command line; with `command`, the parser of that one command alone (what
    `main` runs it with): every process of a run (a robot each) starts through here, and
    the other commands' arguments, help and imports are memory it would carry for nothing.
    Parsing a command line of that command gives the same result either way."""
    ap = argparse.ArgumentParser(
        prog="swarm",
        description="Attractor-dynamics formation control (Monteiro & Bicho 2010) as a "
                    "distributed swarm of robot processes on Eclipse Zenoh.")
    ap.add_argument("--version", action="version", version=f"swarm {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)
    if command is not None:
        sub = _Only(sub, command)

    up = sub.add_parser("up", help="run a whole swarm: router, world, robots, supervisor",
                        description="Start an embedded Zenoh router, the world, N robot "
                                    "processes and the supervisor; show progress; stop all "
                                    "cleanly on Ctrl-C, SIGTERM or the end of --duration.")
    _scenario_args(up)
    up.add_argument("--record", metavar="FILE.mcap", help="record every sample to MCAP")
    up.add_argument("--on-failure", choices=("keep", "reassign", "reshape"),
                    help="re-planning when a robot fails (default reassign)")
    up.add_argument("--listen", metavar="ENDPOINT", default=DEFAULT_ENDPOINT,
                    help=f"where the embedded router listens (default {DEFAULT_ENDPOINT})")
    up.add_argument("--connect", metavar="ENDPOINT",
                    help="join an existing router instead of starting one")
    up.add_argument("--prefix", default="swarm", help="key prefix of the swarm")
    up.add_argument("--secure", action="store_true",
                    help="lock the bus down: the router takes only this run's credentials "
                         "(made fresh, owner-only files) and lets each process publish only "
                         "its own keys (docs/reliability.md)")
    up.add_argument("--secure-dir", metavar="DIR",
                    help="with --connect: join a router started with `swarm router "
                         "--secure-dir`, the world, supervisor and launcher logging in with "
                         "DIR's world.cred, supervisor.cred and monitor.cred")
    up.add_argument("--no-robots", action="store_true",
                    help="with --connect: start no robots; wait for the scenario's robots to "
                         "join from other hosts (`swarm robots`), then start the world")
    up.add_argument("--engine", choices=("distributed", "inproc"), default="distributed",
                    help="distributed (default): every robot, the world and the supervisor "
                         "their own process on Zenoh; inproc: the same code stepped in this "
                         "one process, lockstep only, its truth byte for byte a lockstep "
                         "run's, much faster (its recording lacks the per-tick sensors, "
                         "commands and pose broadcasts)")
    up.add_argument("--robots-per-process", type=int, metavar="K",
                    help="run K robots in each robot process and Zenoh session (default 1: "
                         "one process a robot); each keeps its own keys and token")
    up.add_argument("--restart-supervisor", action="store_true",
                    help="start the supervisor again when it dies: it takes the swarm over "
                         "(S, version, epoch) and records into the next segment of --record "
                         "(FILE.seg2.mcap, ...; `swarm report|recover FILE` read them all)")
    up.add_argument("--quiet", action="store_true", help="no progress line")
    up.add_argument("--view", action="store_true", help="also serve the live view (swarm view)")
    up.add_argument("--view-port", type=int, default=8080, metavar="PORT",
                    help="port of the live view (default 8080)")
    up.add_argument("--foxglove", action="store_true",
                    help="also serve the run to the Foxglove app (swarm foxglove)")
    up.add_argument("--foxglove-port", type=int, default=8765, metavar="PORT",
                    help="port of the Foxglove WebSocket server (default 8765)")
    _run_args(up)

    ro = sub.add_parser("router", help="run the swarm's Zenoh router alone (for several hosts)",
                        description="The router `swarm up` starts, on its own: prints where "
                                    "it listens and each swarm process joining or leaving; "
                                    "Ctrl-C or SIGTERM stops it; exit 2 if an endpoint is "
                                    "bad or busy (docs/multi-host.md).")
    ro.add_argument("--listen", metavar="ENDPOINT", action="append",
                    help=f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT}; "
                         "tcp/0.0.0.0:7447 for every interface)")
    ro.add_argument("--connect", metavar="ENDPOINT", action="append",
                    help="another swarm router to join, repeatable: a mesh of routers "
                         "(each host's processes join the nearest)")
    ro.add_argument("--secure-dir", metavar="DIR",
                    help="lock the bus down with DIR's users.txt and acl.json (made, with "
                         "one credentials file per process, if absent: needs --ids)")
    ro.add_argument("--ids", metavar="IDS",
                    help="robots of the run (1-6 or 1-3,7) for the credentials --secure-dir makes")
    ro.add_argument("--clock", choices=("realtime", "lockstep"),
                    help="queue settings of the run's clock (realtime: wait longer before "
                         "dropping a sample)")
    ro.add_argument("--lease-ms", type=int, default=1000,
                    help="lease announced to clients (default 1000)")
    ro.add_argument("--prefix", default="swarm", help="key prefix of the swarm")
    ro.add_argument("--quiet", action="store_true", help="no line per process joining/leaving")

    rs = sub.add_parser("robots", help="run some robots of a run on this host, supervised",
                        description="Start the robot processes IDS of the scenario, show "
                                    "which run and which died; stop them all on Ctrl-C, "
                                    "SIGTERM or the end of the run (docs/multi-host.md).")
    rs.add_argument("--ids", required=True, metavar="IDS", help="robot ids: 1-3,7")
    _scenario_args(rs)
    _run_args(rs)
    _connect(rs)
    rs.add_argument("--secure-dir", metavar="DIR",
                    help="robot I logs in with DIR/robot-I.cred (a secured router)")
    rs.add_argument("--per-process", type=int, metavar="K",
                    help="K robots in each process and Zenoh session (default 1)")
    rs.add_argument("--quiet", action="store_true", help="no progress line")

    w = sub.add_parser("world", help="run the world process alone (for several hosts)")
    _scenario_args(w)
    _run_args(w)
    _connect(w)

    r = sub.add_parser("robot", help="run one robot process alone (for several hosts), or a "
                                     "host of several robots in one process (--ids)")
    which = r.add_mutually_exclusive_group(required=True)
    which.add_argument("--id", type=int, help="robot id (1..N)")
    which.add_argument("--ids", metavar="IDS",
                       help="robot ids (1-3,7): these robots in this one process and Zenoh "
                            "session, each with its own keys, token and subscriptions")
    r.add_argument("--at", action="append", metavar="ID=X,Y,PHI",
                   help="start dead reckoning from this pose, not the scenario's start (a "
                        "robot rejoining a running swarm; repeatable)")
    _scenario_args(r)
    _run_args(r)
    _connect(r)

    s = sub.add_parser("supervisor", help="run the supervisor process alone")
    _scenario_args(s)
    s.add_argument("--record", metavar="FILE.mcap")
    s.add_argument("--on-failure", choices=("keep", "reassign", "reshape"))
    s.add_argument("--state", metavar="FILE",
                   help="keep the S in force, its version and epoch in FILE; a supervisor "
                        "started with a FILE left by one that died takes the swarm over "
                        "from it (the same S, the next version, the same epoch)")
    _run_args(s)
    _connect(s)

    f = sub.add_parser("formation", help="describe formation matrices, or push one to a swarm")
    fsub = f.add_subparsers(dest="action", metavar="ACTION", required=True)
    show = fsub.add_parser("show", help="rows and slot positions of a matrix")
    show.add_argument("spec", metavar="NAME|FILE", help="preset, generator (wedge-5) or TOML file")
    show.add_argument("--n", type=int, help="size for a generator name")
    show.add_argument("--json", action="store_true", help="machine-readable output")
    _plugin(show)
    _plugin(fsub.add_parser("list", help="list presets and generators (the plugins' too)"))
    fset = fsub.add_parser("set", help="push a new S to a running swarm")
    fset.add_argument("spec", metavar="NAME|FILE")
    fset.add_argument("--team", type=int, default=1, help="team number (default 1)")
    _connect(fset)

    scn = sub.add_parser("scenario", help="list the shipped scenarios; validate scenario files")
    ssub = scn.add_subparsers(dest="action", metavar="ACTION", required=True)
    lst = ssub.add_parser(
        "list", help="the worked scenarios shipped with swarm, each runnable by its name",
        description="List the scenarios shipped inside the package (the paper's experiments "
                    "and worked examples): name, team size and what each shows. Run one with "
                    "`swarm up --scenario NAME`; copy its file (--json gives the path) to "
                    "write your own.")
    lst.add_argument("--json", action="store_true", help="every field, and each file's path")
    chk = ssub.add_parser(
        "check", help="validate scenario files and summarise them",
        description="Load each scenario as `swarm up --scenario` would, every field checked "
                    "(obstacles, start poses and their bodies, targets, events, radio, "
                    "params), without starting any process. Prints a summary of each valid "
                    "file (teams, formations and robots, obstacles, events, duration, clock) "
                    "on stdout, or one line naming the bad field on stderr. Exit 0 if all "
                    "are valid, 2 if any is not.")
    chk.add_argument("files", nargs="+", metavar="FILE", help="scenario TOML file(s)")
    chk.add_argument("--json", action="store_true",
                     help="the summary as JSON (a list when several files are given)")
    chk.add_argument("--seed", type=int,
                     help="check with this seed instead of the file's (random starts differ)")
    chk.add_argument("--robot", help="check with this platform's body instead of the file's")
    _plugin(chk)

    for name, what in (("kill", "make robot ID fail as a crashed process does"),
                       ("stop", "make robot ID halt but stay alive"),
                       ("resume", "let a stopped robot ID move again")):
        k = sub.add_parser(name, help=what, description=what[0].upper() + what[1:] + ".")
        k.add_argument("id", type=int, metavar="ID",
                       help="the robot's id, as `swarm status` lists it (the lead robot too)")
        if name == "kill":
            k.add_argument("--remove", action="store_true",
                           help="also take its body out of the arena (by default it stays "
                                "where it stopped, an obstacle)")
        _connect(k)
    st = sub.add_parser("status", help="each robot: alive, leader, row, errors")
    st.add_argument("--json", action="store_true")
    _connect(st)

    rp = sub.add_parser("replay", help="republish a recording on the bus, like ros2 bag play")
    rp.add_argument("file", metavar="FILE.mcap")
    rp.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    rp.add_argument("--loop", action="store_true", help="start again at the end")
    rp.add_argument("--start-offset", type=float, default=0.0, metavar="S",
                    help="skip the first S seconds")
    rp.add_argument("--duration", type=float, metavar="S", help="play only S seconds")
    rp.add_argument("--topics", metavar="PATTERN", action="append",
                    help="key expression(s) to play, e.g. 'swarm/robot/*/pose' (default all)")
    rp.add_argument("--exclude", metavar="PATTERN", action="append", help="key expression(s) to skip")
    rp.add_argument("--quiet", action="store_true", help="no progress bar")
    _connect(rp)

    pl = sub.add_parser("plot", help="figures in the manner of the paper (PNG)")
    pl.add_argument("file", metavar="FILE.mcap")
    pl.add_argument("--out", metavar="DIR", default="plots", help="output folder (default plots)")
    pl.add_argument("--robot", type=int, help="robot for the attractor figure (default: last)")
    pl.add_argument("--every", type=float, default=5.0,
                    help="seconds between robot bodies drawn on the trajectories (default 5)")

    vw = sub.add_parser("view", help="watch the swarm (or a recording) in a web browser",
                        description="Serve a page showing the swarm live (or a recording "
                                    "played with play, pause, seek and speed), with buttons "
                                    "for the supervisor commands.")
    vw.add_argument("file", metavar="FILE.mcap", nargs="?",
                    help="play this recording instead of watching a running swarm")
    vw.add_argument("--port", type=int, default=8080, help="HTTP port (default 8080; 0: any free)")
    vw.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    vw.add_argument("--no-browser", action="store_true", help="do not open a browser")
    _plugin(vw)
    _connect(vw)

    fx = sub.add_parser(
        "foxglove", help="serve the swarm (or a recording) live to the Foxglove app",
        description="Serve a running swarm, or play a recording, over the Foxglove WebSocket "
                    "protocol, with the channels of a recording: /viz/scene (the arena, "
                    "foxglove.SceneUpdate), /viz/metrics (formation errors), and the swarm's "
                    "keys (truth, S, events, each robot's state) as JSON. In Foxglove: Open "
                    "connection > Foxglove WebSocket > ws://HOST:PORT (docs/foxglove.md).")
    fx.add_argument("file", metavar="FILE.mcap", nargs="?",
                    help="play this recording instead of serving a running swarm")
    fx.add_argument("--port", type=int, default=8765,
                    help="WebSocket port (default 8765, Foxglove's default; 0: any free)")
    fx.add_argument("--host", default="127.0.0.1",
                    help="address to serve on (default 127.0.0.1; 0.0.0.0 for other hosts)")
    fx.add_argument("--connect", metavar="ENDPOINT",
                    help=f"Zenoh router of the swarm (default {DEFAULT_ENDPOINT})")
    fx.add_argument("--prefix", default="swarm", help="key prefix of the swarm (default swarm)")
    fx.add_argument("--rate", type=float, default=1.0,
                    help="recording: speed factor on simulated time (default 1)")
    fx.add_argument("--loop", action="store_true", help="recording: start again at the end")
    fx.add_argument("--everything", action="store_true",
                    help="also serve the 50 Hz per-robot sensors, commands and poses")
    fx.add_argument("--quiet", action="store_true", help="no status line")
    fx.add_argument("--layout", metavar="FILE.json",
                    help="write a layout for Foxglove's app (arena, formation errors, speeds, "
                         "events; Layouts > Import from file) and exit; with --prefix")
    fx.add_argument("--robots", type=int, default=6,
                    help="--layout: plot the speeds of robots 1..N (default 6)")
    fx.add_argument("--teams", type=int, default=1,
                    help="--layout: plot the errors of teams 1..N (default 1)")

    rep = sub.add_parser("report", help="metrics of a recording")
    rep.add_argument("file", metavar="FILE.mcap")
    rep.add_argument("--json", action="store_true")

    rpr = sub.add_parser("reproduce", help="run the paper's experiments and write REPORT.md",
                         description="Run every experiment of the paper's Sect. 5 (scenarios/) "
                                     "in lockstep and write DIR/REPORT.md with figures and "
                                     "metrics beside the paper's claims. Runs go through "
                                     "`swarm sweep`'s machinery, each in one process (--engine "
                                     "inproc, byte for byte a lockstep swarm) where the "
                                     "experiment allows, else as a `swarm up`.")
    rpr.add_argument("--out", metavar="DIR", default="reproduction", help="output folder")
    rpr.add_argument("--only", nargs="+", metavar="NAME", help="only these experiments")
    rpr.add_argument("--quick", action="store_true", help="3 s of each, one seed (a smoke test)")
    rpr.add_argument("--seeds", type=int, metavar="K",
                     help="K seeds of every experiment: the scenario's seed and the K - 1 after "
                          "it (default: each experiment's own seeds)")
    rpr.add_argument("--jobs", type=int, default=2, metavar="J",
                     help="runs at a time (default 2; results do not depend on it)")
    _cluster(rpr)

    sw = sub.add_parser(
        "sweep", help="run a grid of seeds x scenario values; CSV, JSON and figures",
        description="Run a scenario over seeds and values of its fields (a grid), every core "
                    "busy, with a progress bar; Ctrl-C stops it, keeping what finished. Each "
                    "run is recorded and analysed as `swarm report` does. Writes DIR/runs.csv "
                    "(a row per run: seed, values, formed, time to formation, errors at the "
                    "end and over the last 10 s, closest approach, collisions, failures, wall "
                    "time), DIR/summary.json and a figure per swept field (success rate and "
                    "time to formation against its values).")
    _scenario_args(sw)
    sw.add_argument("--duration", type=float, metavar="S",
                    help="simulated seconds of each run (default: the scenario's)")
    sw.add_argument("--seeds", required=True, metavar="A-B",
                    help="seeds to run: A-B, K, or a list A,B,C")
    sw.add_argument("--set", action="append", metavar="KEY=V1,V2",
                    help="a scenario field and its values, repeatable (the grid is every "
                         "combination): params.t_delta=1.5,4.0, team[1].start.spacing=1,1.5, "
                         "dt=0.01,0.02; values as in TOML, each checked as in a scenario file")
    sw.add_argument("--engine", choices=("inproc", "distributed"), default="inproc",
                    help="inproc (default): each run in one process, byte for byte a lockstep "
                         "run; distributed: each run a whole `swarm up`")
    sw.add_argument("--jobs", type=int, metavar="J",
                    help="runs at a time (default: every core)")
    _cluster(sw)
    sw.add_argument("--out", required=True, metavar="DIR",
                    help="folder for runs.csv, summary.json, the figures and the recordings")

    ga = sub.add_parser(
        "gauntlet", help="many generated scenarios, one set of defaults: pass rates per family",
        description="Draw one scenario per seed and family (random starts, posts, live "
                    "switches, failures, crossing teams, Kheperas, vision, radio loss), run "
                    "each in one process and judge it as `swarm report` does: passed when "
                    "every team's last S is formed and holds to the end, with no collision. "
                    "Writes DIR/REPORT.md, DIR/gauntlet.json, DIR/runs.csv and every scenario "
                    "file (DIR/scenarios/, each rerunnable with `swarm up --scenario`).")
    ga.add_argument("--seeds", required=True, metavar="A-B",
                    help="seeds to draw: A-B, K, or a list A,B,C")
    ga.add_argument("--families", nargs="+", metavar="F",
                    help="only these families (default: all: random-start posts switch failure "
                         "crossing khepera vision radio-loss)")
    ga.add_argument("--jobs", type=int, metavar="J", help="runs at a time (default: every core)")
    ga.add_argument("--set", action="append", metavar="KEY=V",
                    help="a scenario field put into every draw, repeatable (to try other "
                         "defaults: params.track=0.5); the report names it")
    _cluster(ga)
    ga.add_argument("--keep-recordings", action="store_true",
                    help="keep every run's recording (default: the failed runs' only)")
    ga.add_argument("--out", required=True, metavar="DIR", help="output folder")

    bench = sub.add_parser("bench", help="benchmarks: lockstep throughput, realtime "
                           "latency, floors, micro, recorder (docs/performance.md)",
                           description="Measure the swarm on this machine; print a table "
                                       "and write JSON.")
    if not isinstance(bench, _Skip):
        from tools.bench import add_arguments as bench_arguments

        bench_arguments(bench)

    ch = sub.add_parser(
        "chaos", help="a realtime swarm under a schedule of faults; a report of each",
        description="Run a realtime swarm (as swarm up, the supervisor restarted when it dies) "
                    "and inject faults: one every --every from a seed, or those of a "
                    "--schedule file. Killed robots come back as new processes. Writes "
                    "OUT/chaos.json, OUT/chaos.md and OUT/chaos.png (faults against the "
                    "formation error) and the recording OUT/run.mcap (and its segments). Exit 0 "
                    "when every fault was detected and recovered from, the recording lost "
                    "nothing a fault does not explain and no process was left behind.")
    _scenario_args(ch)
    _run_args(ch)
    ch.add_argument("--every", default="10s", metavar="T",
                    help="time between two faults drawn from --seed (default 10s)")
    ch.add_argument("--faults", default="kill,freeze,resume,host-kill,supervisor,router,"
                    "radio-burst,link-cut,junk,foreign-s", metavar="KINDS",
                    help="kinds to draw, comma-separated (default all: kill, freeze, resume, "
                         "host-kill, supervisor, router, radio-burst, link-cut, junk, foreign-s)")
    ch.add_argument("--schedule", metavar="FILE",
                    help="the faults from a file instead: a line 'T KIND' each (T in s), or JSON "
                         "[{\"at\": T, \"kind\": K}, ...]")
    ch.add_argument("--on-failure", choices=("keep", "reassign", "reshape"),
                    help="re-planning when a robot fails (default reassign)")
    ch.add_argument("--listen", metavar="ENDPOINT", default=DEFAULT_ENDPOINT,
                    help=f"where the router listens (default {DEFAULT_ENDPOINT})")
    ch.add_argument("--prefix", default="swarm", help="key prefix of the swarm")
    ch.add_argument("--quiet", action="store_true", help="no progress line")
    ch.add_argument("--out", required=True, metavar="DIR", help="folder for the report and recording")

    rec = sub.add_parser("recover", help="rewrite a truncated recording as a valid indexed file")
    rec.add_argument("file", metavar="IN.mcap")
    rec.add_argument("-o", "--output", metavar="OUT.mcap", required=True)
    return ap


# command -> "module:function", imported lazily so that `swarm formation list` stays fast
COMMANDS = {
    "up": "swarm.cli.launch:main",
    "router": "swarm.cli.router:main",
    "robots": "swarm.cli.robots:main",
    "world": "world.world:main",
    "robot": "agents.host:main",
    "supervisor": "swarm.supervisor.supervisor:main",
    "formation": "swarm.cli.formation:main",
    "scenario": "swarm.cli.scenario:main",
    "kill": "swarm.cli.control:main",
    "stop": "swarm.cli.control:main",
    "resume": "swarm.cli.control:main",
    "status": "swarm.cli.control:main",
    "replay": "tools.replay:main",
    "view": "swarm.view.server:main",
    "foxglove": "swarm.view.foxglove:main",
    "plot": "tools.plot:main",
    "report": "tools.report:main",
    "recover": "tools.recover:main",
    "chaos": "swarm.cli.chaos:main",
    "reproduce": "tools.reproduce:main",
    "sweep": "tools.sweep:main",
    "gauntlet": "tools.gauntlet:main",
    "bench": "tools.bench:main",
}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    # a command named first: only its parser (a robot process need not build 23 others)
    args = build_parser(argv[0] if argv and argv[0] in COMMANDS else None).parse_args(argv)
    modname, func = COMMANDS[args.command].split(":")
    try:
        if hasattr(args, "cluster"):  # before any run: a bad address, or no extra, is exit 2
            from tools.cluster import check

            check(args.cluster, args.fetch_recordings)
        if getattr(args, "plugin", None):
            from swarm import plugins

            plugins.use(args.plugin)
            plugins.check_modules()
        return int(getattr(importlib.import_module(modname), func)(args) or 0)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # `swarm ... | head`: the reader has all it wanted
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except InputError as e:
        print(f"swarm {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
