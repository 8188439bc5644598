"""The formation matrix S (eq. 17): rows, validation, presets, generators, slots, error.

Row i = (L_i, dpsi_i, l_i): robot i follows L_i (0 = it is the lead robot), sees its leader at
`psi_i = phi_i - dpsi_i` and keeps it at distance l_i. In formation every robot heads like the
lead robot, so robot i's slot in the lead frame (heading +x) is
`p_i = p_L + l_i (-cos dpsi_i, sin dpsi_i)` (docs/paper.md, "Conventions").
SI units throughout: metres and radians.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm import plugins
from swarm.errors import InputError

PI = math.pi


class FormationError(InputError):
    """A formation matrix that is not a valid team; the message names the row or field."""


@dataclass(frozen=True)
class Row:
    leader: int  # robot id, 0 = lead robot
    dpsi: float  # rad
    l: float  # m: distance to the leader, or the lead robot's stop distance from the target

    def kind(self) -> str:
        return row_kind(self.leader, self.dpsi)


def row_kind(leader: int, dpsi: float) -> str:
    """Which behaviour a row asks for: lead, column, line or oblique (Sect. 4.1)."""
    if leader == 0:
        return "lead"
    # within 1e-4 rad: files say 1.5708 for pi/2, and a row computed from slots is never exact
    if abs(dpsi) < 1e-4:
        return "column"
    if abs(abs(dpsi) - PI / 2) < 1e-4:
        return "line"
    return "oblique"


@dataclass(frozen=True)
class Formation:
    """One team's matrix: robot id -> Row, in robot order. Always valid once built."""

    rows: dict[int, Row]
    name: str = "custom"

    def __post_init__(self):
        validate(self.rows)

    @property
    def lead(self) -> int:
        return next(i for i, r in self.rows.items() if r.leader == 0)

    @property
    def robots(self) -> list[int]:
        return list(self.rows)

    def depth(self, rid: int) -> int:
        """Length of the leader chain from rid up to the lead robot."""
        n = 0
        while self.rows[rid].leader != 0:
            rid, n = self.rows[rid].leader, n + 1
        return n

    def slots(self) -> dict[int, tuple[float, float]]:
        """Each robot's position in the lead frame (lead at the origin, heading +x)."""
        out: dict[int, tuple[float, float]] = {}

        def place(i: int) -> tuple[float, float]:
            if i not in out:
                r = self.rows[i]
                if r.leader == 0:
                    out[i] = (0.0, 0.0)
                else:
                    lx, ly = place(r.leader)
                    out[i] = (lx - r.l * math.cos(r.dpsi), ly + r.l * math.sin(r.dpsi))
            return out[i]

        for i in self.rows:
            place(i)
        return {i: out[i] for i in self.rows}

    def spacing(self) -> float:
        """The desired inter-robot distance: the median follower row distance."""
        ls = [r.l for r in self.rows.values() if r.leader != 0]
        return float(np.median(ls)) if ls else 0.0

    def to_wire_rows(self) -> dict[int, tuple[int, float, float]]:
        return {i: (r.leader, r.dpsi, r.l) for i, r in self.rows.items()}

    def renumbered(self, robots: list[int]) -> Formation:
        """The same matrix with its robots renamed, in order, to `robots`."""
        if len(robots) != len(self.rows):
            raise FormationError(
                f"robots: formation {self.name!r} has {len(self.rows)} robots, got {len(robots)}")
        if len(set(robots)) != len(robots) or any(r <= 0 for r in robots):
            raise FormationError("robots: ids must be distinct positive integers")
        m = dict(zip(self.rows, robots, strict=True))
        m[0] = 0
        return Formation({m[i]: Row(m[r.leader], r.dpsi, r.l) for i, r in self.rows.items()},
                         self.name)


def validate(rows: dict[int, Row]) -> None:
    if not rows:
        raise FormationError("rows: a formation needs at least one robot")
    leads = [i for i, r in rows.items() if r.leader == 0]
    if len(leads) != 1:
        raise FormationError(
            f"rows: exactly one lead robot (leader 0) needed, found {len(leads)}"
            + (f" (robots {leads})" if leads else ""))
    for i, r in rows.items():
        where = f"row {i}"
        if not isinstance(i, int) or i <= 0:
            raise FormationError(f"{where}: robot ids are positive integers")
        if not isinstance(r.leader, int) or isinstance(r.leader, bool):
            raise FormationError(f"{where}: leader must be a robot id")
        if r.leader == i:
            raise FormationError(f"{where}: robot {i} cannot follow itself")
        if r.leader != 0 and r.leader not in rows:
            raise FormationError(f"{where}: leader {r.leader} is not in the team")
        if not math.isfinite(r.dpsi):
            raise FormationError(f"{where}: angle must be finite")
        if not math.isfinite(r.l) or r.l <= 0:
            raise FormationError(f"{where}: distance must be > 0 (got {r.l})")
    for i in rows:
        seen, j = {i}, rows[i].leader
        while j != 0:
            if j in seen:
                raise FormationError(f"row {i}: leader chain has a cycle through robot {j}")
            seen.add(j)
            j = rows[j].leader


def from_rows(rows, robots=None, name="custom") -> Formation:
    """Build from [[leader, dpsi, l], ...] in robot order (the file and scenario format)."""
    if not isinstance(rows, list | tuple) or not rows:
        raise FormationError("rows: expected a list of [leader, dpsi, l]")
    robots = list(robots) if robots is not None else list(range(1, len(rows) + 1))
    if len(robots) != len(rows):
        raise FormationError(f"robots: {len(robots)} ids for {len(rows)} rows")
    out: dict[int, Row] = {}
    for rid, row in zip(robots, rows, strict=True):
        where = f"row {rid}"
        if not isinstance(row, list | tuple) or len(row) != 3:
            raise FormationError(f"{where}: expected [leader, dpsi, l], got {row!r}")
        leader, dpsi, l = row
        if isinstance(leader, float) and leader.is_integer():
            leader = int(leader)
        if not isinstance(leader, int) or isinstance(leader, bool):
            raise FormationError(f"{where}: leader must be a robot id, got {leader!r}")
        for label, x in (("angle", dpsi), ("distance", l)):
            if isinstance(x, bool) or not isinstance(x, int | float):
                raise FormationError(f"{where}: {label} must be a number, got {x!r}")
        if rid in out:
            raise FormationError(f"robots: id {rid} appears twice")
        out[rid] = Row(leader, float(dpsi), float(l))
    return Formation(out, name)


MAX_VERSION = 2**53 - 1  # S versions above this are refused: room to override any below it
MAX_EPOCH = 2**63 - 1


def check_msg(msg, robots=None) -> list[Formation]:
    """An S received from the bus (a FormationMsg), held to the rules of `swarm formation
    set`: in each team one lead robot, every leader in the team, no cycle, l > 0 and finite
    numbers; no robot in two teams, and with `robots` (the scenario's ids) no other robot.
    Returns each team's Formation; raises FormationError with a one-line reason."""
    if not 0 < msg.version <= MAX_VERSION:
        raise FormationError(f"version: {msg.version} is out of range (1..{MAX_VERSION})")
    if msg.epoch is not None and not 0 < msg.epoch <= MAX_EPOCH:
        raise FormationError(f"epoch: {msg.epoch} is out of range (1..{MAX_EPOCH})")
    known = None if robots is None else set(robots)
    seen: set[int] = set()
    out = []
    for k, team in enumerate(msg.teams, 1):
        rows = team["rows"]
        try:
            f = Formation({i: Row(*r) for i, r in rows.items()}, team.get("name") or "custom")
        except FormationError as e:
            raise FormationError(f"team {k}: {e}") from None
        if team["lead"] != f.lead:
            raise FormationError(f"team {k}: lead {team['lead']} is not its lead robot {f.lead}")
        stray = set(rows) - known if known is not None else set()
        if stray:
            raise FormationError(f"team {k}: robot {min(stray)} is not in the swarm")
        twice = set(rows) & seen
        if twice:
            raise FormationError(f"team {k}: robot {min(twice)} is in another team")
        seen |= set(rows)
        out.append(f)
    return out


# --- presets: the paper's matrices in metres (Sects. 4.2, 5.1, 5.2) --------------------------

_P = PI
PRESETS: dict[str, tuple[str, list[list[float]], list[int] | None]] = {
    "hexagon": ("S_hexagon, eq. (18)", [[0, 0, 1.5], [1, _P / 3, 1.5], [1, -_P / 3, 1.5],
                                       [2, 0, 1.5], [4, -_P / 2, 2.6], [1, 0, 3.0]], None),
    "hex1": ("S_hex1, eq. (37)", [[0, 0, 1.5], [1, _P / 4, 1.5], [1, -_P / 4, 1.5],
                                  [2, 0, 1.5], [3, 0, 1.5], [5, _P / 4, 1.5]], None),
    "hex2": ("S_hex2, eq. (38)", [[0, 0, 1.5], [1, _P / 4, 1.5], [1, -_P / 4, 1.5],
                                  [1, _P / 8, 2.77], [1, -_P / 8, 2.77], [1, 0, 3.62]], None),
    # Erratum 1 (docs/paper.md): the paper prints row 6 as (4, pi/4, 150), which puts robot 6
    # off the hexagon of Fig. 26; hex1 without robot 1 needs (4, -pi/4, 150).
    "hex3": ("S_hex3, eq. (40), row 6 corrected", [[0, 0, 1.5], [2, -_P / 2, 2.12],
                                                   [2, 0, 1.5], [3, 0, 1.5], [4, -_P / 4, 1.5]],
             [2, 3, 4, 5, 6]),
    "pentagon": ("S_penta, eq. (41)", [[0, 0, 1.5], [2, -3 * _P / 10, 1.76],
                                       [2, 3 * _P / 10, 1.76], [3, _P / 10, 1.76],
                                       [4, -_P / 10, 1.76]], [2, 3, 4, 5, 6]),
    "triangle": ("S_triangle, eqs. (39)/(43)", [[0, 0, 0.2], [1, _P / 4, 1.5],
                                                [1, -_P / 4, 1.5]], None),
    "line": ("S_line, eq. (44)", [[0, 0, 0.2], [1, _P / 2, 1.5], [1, -_P / 2, 1.5]], None),
    # Erratum 2 (docs/paper.md): the paper prints rows 2 and 3 both as (1, 0, 125): two robots
    # on one slot. The robots start in a column, so row 3 follows robot 2.
    "column": ("S_column, eq. (42), row 3 corrected", [[0, 0, 0.2], [1, 0, 1.25], [2, 0, 1.25]],
               None),
}
GENERATORS = ("column", "line", "wedge", "polygon")  # built in; plugins add more (swarm.plugins)


def preset(name: str) -> Formation:
    try:
        desc, rows, robots = PRESETS[name]
    except KeyError:
        gens = list(GENERATORS) + list(plugin_generators())
        known = ", ".join(list(PRESETS) + [g + "-N" for g in gens])
        raise FormationError(f"formation: unknown name {name!r} (known: {known})") from None
    return from_rows(rows, robots, name)


def plugin_generators() -> dict[str, plugins.Found]:
    """The generators that plugins add, by name (each loaded)."""
    try:
        return plugins.available("formations", list(PRESETS) + list(GENERATORS))
    except plugins.PluginError as e:
        raise FormationError(f"formation: {e}") from None


def _plugin_generator(name: str) -> plugins.Found | None:
    """A plugin's generator of that name; None for a builtin's name (never looked up) or
    one no plugin gives."""
    if name in PRESETS or name in GENERATORS:
        return None
    try:
        return plugins.get("formations", name)
    except plugins.PluginError as e:
        raise FormationError(f"formation: {e}") from None


def is_generator(name: str) -> bool:
    """Whether `name` (without its -N) is a generator: built in or a plugin's."""
    return name in GENERATORS or _plugin_generator(name) is not None


def _from_plugin(g: plugins.Found, n: int) -> Formation:
    """The plugin generator's team of n: it returns rows [[leader, dpsi, l], ...] (robots
    1..n) or a Formation, checked here as any matrix is."""
    name = f"{g.name}-{n}"
    where = f"{name} (plugin {g.source})"
    try:
        out = g.obj(n)
    except FormationError as e:
        raise FormationError(f"formation: {where}: {str(e).removeprefix('formation: ')}") from None
    except Exception as e:  # noqa: BLE001 - whatever a plugin raises, one line naming it
        raise FormationError(f"formation: {where}: the generator failed "
                             f"({plugins.describe_error(e)})") from None
    try:
        f = out if isinstance(out, Formation) else from_rows(out, None, name)
    except FormationError as e:
        raise FormationError(f"formation: {where}: {e}") from None
    if len(f.rows) != n:
        raise FormationError(f"formation: {where}: gave {len(f.rows)} robots, not {n}")
    return Formation(dict(f.rows), name)


def generate(kind: str, n: int, spacing: float = 1.5, stop: float = 0.2,
             reach: int = 1) -> Formation:
    """A regular shape for any n, lead robot 1, each robot following a near robot ahead.
    With `reach` k > 1 the same slots get a shallower leader tree: the shape is walked as
    arms out from the lead robot (a column is one arm, a line, wedge or polygon two), and the
    robot k places out along an arm follows the one k places nearer the lead, or the lead."""
    if n < 1:
        raise FormationError("n: a formation needs at least one robot")
    if not spacing > 0:
        raise FormationError("spacing: must be > 0")
    if not isinstance(reach, int) or reach < 1:
        raise FormationError(f"reach: must be a whole number >= 1 (got {reach!r})")
    if reach > 1:
        return _reaching(generate(kind, n, spacing, stop), kind, reach)
    if kind == "column":
        rows = [[0, 0, stop]] + [[i, 0, spacing] for i in range(1, n)]
    elif kind == "line":
        # lead in the middle; the others alternate left, right, each beside its inner neighbour
        rows = [[0, 0, stop]]
        for i in range(2, n + 1):
            inner = 1 if i <= 3 else i - 2
            rows.append([inner, _P / 2 if i % 2 == 0 else -_P / 2, spacing])
    elif kind == "wedge":
        rows = [[0, 0, stop]]
        for i in range(2, n + 1):
            inner = 1 if i <= 3 else i - 2
            rows.append([inner, _P / 4 if i % 2 == 0 else -_P / 4, spacing])
    elif kind == "polygon":
        if n < 3:
            return generate("column", n, spacing, stop)
        radius = spacing / (2 * math.sin(_P / n))
        slots = {1: (0.0, 0.0)}
        for k in range(1, n):
            # alternate sides so that ids grow from the front, like S_penta
            side = 1 if k % 2 else -1
            idx = (k + 1) // 2
            a = side * 2 * _P * idx / n
            slots[k + 1] = (radius * math.cos(a) - radius, radius * math.sin(a))
        return from_slots(slots, lead=1, stop=stop, name=f"polygon-{n}")
    else:
        g = _plugin_generator(kind)
        if g is None:
            known = ", ".join(list(GENERATORS) + list(plugin_generators()))
            raise FormationError(f"formation: unknown generator {kind!r} (known: {known})")
        return _from_plugin(g, n)
    return from_rows(rows, None, f"{kind}-{n}")


def _arms(kind: str, n: int) -> list[list[int]]:
    """The generators' arms, ids from the lead robot outward: a column one arm (2, 3, ...),
    the others two, the even ids on one side and the odd on the other (as they are built)."""
    if kind == "column" or n < 3:
        return [list(range(2, n + 1))]
    return [list(range(2, n + 1, 2)), list(range(3, n + 1, 2))]


def _reaching(f: Formation, kind: str, reach: int) -> Formation:
    """f's slots with each robot following the one `reach` places nearer the lead robot on
    its arm (the lead robot itself within `reach` of it)."""
    slots = f.slots()
    rows = {f.lead: f.rows[f.lead]}
    for arm in _arms(kind, len(slots)):
        for k, i in enumerate(arm):
            rows[i] = row_between(i, arm[k - reach] if k >= reach else f.lead, slots)
    name = f.name.rsplit("-", 1)
    return Formation({i: rows[i] for i in f.rows}, f"{name[0]}-r{reach}-{name[1]}")


def from_slots(slots: dict[int, tuple[float, float]], lead: int, stop: float = 0.2,
               name: str = "custom", max_ratio: float = 1.6) -> Formation:
    """Rows realising the given lead-frame slots: each follower takes as leader a robot ahead
    of it (larger x) among the nearest ones, preferring a short chain to the lead robot."""
    if lead not in slots:
        raise FormationError(f"lead: robot {lead} has no slot")
    lx, ly = slots[lead]
    rel = {i: (x - lx, y - ly) for i, (x, y) in slots.items()}
    placed = {lead: 0}  # id -> chain depth
    rows = {lead: Row(0, 0.0, stop)}
    order = sorted((i for i in rel if i != lead), key=lambda i: (-rel[i][0], abs(rel[i][1]), i))
    for i in order:
        j = pick_leader(i, rel, placed, max_ratio)
        rows[i] = row_between(i, j, rel)
        placed[i] = placed[j] + 1
    return Formation({i: rows[i] for i in slots}, name)


def pick_leader(i: int, slots, depth: dict[int, int], max_ratio: float = 1.6) -> int:
    """A leader for robot i among the robots in `depth` (already linked to the lead, with
    their chain length): one ahead of or beside it (a leader behind makes the follower drive
    away from it), among the nearest such, with the shortest chain."""
    xi, yi = slots[i]
    cands = [(math.hypot(slots[j][0] - xi, slots[j][1] - yi), d, j, slots[j][0] - xi)
             for j, d in depth.items() if j != i]
    ahead = [c for c in cands if c[3] >= -1e-6] or cands
    dmin = min(c[0] for c in ahead)
    near = [c for c in ahead if c[0] <= dmin * max_ratio + 1e-9]
    return min(near, key=lambda c: (c[1], c[0], c[2]))[2]


def row_between(i: int, j: int, slots) -> Row:
    """The row that puts robot i at its slot when it follows robot j at j's slot."""
    dx, dy = slots[j][0] - slots[i][0], slots[j][1] - slots[i][1]
    return Row(j, -math.atan2(dy, dx), math.hypot(dx, dy))


def resolve(spec, robots: list[int] | None = None, scale: float = 1.0) -> Formation:
    """A formation from a preset name, a generator name ("wedge" or "wedge-5", sized by robots;
    "wedge-r2-9" with a shallower tree, see `generate`) or inline rows, renumbered to `robots`
    when given; distances multiplied by `scale`."""
    if isinstance(spec, str):
        base, _, num = spec.partition("-")
        reach = 1
        if num.startswith("r"):  # a shallower tree: "wedge-r2-9" or "wedge-r2"
            tree, _, num = num.partition("-")
            if not tree[1:].isdigit() or int(tree[1:]) < 1:
                raise FormationError(f"formation: bad reach in {spec!r} (e.g. {base}-r2-9)")
            reach = int(tree[1:])
        if spec in PRESETS and (robots is None or len(robots) == len(PRESETS[spec][1])):
            f = preset(spec)
        elif base in GENERATORS or _plugin_generator(base) is not None:
            if num and not num.isdigit():
                raise FormationError(f"formation: bad size in {spec!r}")
            n = int(num) if num else (len(robots) if robots else 0)
            if not n:
                raise FormationError(f"formation: {spec!r} needs a size, e.g. {base}-6")
            f = generate(base, n, reach=reach)
        elif spec in PRESETS:
            raise FormationError(f"formation: {spec!r} is for {len(PRESETS[spec][1])} robots, "
                                 f"the team has {len(robots or [])}")
        else:
            f = preset(spec)  # raises with the list of names
        if robots is not None and list(f.rows) != list(robots):
            f = f.renumbered(list(robots))
    else:
        f = from_rows(spec, robots)
    if scale != 1.0:
        if not scale > 0:
            raise FormationError("scale: must be > 0")
        f = Formation({i: Row(r.leader, r.dpsi, r.l * scale) for i, r in f.rows.items()}, f.name)
    return f


def load_file(path: str | Path) -> Formation:
    """A formation file: TOML with `rows = [[leader, dpsi, l], ...]` and optional `robots`."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise FormationError(f"{path}: cannot read ({e.strerror})") from None
    except tomllib.TOMLDecodeError as e:
        raise FormationError(f"{path}: not valid TOML ({e})") from None
    extra = set(data) - {"rows", "robots", "name"}
    if extra:
        raise FormationError(f"{path}: unknown key {sorted(extra)[0]!r} (known: rows, robots, name)")
    if "rows" not in data:
        raise FormationError(f"{path}: missing key 'rows'")
    try:
        return from_rows(data["rows"], data.get("robots"), data.get("name", path.stem))
    except FormationError as e:
        raise FormationError(f"{path}: {e}") from None


def world_slots(f: Formation, lead_pose) -> dict[int, tuple[float, float]]:
    """Slots placed in the world by the lead robot's true pose (x, y, phi)."""
    x, y, phi = lead_pose[0], lead_pose[1], lead_pose[2]
    c, s = math.cos(phi), math.sin(phi)
    return {i: (x + c * sx - s * sy, y + s * sx + c * sy) for i, (sx, sy) in f.slots().items()}


def position_errors(f: Formation, poses: dict[int, tuple]) -> dict[int, float]:
    """Eq. (34): each present follower's distance from its slot, placed by the lead's pose."""
    if f.lead not in poses:
        return {}
    slots = world_slots(f, poses[f.lead])
    return {i: math.hypot(poses[i][0] - sx, poses[i][1] - sy)
            for i, (sx, sy) in slots.items() if i != f.lead and i in poses}


def formation_error(f: Formation, poses: dict[int, tuple]) -> float:
    """Eq. (36): mean of the followers' position errors (nan if there are none)."""
    e = position_errors(f, poses)
    return float(sum(e.values()) / len(e)) if e else float("nan")


# --- "good formation", robot by robot ------------------------------------------------------

GOOD = 0.10  # a follower is in place within this fraction of its own row's distance l_i


def row_slot(row: Row, leader_pose) -> tuple[float, float]:
    """Where a follower's row puts it, from its leader's pose (x, y, phi): l_i behind-and-
    beside the leader at dpsi_i, in the leader's frame."""
    x, y, phi = leader_pose[0], leader_pose[1], leader_pose[2]
    sx, sy = -row.l * math.cos(row.dpsi), row.l * math.sin(row.dpsi)
    c, s = math.cos(phi), math.sin(phi)
    return (x + c * sx - s * sy, y + s * sx + c * sy)


def row_errors(f: Formation, poses: dict[int, tuple]) -> dict[int, float]:
    """Each present follower's distance from the slot its row gives it, placed by its own
    leader's true pose (the leader present too)."""
    out = {}
    for i, r in f.rows.items():
        if r.leader != 0 and i in poses and r.leader in poses:
            sx, sy = row_slot(r, poses[r.leader])
            out[i] = math.hypot(poses[i][0] - sx, poses[i][1] - sy)
    return out


def row_margins(f: Formation, poses: dict[int, tuple], good: float = GOOD) -> dict[int, float]:
    """Each present follower's error as a fraction of its allowance `good * l_i` (< 1: in
    place)."""
    return {i: e / (good * f.rows[i].l) for i, e in row_errors(f, poses).items()}


def team_good(f: Formation, poses: dict[int, tuple], good: float = GOOD) -> bool:
    """Good formation at this instant: every follower of the team has a pose and is within
    `good` of its own row's distance of its slot (False for a team with no follower)."""
    followers = [i for i, r in f.rows.items() if r.leader != 0]
    m = row_margins(f, poses, good)
    return bool(followers) and len(m) == len(followers) and max(m.values()) < 1.0


def shape_error(f: Formation, poses: dict[int, tuple]) -> float:
    """The shape's error: the mean distance of the followers from their slots, the slots
    placed through the chain from the lead robot's position and turned about it to fit best
    (nan without a lead or a follower). The turn leaves the lead's own heading out, which
    wobbles with its noise and steering and would swing a long chain's tail by metres; a
    chain bent link by link fits no single turn."""
    if f.lead not in poses:
        return float("nan")
    lx, ly = poses[f.lead][0], poses[f.lead][1]
    sl = f.slots()
    ids = [i for i in f.rows if i != f.lead and i in poses]
    if not ids:
        return float("nan")
    s = np.array([sl[i] for i in ids], float) - np.asarray(sl[f.lead], float)
    q = np.array([(poses[i][0] - lx, poses[i][1] - ly) for i in ids], float)
    th = math.atan2(float(np.sum(s[:, 0] * q[:, 1] - s[:, 1] * q[:, 0])), float(np.sum(s * q)))
    c, si = math.cos(th), math.sin(th)
    fit = s @ np.array([[c, si], [-si, c]])
    return float(np.linalg.norm(fit - q, axis=1).mean())


def shape_good(f: Formation, poses: dict[int, tuple], good: float = GOOD) -> bool:
    """The shape as a whole: its error (shape_error) under `good` of the median row
    distance, as the paper's "good formation" asks of the formation error (36). Each link
    within its 10 % can still add up to a bent chain; this catches it."""
    sp = f.spacing()
    e = shape_error(f, poses)
    return bool(sp) and e == e and e < good * sp


def load_spec(spec: str, n: int | None = None, robots: list[int] | None = None) -> Formation:
    """A NAME|FILE argument: a TOML file if it names one, else a preset or generator."""
    if spec.endswith(".toml") or Path(spec).is_file():
        f = load_file(spec)
        return f.renumbered(robots) if robots and list(f.rows) != robots else f
    if n is not None and robots is None:
        robots = list(range(1, n + 1))
    return resolve(spec, robots)
