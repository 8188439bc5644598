"""Formation error of several recordings on one figure, with a table of the numbers.

    python -m tools.compare_runs A.mcap B.mcap ... --out errors.png [--mark 40]
"""

from __future__ import annotations

import argparse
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
    a = ap.parse_args(argv)
    fig, ax = plt.subplots(figsize=(8, 4), dpi=100)
    print(f"{'run':<28} {'mean before':>11} {'max after':>9} {'settled at':>10} {'end':>7}")
    for f in a.files:
        t, e = map(np.array, error_series(load(f, with_states=False)))
        name = Path(f).stem
        ax.plot(t, e, lw=1.2, label=name)
        if a.mark is not None:
            before = e[(t > a.mark - 10) & (t < a.mark)].mean()
            after = np.nanmax(e[t >= a.mark])
            s = settle_time(t, e, a.mark + 0.5, a.limit)
            print(f"{name:<28} {before:>10.3f}m {after:>8.3f}m "
                  f"{'-' if s is None else f'{s:.1f} s':>10} {e[-1]:>6.3f}m")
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
