"""Reading recordings: every reader in the project goes through here.

A file whose recorder was killed has no summary section and may end mid-chunk; it is read
with the non-seeking reader up to its last complete chunk instead of failing.
"""

from __future__ import annotations

import fnmatch
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader

from swarm import formation as fm
from swarm import messages as m


@dataclass(frozen=True)
class Sample:
    key: str
    log_time: int  # ns
    data: bytes
    encoding: str


def samples(path: str | Path, keys: list[str] | None = None) -> Iterator[Sample]:
    """Samples in file order (the order they were recorded), optionally only some keys
    (fnmatch patterns, e.g. "swarm/robot/*/state"). Stops quietly at a truncated end."""
    want = None if keys is None else list(keys)

    def keep(topic: str) -> bool:
        return want is None or any(fnmatch.fnmatchcase(topic, k) for k in want)

    with open(path, "rb") as f:
        try:
            reader = NonSeekingReader(f, record_size_limit=None)
            for _schema, channel, message in reader.iter_messages():
                if keep(channel.topic):
                    yield Sample(channel.topic, message.log_time, message.data,
                                 channel.message_encoding)
        except (McapError, EOFError, ValueError, OSError, Exception) as e:  # noqa: BLE001
            if isinstance(e, GeneratorExit):
                raise
            return  # the recorder died mid-chunk: everything before it has been yielded


def is_complete(path: str | Path) -> bool:
    """True if the file has its summary (the recorder closed it)."""
    try:
        with open(path, "rb") as f:
            return make_reader(f).get_summary() is not None
    except Exception:  # noqa: BLE001
        return False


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

    def formation_at(self, t: float) -> m.FormationMsg | None:
        cur = None
        for ft, f in self.formations:
            if ft <= t + 1e-9 and (cur is None or f.version > cur.version):
                cur = f
        return cur


def load(path: str | Path, with_states: bool = True) -> Run:
    truth: list[m.Truth] = []
    formations: list[tuple[float, m.FormationMsg]] = []
    events: list[m.Event] = []
    states: dict[int, list[m.State]] = {}
    info = None
    counts: dict[str, int] = {}
    bad = 0
    sim_t = 0.0
    for s in samples(path):
        counts[s.key] = counts.get(s.key, 0) + 1
        try:
            if s.key.endswith("world/truth"):
                tr = m.Truth.from_wire(s.data)
                truth.append(tr)
                sim_t = tr.t
            elif s.key.endswith("/formation"):
                formations.append((sim_t, m.FormationMsg.from_wire(s.data)))
            elif s.key.endswith("/event"):
                events.append(m.Event.from_wire(s.data))
            elif s.key.endswith("world/info"):
                info = m.WorldInfo.from_wire(s.data)
            elif with_states and s.key.endswith("/state"):
                st = m.State.from_wire(s.data)
                rid = int(s.key.split("/")[-2])
                states.setdefault(rid, []).append(st)
        except (m.DecodeError, ValueError):
            bad += 1
    truth.sort(key=lambda x: x.tick)
    return Run(truth, formations, events, states, info, counts, bad)


def team_formations(msg: m.FormationMsg) -> list[fm.Formation]:
    out = []
    for team in msg.teams:
        try:
            out.append(fm.Formation({i: fm.Row(*r) for i, r in team["rows"].items()},
                                    team.get("name") or "custom"))
        except fm.FormationError:
            continue
    return out


def error_series(run: Run, team: int = 0) -> tuple[list[float], list[float]]:
    """(times, formation error (36)) of one team, against the S in force at each tick."""
    ts, es = [], []
    fi, cur = 0, None
    forms = sorted(run.formations, key=lambda x: x[1].version)
    by_time = sorted(forms, key=lambda x: x[0])
    for tr in run.truth:
        while fi < len(by_time) and by_time[fi][0] <= tr.t + 1e-9:
            if cur is None or by_time[fi][1].version > cur.version:
                cur = by_time[fi][1]
            fi += 1
        if cur is None:
            continue
        teams = team_formations(cur)
        if team >= len(teams):
            continue
        ts.append(tr.t)
        es.append(fm.formation_error(teams[team], tr.robots))
    return ts, [e if not math.isnan(e) else math.nan for e in es]
