"""Formation error of several recordings on one figure, with a table of the numbers.

    python -m tools.compare_runs A.mcap B.mcap ... --out errors.png [--mark 40] [--json F]

With --mark T, per run: the mean error over the 10 s before T, the worst in the 20 s after
and to the end (and when), when it is back under --limit for 1 s, the error at the end, the
S changes after T - 10 and the rows of the last S; --json writes them to F.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from swarm.recording import error_series, load  # noqa: E402


def settle_time(t: np.ndarray, e: np.ndarray, after: float, limit: float, hold: float = 1.0):
    """First time >= after from which the error stays under limit for `hold` seconds."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.02
    n = max(1, int(round(hold / dt)))
    for i in np.nonzero(t >= after)[0]:
        w = e[i:i + n]
        if len(w) == n and np.all(w < limit):
            return float(t[i])
    return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+", metavar="FILE.mcap")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--mark", type=float, help="time of the switch (a vertical line), s")
    ap.add_argument("--limit", type=float, default=0.15, help="good-formation line, m")
    ap.add_argument("--json", type=Path, help="with --mark: write the table's numbers here")
    a = ap.parse_args(argv)
    if a.json and a.mark is None:
        ap.error("--json needs --mark")
    fig, ax = plt.subplots(figsize=(8, 4), dpi=100)
    rows = []
    if a.mark is not None:
        print(f"{'run':<28} {'mean before':>11} {'max 20 s':>9} {'max after':>9} "
              f"{'settled at':>10} {'end':>7}")
    for f in a.files:
        run = load(f, with_states=False)
        t, e = map(np.array, error_series(run))
        name = Path(f).stem
        ax.plot(t, e, lw=1.2, label=name)
        if a.mark is not None:
            before = float(e[(t > a.mark - 10) & (t < a.mark)].mean())
            after = t >= a.mark
            worst = int(np.nanargmax(np.where(after, e, -np.inf)))
            max20 = float(np.nanmax(e[after & (t <= a.mark + 20)]))
            s = settle_time(t, e, a.mark + 0.5, a.limit)
            last = run.formations[-1][1]
            rows.append({
                "run": name, "mean_before": round(before, 3), "max_after_20s": round(max20, 3),
                "max_after": round(float(e[worst]), 3), "max_after_t": round(float(t[worst]), 2),
                "settled_at": None if s is None else round(s, 2), "end": round(float(e[-1]), 3),
                "t_end": round(float(t[-1]), 2),
                "s_changes": [round(at, 2) for at, _ in run.formations if at >= a.mark - 10],
                "last_s": [{str(r): [row[0], round(row[1], 4), round(row[2], 3)]
                            for r, row in sorted(team["rows"].items())} for team in last.teams]})
            print(f"{name:<28} {before:>10.3f}m {max20:>8.3f}m {e[worst]:>8.3f}m "
                  f"{'-' if s is None else f'{s:.1f} s':>10} {e[-1]:>6.3f}m")
    if a.json:
        a.json.write_text(json.dumps({"command": "python -m tools.compare_runs " + " ".join(
            [*(Path(f).name for f in a.files), "--mark", f"{a.mark:g}", "--limit",
             f"{a.limit:g}"]), "limit": a.limit, "mark": a.mark, "runs": rows}, indent=1) + "\n")
    ax.axhline(a.limit, color="grey", ls="--", lw=0.8, label=f"good formation ({a.limit} m)")
    if a.mark is not None:
        ax.axvline(a.mark, color="k", lw=0.8, ls=":")
    ax.set(xlabel="time (s)", ylabel="formation error (m)", ylim=(0, None))
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
