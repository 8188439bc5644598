"""Reading recordings: every reader in the project goes through here.

A file whose recorder was killed has no summary section and may end mid-chunk. It is read
record by record (the streaming reader, chunk CRCs checked) up to its last complete chunk
instead of failing; `ReadEnd` tells the caller how the read ended.
Key filters are Zenoh key expressions: `*` is one chunk, `**` any number of chunks.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from mcap import records as mr
from mcap.stream_reader import StreamReader

from swarm import formation as fm
from swarm import messages as m
from swarm import run_seal
from swarm.errors import InputError

MAGIC = b"\x89MCAP0\r\n"
VIZ_KEYS = "/viz/**"  # derived Foxglove channels: not samples of the bus


def check_file(path: str | Path) -> Path:
    """The path, if it names a readable MCAP file; InputError (one line) otherwise."""
    p = Path(path)
    try:
        with open(p, "rb") as f:
            head = f.read(len(MAGIC))
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a directory, not an MCAP file") from None
    except OSError as e:
        raise InputError(f"{p}: cannot read ({e.strerror})") from None
    if head != MAGIC:
        raise InputError(f"{p}: not an MCAP file (no MCAP magic at its start)")
    return p


# --- key expressions -----------------------------------------------------------------------


def key_matches(pattern: str, key: str) -> bool:
    """Zenoh-style match: `*` one chunk, `**` zero or more chunks, `$*` inside a chunk."""
    return _match(pattern.split("/"), key.split("/"))


def _match(p: list[str], k: list[str]) -> bool:
    if not p:
        return not k
    if p[0] == "**":
        return any(_match(p[1:], k[i:]) for i in range(len(k) + 1))
    if not k:
        return False
    head = p[0] == "*" or p[0] == k[0] or ("$*" in p[0] and fnmatch.fnmatchcase(
        k[0], p[0].replace("$*", "*")))
    return head and _match(p[1:], k[1:])


def key_filter(keys: Iterable[str] | None = None, exclude: Iterable[str] | None = None):
    """A predicate on keys: any of `keys` (all when None) and none of `exclude`."""
    want, drop = (None if keys is None else list(keys)), list(exclude or ())

    def keep(key: str) -> bool:
        return ((want is None or any(key_matches(p, key) for p in want))
                and not any(key_matches(p, key) for p in drop))
    return keep


# --- records and samples -------------------------------------------------------------------


@dataclass
class ReadEnd:
    """How a read ended: `complete` once the footer was read, else `error` says why."""

    complete: bool = False
    error: str | None = None


def records(path: str | Path, end: ReadEnd | None = None) -> Iterator[mr.McapRecord]:
    """Every record in file order, chunks opened (their CRCs checked). A record cut off, or a
    chunk that fails its CRC, ends the iteration quietly; `end` records what happened."""
    end = end if end is not None else ReadEnd()
    with open(check_file(path), "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=1 << 30)
        try:
            for rec in reader.records:
                if isinstance(rec, mr.Footer):
                    end.complete = True
                yield rec
        except Exception as e:  # noqa: BLE001 - a cut-off file fails in many ways
            end.error = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__


@dataclass(frozen=True)
class Sample:
    key: str
    log_time: int  # ns
    data: bytes
    encoding: str
    publish_time: int = 0
    sequence: int = 0


def samples(path: str | Path, keys: list[str] | None = None, exclude: list[str] | None = None,
            end: ReadEnd | None = None) -> Iterator[Sample]:
    """Samples in file order (the order they were recorded), optionally only the keys that
    match `keys` and none of `exclude` (key expressions). Stops quietly at a truncated end."""
    keep = key_filter(keys, exclude)
    channels: dict[int, tuple[mr.Channel, bool]] = {}
    for rec in records(path, end):
        if isinstance(rec, mr.Channel):
            channels[rec.id] = (rec, keep(rec.topic))
        elif isinstance(rec, mr.Message):
            ch, wanted = channels.get(rec.channel_id, (None, False))
            if wanted:
                yield Sample(ch.topic, rec.log_time, rec.data, ch.message_encoding,
                             rec.publish_time, rec.sequence)


# --- segments: one run recorded by several supervisors in turn --------------------------------


def segment_path(path: str | Path, k: int) -> Path:
    """Segment k (from 1) of a recording: FILE.mcap, then FILE.seg2.mcap, FILE.seg3.mcap..."""
    p = Path(path)
    return p if k == 1 else p.with_name(f"{p.stem}.seg{k}{p.suffix}")


def segments(path: str | Path) -> list[Path]:
    """The files of one run: FILE and the segments after it that exist (a supervisor
    restarted under `swarm up --restart-supervisor` records into the next one)."""
    out, k = [check_file(path)], 2
    while segment_path(path, k).exists():
        out.append(check_file(segment_path(path, k)))
        k += 1
    return out


def is_complete(path: str | Path) -> bool:
    """True if the file reads to its footer (the recorder closed it)."""
    end = ReadEnd()
    for _ in records(path, end):
        pass
    return end.complete


# --- the decoded run -----------------------------------------------------------------------

TICKED = ("/cmd", "/state", "/sensors", "/pose")  # per-robot families whose samples carry a tick


@dataclass
class Run:
    """The parts of a recording the analysis tools need, decoded."""

    truth: list[m.Truth]
    formations: list[tuple[float, m.FormationMsg]]  # (sim time it arrived, S)
    events: list[m.Event]
    states: dict[int, list[m.State]]
    info: m.WorldInfo | None
    counts: dict[str, int]
    bad: int
    event_wall: list[int] = field(default_factory=list)  # log time (ns) of each event
    ticks: dict[str, list[int]] = field(default_factory=dict)  # key -> ticks, per-robot keys
    wall: tuple[int, int] = (0, 0)  # log time (ns) of the first and last sample
    end: ReadEnd = field(default_factory=ReadEnd)
    formation_from: list[int] = field(default_factory=list)  # truth samples recorded before each S
    foreign: int = 0  # S on the formation key that no supervisor of the run issued (dropped)
    # (file, how its read ended) of each segment read (segments()), the last one's in `end`
    segment_ends: list[tuple[str, ReadEnd]] = field(default_factory=list)

    def in_force(self) -> list[tuple[float, m.FormationMsg]]:
        """(first sim time it governs, S), by version. An S recorded after truth tick k is in
        force from tick k + 1, as it is for the robots (and for the live /viz/metrics)."""
        out = []
        for (at, f), n in zip(self.formations, self.formation_from, strict=True):
            out.append((self.truth[n].t if n < len(self.truth) else at + 1e-6, f))
        return sorted(out, key=lambda x: (x[1].version, x[0]))

    def formation_at(self, t: float) -> m.FormationMsg | None:
        cur = None
        for ft, f in self.formations:
            if ft <= t + 1e-9 and (cur is None or f.version > cur.version):
                cur = f
        return cur

    @property
    def run_over_at(self) -> float:
        """Sim time at which the world reported its end."""
        return next((e.t for e in self.events if self.ends_run(e)), math.inf)

    def ends_run(self, e: m.Event) -> bool:
        """The closing report of this run's world (under its seal: swarm/run_seal.py)."""
        return run_seal.opens(self.info.seal if self.info is not None else None, e)

    def live_events(self) -> list[tuple[m.Event, int]]:
        """(event, log time) of the run proper: those recorded before the world's end report
        (the robots lost after it are being shut down, not failing)."""
        end = next((i for i, e in enumerate(self.events) if self.ends_run(e)), len(self.events))
        return list(zip(self.events[:end], self.event_wall[:end], strict=True))


def _all_samples(run: Run, path: str | Path) -> Iterator[Sample]:
    """The samples of every segment of the run, in order (each file's own end kept)."""
    for seg in segments(path):
        end = ReadEnd()
        yield from samples(seg, exclude=[VIZ_KEYS], end=end)
        run.segment_ends.append((str(seg), end))
        run.end = end


def load(path: str | Path, with_states: bool = True) -> Run:
    """The whole run recorded at `path`, every segment of it (segments())."""
    run = Run([], [], [], {}, None, {}, 0)
    sim_t = 0.0
    first = last = None
    for s in _all_samples(run, path):
        run.counts[s.key] = run.counts.get(s.key, 0) + 1
        first = s.log_time if first is None else first
        last = s.log_time
        try:
            if s.key.endswith("world/truth"):
                tr = m.Truth.from_wire(s.data)
                run.truth.append(tr)
                sim_t = tr.t
            elif s.key.endswith("/formation"):
                run.formations.append((sim_t, m.FormationMsg.from_wire(s.data)))
                run.formation_from.append(len(run.truth))
            elif s.key.endswith("/event"):
                run.events.append(m.Event.from_wire(s.data))
                run.event_wall.append(s.log_time)
            elif s.key.endswith("world/info"):
                run.info = run.info or m.WorldInfo.from_wire(s.data)  # the arena at the start
            elif s.key.endswith(TICKED):
                if with_states and s.key.endswith("/state"):
                    st = m.State.from_wire(s.data)
                    run.states.setdefault(int(s.key.split("/")[-2]), []).append(st)
                    tick = st.tick
                else:
                    tick = m.unpack(s.data)["tick"]
                run.ticks.setdefault(s.key, []).append(int(tick))
        except (m.DecodeError, ValueError, KeyError, TypeError):
            run.bad += 1
    run.truth.sort(key=lambda x: x.tick)
    run.wall = (first or 0, last or 0)
    _only_issued(run)
    return run


def _only_issued(run: Run) -> None:
    """Keep the S the swarm's supervisors issued: each names its (epoch, version) in a
    `formation` event. Anything else on the formation key (an outsider's S, junk that decodes)
    never governed the robots, so the analysis must not judge the run against it; it is
    counted as `foreign`. Recordings from before epochs keep every S."""
    issued = {(e.info.get("epoch"), e.info.get("version")) for e in run.events
              if e.kind == "formation" and "epoch" in e.info}
    if not issued:
        return
    keep = [i for i, (_, f) in enumerate(run.formations) if (f.epoch, f.version) in issued]
    run.foreign = len(run.formations) - len(keep)
    run.formations = [run.formations[i] for i in keep]
    run.formation_from = [run.formation_from[i] for i in keep]


def team_formations(msg: m.FormationMsg) -> list[fm.Formation]:
    out = []
    for team in msg.teams:
        try:
            out.append(fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()},
                                    team.get("name") or "custom"))
        except fm.FormationError:
            continue
    return out


@dataclass
class Series:
    """One team over the run, tick by tick, against the S in force at each tick."""

    t: np.ndarray  # s, sim time
    error: np.ndarray  # m, formation error (36); nan where undefined
    spacing: np.ndarray  # m, desired inter-robot distance of the S in force
    version: np.ndarray  # version of the S in force
    pos: dict[int, np.ndarray]  # robot id -> position error (34), nan when not in S
    # every follower within 10 % of its own row's distance of its slot (formation.team_good)
    good: np.ndarray | None = None
    # ... and the shape whole (formation.shape_good): what "formed" means
    formed: np.ndarray | None = None

    @property
    def relative(self) -> np.ndarray:
        return self.error / self.spacing


def team_series(run: Run, team: int = 0) -> Series:
    """Formation and position errors of team `team` (index into S's teams) at every tick."""
    by_time = sorted(run.in_force(), key=lambda x: x[0])
    robots = sorted({r for _, f in by_time if team < len(f.teams) for r in f.teams[team]["rows"]})
    ts, es, sp, ver, good, formed = [], [], [], [], [], []
    pos: dict[int, list[float]] = {r: [] for r in robots}
    fi, cur, teams = 0, None, []
    for tr in run.truth:
        while fi < len(by_time) and by_time[fi][0] <= tr.t + 1e-9:
            if cur is None or by_time[fi][1].version > cur.version:
                cur = by_time[fi][1]
                teams = team_formations(cur)
            fi += 1
        if cur is None or team >= len(teams):
            continue
        f = teams[team]
        pe = fm.position_errors(f, tr.robots)
        ts.append(tr.t)
        es.append(sum(pe.values()) / len(pe) if pe else math.nan)
        sp.append(f.spacing() or math.nan)
        ver.append(cur.version)
        good.append(fm.team_good(f, tr.robots))
        formed.append(good[-1] and fm.shape_good(f, tr.robots))
        for r in robots:
            pos[r].append(pe.get(r, math.nan))
    return Series(np.array(ts), np.array(es), np.array(sp), np.array(ver, dtype=int),
                  {r: np.array(v) for r, v in pos.items()}, np.array(good, dtype=bool),
                  np.array(formed, dtype=bool))


def team_count(run: Run) -> int:
    return max((len(f.teams) for _, f in run.formations), default=0)


def error_series(run: Run, team: int = 0) -> tuple[list[float], list[float]]:
    """(times, formation error (36)) of one team, against the S in force at each tick."""
    s = team_series(run, team)
    return s.t.tolist(), s.error.tolist()
