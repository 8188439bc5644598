"""`swarm plot FILE.mcap --out DIR`: figures in the manner of the paper's Sect. 5 (PNG).

- trajectories.png: X-Y paths, robots drawn to scale every `--every` s, obstacles (moving
  ones where they were at those times), targets, the formation at the end (Figs. 12, 16, 21, 24).
- errors.png: each robot's position error (34) and the formation error (36, bold) against
  time, one panel per team, with 10 % of the median row distance as a guide and a mark where
  the team is good (every follower within 10 % of its own row's distance; Figs. 14, 18, 25).
- attractors_R{id}.png: a robot's heading against the attractors and repellers of its heading
  dynamics (Figs. 20, 23).
Each robot keeps one colour in every figure (swarm.viz.robot_color); events (robot lost,
S changed) are vertical lines on the time plots.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only, never a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches  # noqa: E402

from swarm.errors import InputError  # noqa: E402
from swarm.recording import Run, check_file, load, team_count, team_formations, team_series  # noqa: E402
from swarm.viz import robot_color  # noqa: E402
from tools import report  # noqa: E402

DPI = 100
OBSTACLE = "#4a6fa5"


def time_events(run: Run) -> list[tuple[float, str, str]]:
    """(t, label, colour) of what the time plots mark: robots lost, S changes, kills."""
    out = []
    for e, _ in run.live_events():
        if e.kind == "robot_lost" and e.robot is not None:
            out.append((e.t, f"R{e.robot} lost", "#d62728"))
        elif e.kind == "formation" and int(e.info.get("version", 1)) > 1:
            out.append((e.t, f"S v{e.info.get('version')}", "#555555"))
        elif e.kind == "collision":
            out.append((e.t, f"R{e.robot} contact", "#ff7f0e"))
    return out


def _mark(ax, events) -> None:
    merged: list[list] = []  # events at one instant share a line and a label
    for t, label, colour in sorted(events):
        if merged and t - merged[-1][0] < 0.1:
            merged[-1][1] += ", " + label
        else:
            merged.append([t, label, colour])
    for t, label, colour in merged:
        ax.axvline(t, color=colour, ls="--", lw=0.9, alpha=0.8)
        ax.text(t, 0.98, " " + label, transform=ax.get_xaxis_transform(), rotation=90,
                va="top", ha="right", fontsize=7, color=colour)


def _body(ax, x, y, phi, d, colour, alpha=0.55, lead=False) -> None:
    ax.add_patch(patches.Circle((x, y), d / 2, fc=colour, ec="black" if lead else colour,
                                lw=1.2 if lead else 0.5, alpha=alpha, zorder=3))
    ax.plot([x, x + d / 2 * math.cos(phi)], [y, y + d / 2 * math.sin(phi)], color="black",
            lw=0.6, zorder=4)


def _obstacle(ax, ob: dict, center, t: float, alpha=0.8) -> None:
    cx, cy = center
    if ob["kind"] == "circle":
        p = patches.Circle((cx, cy), ob["radius"])
    elif ob["kind"] == "rect":
        w, h = ob["size"]
        a = ob.get("angle", 0.0)
        c, s = math.cos(a), math.sin(a)
        corner = (cx - c * w / 2 + s * h / 2, cy - s * w / 2 - c * h / 2)
        p = patches.Rectangle(corner, w, h, angle=math.degrees(a))
    else:
        # a polygon's truth centre is its area centroid; its points move with its velocity
        p = patches.Polygon(np.array(ob["points"], float) + np.array(ob.get("velocity", (0, 0))) * t)
    p.set(fc=OBSTACLE, ec="#1b365d", alpha=alpha, lw=0.6, zorder=2)
    ax.add_patch(p)


def trajectories(run: Run, every: float, path: Path) -> None:
    d = run.info.diameter if run.info else 0.3
    ids = sorted({r for tr in run.truth for r in tr.robots})
    xy = {r: np.array([tr.robots[r][:2] for tr in run.truth if r in tr.robots]) for r in ids}
    targets = {tuple(t["target"]) for _, fmsg in run.formations for t in fmsg.teams if t.get("target")}
    obstacles = list(run.info.obstacles) if run.info else []
    pts = np.concatenate([*xy.values(), np.array(sorted(targets)).reshape(-1, 2),
                          *[np.array(tr.obstacles).reshape(-1, 2) for tr in run.truth[::50]],
                          *[np.array(ob["points"]) for ob in obstacles if ob["kind"] == "polygon"]])
    lo, hi = pts.min(axis=0) - 1.0, pts.max(axis=0) + 1.0
    # the figure takes the shape of the arena, so that equal axes leave no empty bands
    aspect = (hi[1] - lo[1]) / max(hi[0] - lo[0], 1e-9)
    fig, ax = plt.subplots(figsize=(12, min(max(1.4 + 9.0 * aspect, 3.6), 9.5)))
    for r in ids:
        ax.plot(xy[r][:, 0], xy[r][:, 1], color=robot_color(r), lw=1.0, label=f"R{r}", zorder=1)
    snaps, next_t = [], -math.inf
    for i, tr in enumerate(run.truth):
        if tr.t >= next_t - 1e-9 or i == len(run.truth) - 1:
            snaps.append(tr)
            next_t = tr.t + every
    lost = {e.robot: e.t for e, _ in run.live_events() if e.kind == "robot_lost"}
    for k, tr in enumerate(snaps):
        f = run.formation_at(tr.t)
        leads = {t["lead"] for t in f.teams} if f else set()
        alpha = 0.25 + 0.55 * (k + 1) / len(snaps)
        for r, (x, y, phi, _v) in tr.robots.items():
            dead = r in lost and tr.t > lost[r]
            _body(ax, x, y, phi, d, "#bbbbbb" if dead else robot_color(r), alpha, lead=r in leads)
        for i, ob in enumerate(obstacles):
            moving = any(ob.get("velocity", (0, 0)))
            if moving or k == 0:
                c = tr.obstacles[i] if i < len(tr.obstacles) else ob.get("center", (0, 0))
                _obstacle(ax, ob, c, tr.t, alpha=0.25 + 0.6 * (k + 1) / len(snaps) if moving else 0.85)
    last = run.truth[-1] if run.truth else None
    f = run.formation_at(last.t) if last else None
    for team in team_formations(f) if f else []:  # the formation at the end, leader links
        for r, row in team.rows.items():
            if row.leader and r in last.robots and row.leader in last.robots:
                (x0, y0), (x1, y1) = last.robots[r][:2], last.robots[row.leader][:2]
                ax.plot([x0, x1], [y0, y1], color="#444444", lw=0.6, ls=":", zorder=2)
    for r, t in lost.items():
        p = xy[r][-1]
        ax.plot(*p, "kx", ms=9, mew=2, zorder=5)
        ax.annotate(f"R{r} lost at {t:.1f} s", p, xytext=(6, 6), textcoords="offset points", fontsize=8)
    for k, (tx, ty) in enumerate(sorted(targets)):
        ax.plot(tx, ty, "x", color="#e41a1c", ms=12, mew=2.5, zorder=5, label="target" if k == 0 else None)
    if obstacles:
        ax.add_patch(patches.Rectangle((0, 0), 0, 0, fc=OBSTACLE, label="obstacle"))
    ax.plot([], [], "o", mfc="white", mec="black", ms=8, label="lead robot (black edge)")
    ax.set(xlabel="x (m)", ylabel="y (m)",
           title=f"X-Y trajectories: {_names(run)}; robots to scale ({d:.2f} m) every {every:g} s")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    fig.tight_layout()
    _fit_equal(fig, ax, lo, hi)
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _fit_equal(fig, ax, lo, hi) -> None:
    """Equal scales on both axes, the data centred, the axes box filled (no blank bands)."""
    box = ax.get_position()
    w_in, h_in = box.width * fig.get_figwidth(), box.height * fig.get_figheight()
    span = np.maximum(hi - lo, 1e-9)
    scale = max(span[0] / w_in, span[1] / h_in)  # metres per inch, the larger of the two
    mid = (lo + hi) / 2
    ax.set_xlim(mid[0] - scale * w_in / 2, mid[0] + scale * w_in / 2)
    ax.set_ylim(mid[1] - scale * h_in / 2, mid[1] + scale * h_in / 2)
    ax.set_aspect("equal", adjustable="box")


def _names(run: Run) -> str:
    names = []
    for _, f in sorted(run.formations, key=lambda x: x[1].version):
        for t in f.teams:
            if t.get("name") and t["name"] not in names:
                names.append(t["name"])
    return ", ".join(names) or "formation"


def errors(run: Run, path: Path) -> None:
    n = max(team_count(run), 1)
    fig, axes = plt.subplots(n, 1, figsize=(10, 3.6 * n + 0.6), sharex=True, squeeze=False)
    events = time_events(run)
    for k in range(n):
        ax = axes[k][0]
        s = team_series(run, k)
        if not len(s.t):
            continue
        for r, e in sorted(s.pos.items()):
            if not np.all(np.isnan(e)):
                ax.plot(s.t, e, color=robot_color(r), lw=0.9, label=f"R{r}")
        ax.plot(s.t, s.error, color="black", lw=2.4, label="formation error (36)")
        ax.plot(s.t, report.GOOD * s.spacing, color="#2ca02c", ls="--", lw=1.2,
                label=f"{100 * report.GOOD:.0f} % of the median distance (a guide)")
        for seg in report.segments(run, k, s):
            if seg["formed_at"] is not None:
                ax.plot(seg["formed_at"], report.GOOD * seg["spacing"], "v", color="#2ca02c", ms=8)
                ax.annotate(f"good at {seg['formed_at']:.1f} s",
                            (seg["formed_at"], report.GOOD * seg["spacing"]), xytext=(4, 10),
                            textcoords="offset points", fontsize=8, color="#2ca02c")
        _mark(ax, events)
        ax.set(ylabel="error (m)", title=f"Team {k + 1}: position error of each robot and formation error")
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=2)
    axes[-1][0].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def attractors(run: Run, rid: int, path: Path) -> None:
    states = run.states.get(rid, [])
    fig, ax = plt.subplots(figsize=(10, 4.2))
    t = np.array([s.t for s in states])
    phi = _wrap(np.array([s.phi for s in states]))
    jumps = np.flatnonzero(np.abs(np.diff(phi)) > np.pi) + 1  # no line across the +-pi seam
    ax.plot(np.insert(t, jumps, np.nan), np.insert(phi, jumps, np.nan), color=robot_color(rid),
            lw=1.6, label=f"heading phi of R{rid}", zorder=3)
    at = [(s.t, a) for s in states for a in s.attractors]
    rp = [(s.t, a) for s in states for a in s.repellers]
    if at:
        ax.plot([p[0] for p in at], _wrap(np.array([p[1] for p in at])), ".", color="black",
                ms=2.5, label="attractors (stable fixed points)", zorder=2)
    if rp:
        ax.plot([p[0] for p in rp], _wrap(np.array([p[1] for p in rp])), ".", color="#d62728",
                ms=2.0, alpha=0.6, label="repellers (unstable fixed points)", zorder=1)
    _mark(ax, time_events(run))
    ax.set_yticks([-np.pi, -np.pi / 2, 0, np.pi / 2, np.pi], ["-π", "-π/2", "0", "π/2", "π"])
    ax.set(xlabel="time (s)", ylabel="heading direction (rad)", ylim=(-np.pi - 0.1, np.pi + 0.1),
           title=f"Robot R{rid}: heading and the fixed points of its heading dynamics")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8, markerscale=3)
    fig.tight_layout()
    fig.savefig(path, dpi=DPI)
    plt.close(fig)


def main(args) -> int:
    check_file(args.file)
    if not args.every > 0:
        raise InputError(f"--every: must be > 0 s, got {args.every:g}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out: {out} exists and is not a folder")
    run = load(args.file)
    if not run.truth:
        raise InputError(f"{args.file}: no truth samples (swarm/world/truth) to plot")
    rid = args.robot if args.robot is not None else max(run.states or {0: None})
    if rid not in run.states:
        raise InputError(f"--robot: robot {rid} has no state samples in {args.file} "
                         f"(robots with states: {sorted(run.states) or 'none'})")
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "trajectories.png", out / "errors.png", out / f"attractors_R{rid}.png"]
    trajectories(run, args.every, paths[0])
    errors(run, paths[1])
    attractors(run, rid, paths[2])
    for p in paths:
        print(p)
    return 0

