"""A supervisor's state on disk, so that the next one takes the swarm over where it was.

A supervisor started with `--state FILE` writes FILE (atomically: a temporary file renamed
into place) before each S it publishes: its epoch, the version, every team's S in force and
as designed, the targets. A supervisor started later with the same FILE (the launcher
restarting one that died) takes all of that over instead of the scenario's start: the same
epoch, so robots and the world keep following it as soon as its token is back; the next
version; the same S, so nothing jumps. Who is alive it learns afresh from the liveliness
tokens (the file cannot know who died while no supervisor ran).
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass
from pathlib import Path

from swarm import formation as fm

log = logging.getLogger("swarm.supervisor")


@dataclass
class Held:
    """What a dead supervisor left: epoch, version, teams in force and designed, targets."""

    epoch: int
    version: int
    teams: list[fm.Formation | None]
    design: list[fm.Formation]
    targets: list


def _rows(f: fm.Formation | None):
    return None if f is None else {"name": f.name, "rows": [[i, *r] for i, r in
                                                             f.to_wire_rows().items()]}


def _formation(d) -> fm.Formation | None:
    if d is None:
        return None
    return fm.Formation({int(i): fm.Row(int(ld), float(p), float(l)) for i, ld, p, l in d["rows"]},
                        d["name"])


def save(path: Path, epoch: int, version: int, teams, design, targets) -> None:
    data = {"epoch": epoch, "version": version, "teams": [_rows(f) for f in teams],
            "design": [_rows(f) for f in design], "targets": [list(t) for t in targets]}
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)  # a supervisor killed mid-write leaves the last whole state


def load(path: Path, n_teams: int) -> Held | None:
    """The state a previous supervisor left, or None (no file: a fresh run; a file that does
    not fit this scenario is said and ignored, never half taken)."""
    try:
        data = json.loads(path.read_text())
        held = Held(int(data["epoch"]), int(data["version"]),
                    [_formation(d) for d in data["teams"]],
                    [_formation(d) for d in data["design"]],
                    [tuple(t) for t in data["targets"]])
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError, fm.FormationError) as e:
        log.warning("supervisor: ignoring the state in %s (%s)", path, e)
        return None
    if len(held.design) != n_teams or len(held.teams) != n_teams:
        log.warning("supervisor: ignoring the state in %s (another scenario's teams)", path)
        return None
    return held
