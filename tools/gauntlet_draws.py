"""The gauntlet's scenario draws: one scenario per (family, seed), as the data of a scenario
file (swarm/scenario.py checks it like any other).

Every draw is a function of its family's name and the seed alone (numpy's generator seeded
from both), so `swarm gauntlet --seeds 1001-1200` draws the same scenarios on any machine and
in any order. No draw sets a controller parameter: every run uses the platform's defaults.

Common to every family: a team of 3-12 robots, a formation drawn from the presets and
generators that fit its size, a random start in a box (ids not sorted to their slots), a
team heading and a target direction drawn independently, the target 18-28 m away; the run
lasts SETTLE (40 s) after the lead robot could reach its target, 80 s at least. Families:

- random-start: that alone.
- posts: 0-8 circles and boxes on the way to the target, none where the team stands at it.
- switch: a live change to another shape of the same team at 3-35 s (often before the first
  one formed).
- failure: a random robot, the lead included, killed or removed at 5-40 s.
- crossing: a second team crossing the first one's route at 25-155 deg, where the first one
  will be 8-30 s in.
- khepera: the Khepera platform, the formation scaled to its body (the paper-sim shapes at
  a tenth: 1.5 m rows become 15 cm), half of the draws with odometry drift.
- vision: the followers see their leader instead of hearing its broadcast.
- radio-loss: the broadcasts lost (5-40 %), delayed and jittered.
"""

from __future__ import annotations

import math
import zlib

import numpy as np

from swarm import formation as fm
from swarm import params
from swarm.bodies import body

FAMILIES = ("random-start", "posts", "switch", "failure", "crossing", "khepera", "vision",
            "radio-loss")
GENERATORS = ("column", "line", "wedge", "polygon")
DURATION = 80.0  # s: the latest event (35-40 s) leaves 40 s and more to form and hold
# s a run goes on after the last thing that happens to its team (an event, or its lead robot
# reaching its target at cruise speed): a run that ended as the lead arrived judged teams of
# 9-12 still closing up behind it (on tuning seeds 1-100, 17 of the 36 posts, switch,
# random-start and vision runs that failed at 80 s held by this rule's length)
SETTLE = 40.0
KHEPERA_SCALE = 0.1  # the paper-sim shapes (1.5 m) at Khepera scale (15 cm, as Sect. 5.2's)
KHEPERA_DURATION = 150.0  # s: a Khepera cruises at 2 cm/s
# m between a post's edge and a robot at its final slot: on tuning seeds 1-100, posts within
# 0.6 m of the team's final slots held in 11 of 26 draws, the others in 65 of 74
FOOTPRINT_CLEAR = 1.0
KHEPERA_DRIFT = [0.01, 0.02]  # scale error, rad per m: the drift the gauntlet draws half the time


def rng_for(family: str, seed: int) -> np.random.Generator:
    """The draw's generator: from the family's name (not its place in FAMILIES, so a new
    family changes no other family's draws) and the seed."""
    return np.random.default_rng([zlib.crc32(family.encode()), seed])


def shapes_for(n: int) -> list[str]:
    """The formations a team of n can take: every generator at n, and the presets of size n
    led by robot 1 (a preset led by another robot would need renumbering to mean the same)."""
    out = [f"{g}-{n}" for g in GENERATORS]
    for name in fm.PRESETS:
        f = fm.preset(name)
        if len(f.rows) == n and f.lead == 1 and name not in out:
            out.append(name)
    return out


def _r(x: float, nd: int = 3) -> float:
    return round(float(x), nd)


def _unit(a: float) -> np.ndarray:
    return np.array([math.cos(a), math.sin(a)])


def draw_team(rng: np.random.Generator, first_id: int = 1, at=(0.0, 0.0), n_max: int = 12,
              scale: float = 1.0) -> dict:
    """A team of 3-n_max robots: formation, start box at `at`, heading, target."""
    n = int(rng.integers(3, n_max + 1))
    shape = str(rng.choice(shapes_for(n)))
    box = (2.0 * math.sqrt(n) + float(rng.uniform(0.0, 4.0))) * scale
    heading = float(rng.uniform(-math.pi, math.pi))
    aim = float(rng.uniform(-math.pi, math.pi))
    dist = float(rng.uniform(18.0, 28.0)) * scale
    target = np.asarray(at, float) + dist * _unit(aim)
    robots = list(range(first_id, first_id + n))
    if scale != 1.0 or first_id != 1:  # rows inline: scaled, or for ids other than 1..n
        f = fm.resolve(shape, robots, scale=scale)
        formation: str | list = [[r.leader, _r(r.dpsi, 6), _r(r.l, 4)] for r in f.rows.values()]
    else:
        formation = shape
    return {"formation": formation, "name": shape, "robots": robots,
            "target": [_r(target[0]), _r(target[1])],
            "start": {"layout": "random", "at": [_r(at[0]), _r(at[1])], "heading": _r(heading, 4),
                      "size": [_r(box), _r(box)], "spacing": _r(1.2 * scale), "order": "robots"}}


def settled(floor: float, *teams: dict, robot: str = "paper-sim") -> float:
    """The run's length: SETTLE s after the last lead robot could reach its target (its
    straight way at the platform's cruise speed), and never under `floor`."""
    v = params.for_platform(robot, 0.02).v_cruise
    way = max(math.dist(t["start"]["at"], t["target"]) for t in teams)
    return max(floor, _r(way / v + SETTLE, 1))


def _scenario(team: dict, *more: dict, **top) -> dict:
    """The scenario data; its name says what was drawn ("gauntlet posts 7: wedge-9")."""
    teams = [team, *more]
    duration = top.pop("duration", None) or settled(DURATION, *teams)
    top["name"] += ": " + "+".join(t.pop("name") for t in teams)
    return {"duration": duration, "dt": 0.02, "clock": "lockstep", "robot": "paper-sim",
            **top, "team": teams}


POST_TRIES = 20  # draws of a post's place before it is left out


def final_slots(team: dict) -> np.ndarray:
    """Where the team's slots lie once it stands at its target: the lead there, facing
    along the way from the start box (the heading the slot matching takes)."""
    at, tgt = np.array(team["start"]["at"]), np.array(team["target"])
    f = fm.resolve(team["formation"], team["robots"])
    heading = math.atan2(tgt[1] - at[1], tgt[0] - at[0])
    return np.array(list(fm.world_slots(f, (tgt[0], tgt[1], heading)).values()))


def posts(rng: np.random.Generator, team: dict) -> list[dict]:
    """0-8 circles and boxes along the way from the start box to the target, clear of the
    start box and of the ground the team stands on at its target: every final slot
    FOOTPRINT_CLEAR clear of every post (a post drawn there is drawn again, up to
    POST_TRIES times). Posts where the team stands at its target test forming among
    obstacles, not passing them and re-forming beyond, which is what the family is for (the
    paper's Figs. 24-25); docs/reproduction.md has both rates."""
    at, tgt = np.array(team["start"]["at"]), np.array(team["target"])
    way = tgt - at
    length = float(np.linalg.norm(way))
    u, v = way / length, np.array([-way[1], way[0]]) / length
    box = team["start"]["size"][0]
    slots, radius = final_slots(team), body("paper-sim").radius
    out = []
    for _ in range(int(rng.integers(0, 9))):
        for _try in range(POST_TRIES):
            p = at + u * rng.uniform(box * 0.75 + 2.0, length - 3.0) + v * rng.uniform(-2.5, 2.5)
            if rng.random() < 0.5:
                post = {"kind": "circle", "center": [_r(p[0]), _r(p[1])],
                        "radius": _r(rng.uniform(0.1, 0.35))}
                reach = post["radius"]
            else:
                s = rng.uniform(0.2, 0.6, 2)
                post = {"kind": "rect", "center": [_r(p[0]), _r(p[1])],
                        "size": [_r(s[0]), _r(s[1])], "angle": _r(rng.uniform(0, math.pi), 4)}
                reach = math.hypot(*s) / 2
            gap = np.hypot(*(slots - p).T).min() - reach - radius
            if gap >= FOOTPRINT_CLEAR:
                out.append(post)
                break
    return out


def crossing(rng: np.random.Generator, first: dict) -> dict:
    """A second team whose lead meets the first team's route where the first lead will be
    after 8-30 s at cruise speed, crossing it at 25-155 deg (either side)."""
    at, tgt = np.array(first["start"]["at"]), np.array(first["target"])
    u = (tgt - at) / np.linalg.norm(tgt - at)
    tc = float(rng.uniform(8.0, 30.0))
    meet = at + u * min(0.4 * tc + 2.0, float(np.linalg.norm(tgt - at)) - 4.0)
    angle = math.radians(float(rng.uniform(25.0, 155.0))) * (1 if rng.random() < 0.5 else -1)
    d2 = _unit(math.atan2(u[1], u[0]) + angle)
    back = max(0.4 * tc + 2.0, first["start"]["size"][0] + 8.0)
    start2 = meet - d2 * back
    team = draw_team(rng, first_id=len(first["robots"]) + 1, at=start2, n_max=8)
    target2 = meet + d2 * float(rng.uniform(10.0, 16.0))
    team["target"] = [_r(target2[0]), _r(target2[1])]
    team["start"]["heading"] = _r(math.atan2(d2[1], d2[0]) + rng.uniform(-0.8, 0.8), 4)
    return team


def draw(family: str, seed: int) -> dict:
    """The scenario data of one (family, seed)."""
    if family not in FAMILIES:
        raise ValueError(f"family: expected one of {', '.join(FAMILIES)}, got {family!r}")
    rng = rng_for(family, seed)
    name = f"gauntlet {family} {seed}"
    if family == "khepera":
        team = draw_team(rng, scale=KHEPERA_SCALE, n_max=6)
        drift = KHEPERA_DRIFT if rng.random() < 0.5 else [0.0, 0.0]
        return _scenario(team, name=name, robot="khepera", dt=0.06, dt_jitter=[0.04, 0.08],
                         duration=KHEPERA_DURATION, odometry_drift=drift)
    if family == "crossing":
        first = draw_team(rng, n_max=8)
        second = crossing(rng, first)
        return _scenario(first, second, name=name, duration=settled(DURATION + 10.0, first, second))
    team = draw_team(rng)
    if family == "posts":
        return _scenario(team, name=name, obstacle=posts(rng, team))
    if family == "switch":
        others = [s for s in shapes_for(len(team["robots"])) if s != team["name"]]
        event = {"t": _r(rng.uniform(3.0, 35.0), 2), "formation": str(rng.choice(others))}
        return _scenario(team, name=name, event=[event])
    if family == "failure":
        rid = int(rng.choice(team["robots"]))
        how = "kill" if rng.random() < 0.5 else "remove"
        return _scenario(team, name=name, event=[{"t": _r(rng.uniform(5.0, 40.0), 2), how: rid}])
    if family == "vision":
        return _scenario(team, name=name, sensing="vision")
    if family == "radio-loss":
        radio = {"loss": _r(rng.uniform(0.05, 0.4)), "delay": _r(rng.uniform(0.0, 0.1)),
                 "jitter": _r(rng.uniform(0.0, 0.05))}
        return _scenario(team, name=name, radio=radio)
    return _scenario(team, name=name)
