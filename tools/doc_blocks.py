"""The tables a page quotes, rendered from the JSON that produced them.

A page marks each quoted table `<!-- KIND: FILE.json -->` ... `<!-- /KIND -->` (FILE relative
to the kind's folder; several files, comma separated, for a table of several runs); this
module renders every such block afresh from its JSON, so that `python -m tools.doc_blocks
docs/reproduction.md` brings a page up to date after a new run, and a test can say that a
page and its JSON agree (tests/test_doc_blocks.py).
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Callable
from pathlib import Path

from tools import drift, gauntlet, reproduce

DOCS = Path(__file__).resolve().parent.parent / "docs"


def _with_command(lines: Callable[[dict], list[str]]) -> Callable[[dict], list[str]]:
    return lambda doc: [f"`{doc['command']}`", "", *lines(doc)]


def _seeds(seeds: list[int]) -> str:
    if len(seeds) == 1:
        return str(seeds[0])
    return (f"{seeds[0]}-{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
            else ",".join(map(str, seeds)))


def sweep_rows(doc: dict) -> list[str]:
    """A `swarm sweep` summary.json: its command, then a row per value swept (runs formed and
    held to the end, time to formation p50 / p90 over all runs, collisions)."""
    from tools.sweep import _pct, times_to_formation

    sets = " ".join(f"--set {k}={','.join(_toml(v) for v in vs)}" for k, vs in doc["set"].items())
    out = [f"`swarm sweep --scenario {doc['scenario']} --seeds {_seeds(doc['seeds'])} {sets}`", "",
           "| value | runs | formed and held | time to formation p50 / p90 | runs with a collision |",
           "|---|---|---|---|---|"]
    (key, values), = doc["set"].items()
    for v in values:
        rows = [r for r in doc["runs"] if r[key] == v]
        ttf = times_to_formation(rows)
        p50, p90 = (_pct(ttf, q) for q in (50, 90))
        out.append(f"| {key} = {_toml(v)} | {len(rows)} | {sum(r['formed'] for r in rows)} | "
                   f"{'never' if p50 is None else f'{p50:.1f} s'} / "
                   f"{'never' if p90 is None else f'{p90:.1f} s'} | "
                   f"{sum(1 for r in rows if r['collisions'])} |")
    return out


def _toml(v) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def _sweep_command(doc: dict, folder: Path | None = None) -> str:
    """The sweep's command; a scenario not shipped but kept in `folder` named by its file."""
    sets = "".join(f" --set {k}={','.join(_toml(v) for v in vs)}" for k, vs in doc["set"].items())
    scen = doc["scenario"]
    if folder is not None and (folder / f"{scen}.toml").exists():
        scen = (folder / f"{scen}.toml").relative_to(DOCS.parent).as_posix()
    return f"swarm sweep --scenario {scen} --seeds {_seeds(doc['seeds'])}{sets}"


def sweep_errors(doc: dict) -> list[str]:
    """A `swarm sweep` summary.json: its command, then a row per run (the values set and the
    seed; whether it formed and held to the end, from when; its formation error over the
    last 10 s and at the end; collisions)."""
    def shown(k: str, v) -> str:
        name = k.split(".")[-1]
        if k.endswith(".loss"):
            return f"{name} {v * 100:g} %"
        return f"{name} {_toml(v)}" + (" s" if k.endswith((".delay", ".jitter")) else "")

    out = [f"`{_sweep_command(doc)}`", "",
           "| run | formed and held | held from | mean formation error, last 10 s | at the end "
           "| collisions |", "|---|---|---|---|---|---|"]
    for r in doc["runs"]:
        held = f"{r['held_from']:.2f} s" if r["held_from"] is not None else "never"
        label = ", ".join([*(shown(k, r[k]) for k in doc["set"]), f"seed {r['seed']}"])
        out.append(f"| {label} | "
                   f"{'yes' if r['formed'] else 'no'} | {held} | {r['error_last_10s']:.3f} m | "
                   f"{r['final_error']:.3f} m | {r['collisions']} |")
    return out


def tuning_rows(docs: list[dict]) -> list[str]:
    """Two `swarm sweep` summary.json of one seed over params.v_cruise x params.t_delta
    (docs/tuning.md): their commands, then a row per pair of values, each sweep's held-from
    and mean formation error over the last 10 s side by side; the shipped pair in bold."""
    names = [d["scenario"] for d in docs]
    out = [line for d in docs for line in (f"`{_sweep_command(d, DOCS / 'tuning')}`", "")] + [
           "| cruise (m/s) | T_Delta (s) | " + " | ".join(
               f"{n}: formed and held from (s) | {n}: mean error, last 10 s (m)" for n in names) + " |",
           "|---|---|" + "---|---|" * len(docs)]
    by = [{(r["params.v_cruise"], r["params.t_delta"]): r for r in d["runs"]} for d in docs]
    for key in by[0]:
        cells = [f"{key[0]}", f"{key[1]}"]
        for b in by:
            r = b[key]
            cells += [f"{r['held_from']:.2f}" if r["formed"] else "never", f"{r['error_last_10s']:.3f}"]
        if key == (0.4, 1.5):
            cells = [f"**{c}**" for c in cells]
        out.append("| " + " | ".join(cells) + " |")
    return out


def digest_lines(doc) -> list[str]:
    """`python -m tools.truth_digest FILE ... --json`: its lines as the tool prints them."""
    rows = doc if isinstance(doc, list) else [doc]
    width = max(len(r["file"]) for r in rows)
    return ["```text", *(f"{r['file']:<{width}}  {r['sha256']} ({r['truth_samples']} samples)"
                         for r in rows), "```"]


def report_formation(doc: dict) -> list[str]:
    """`swarm report --json` of a run: the Formation table of its text report."""
    from tools import report
    text = report.render(doc)
    part = text[text.index("\nFormation"):].strip("\n").split("\n\n")[0]
    return ["```", *part.splitlines(), "```"]


def bandwidth_rows(docs: list[dict]) -> list[str]:
    """tests/test_hosts.py's split runs (SWARM_FIGURES): per robot, on the wire and in
    payloads, in and out, a tick and a second; a row per clock."""
    out = ["| clock | on the wire, in / out per tick | in / out per second | payloads, in / out per tick |",
           "|---|---|---|---|"]
    for d in docs:
        wire, pay, rate = d["wire_per_robot_per_tick"], d["bandwidth"]["mean_robot"], \
            d["world"]["ticks_per_s"]
        kbs = [wire[k] * rate / 1000 for k in ("in", "out")]
        mbit = " / ".join(f"{x * 8 / 1000:.2f}" for x in kbs)
        out.append(f"| {d['clock']} ({rate:.0f} ticks/s) | {wire['in']} / {wire['out']} B | "
                   f"**{kbs[0]:.1f} / {kbs[1]:.1f} kB/s** ({mbit} Mbit/s) | "
                   f"{pay['in_per_tick']:.0f} / {pay['out_per_tick']:.0f} B |")
    return out


def foxglove_rows(docs: list[dict]) -> list[str]:
    """tests/test_foxglove.py's served runs (SWARM_FIGURES): what its client received."""
    out = ["| source | scenes | metrics, truth | CPU of `swarm foxglove` | load average |",
           "|---|---|---|---|---|"]
    for d in docs:
        rate = d["per_s"]
        src = f"`{d['source']}`" if d["source"].startswith("swarm ") else d["source"]
        out.append(f"| {src} | {rate['/viz/scene']:.1f}/s ({d['scenes_per_sim_s']:.2f} a "
                   f"simulated second) | {rate['/viz/metrics']:.1f}/s, "
                   f"{rate['swarm/world/truth']:.1f}/s | {d['cpu_percent']:.1f} % of a core | "
                   f"{d['load_average'][0]} |")
    return out


def view_fps_rows(docs: list[dict]) -> list[str]:
    """tests/test_view.py's browser runs (SWARM_FIGURES): frames a second in the page."""
    out = ["| load | frames per second | notes | load average |", "|---|---|---|---|"]
    for d in docs:
        each = " ".join(map(str, d["fps_each"]))
        if "fps_median" in d:
            fps = (f"{d['fps_median']:.1f}, the median of {len(d['fps_each'])} one-second "
                   f"counts {each}")
            what = (f"{d['robots']} robots (a 24 s recording played at 1x)")
            notes = (f"JS drawing {d['draw_ms_worst']:.1f} ms a frame at worst; "
                     f"{d['frames_in_per_s']:.1f} frames/s from the server")
        else:
            fps = f"{d['fps_mean']:.1f} on average, {len(d['fps_each'])} one-second counts {each}"
            what = (f"{d['robots']} robots live (`swarm up` {d['clock']}, 50 ticks/s, during the "
                    "re-forming after the kill)")
            notes = f"{d['frames_in_per_s']:.1f} frames/s arrive from the server"
        out.append(f"| {what} | {fps} | {notes} | {d['load_average'][0]} |")
    return out


# kind -> (folder of its JSON files, renderer)
KINDS: dict[str, tuple[Path, Callable[[dict], list[str]]]] = {
    "reproduce": (DOCS / "reproduction", _with_command(reproduce.summary)),
    "gauntlet": (DOCS / "gauntlet", _with_command(gauntlet.table)),
    "gauntlet-sizes": (DOCS / "gauntlet", gauntlet.sizes_table),
    "drift": (DOCS / "gauntlet", _with_command(drift.table)),
    "sweep": (DOCS / "vision", sweep_rows),
    "sweep-errors": (DOCS, sweep_errors),
    "digest": (DOCS, digest_lines),
    "report": (DOCS, report_formation),
    "bandwidth": (DOCS, bandwidth_rows),
    "foxglove": (DOCS, foxglove_rows),
    "view-fps": (DOCS, view_fps_rows),
    "tuning": (DOCS, tuning_rows),
}
BLOCK = re.compile(r"<!-- (?P<kind>[a-z-]+): (?P<file>\S+) -->\n(?P<body>.*?)<!-- /(?P=kind) -->",
                   re.S)


def blocks(text: str) -> list[tuple[str, str, str]]:
    """(kind, JSON file name, body) of every block a page's text quotes."""
    return [(m["kind"], m["file"], m["body"]) for m in BLOCK.finditer(text)
            if m["kind"] in KINDS]


def rendered(kind: str, name: str) -> str:
    """The block's text; `name` is a JSON file in the kind's folder, or several, comma
    separated, given to the renderer as a list."""
    folder, render = KINDS[kind]
    docs = [json.loads((folder / n).read_text()) for n in name.split(",")]
    return "\n".join(render(docs if "," in name else docs[0])) + "\n"


def refresh(text: str) -> str:
    """The page's text with every block rendered afresh."""
    def one(m: re.Match) -> str:
        if m["kind"] not in KINDS:
            return m[0]
        return (f"<!-- {m['kind']}: {m['file']} -->\n{rendered(m['kind'], m['file'])}"
                f"<!-- /{m['kind']} -->")
    return BLOCK.sub(one, text)


def main() -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.doc_blocks", description=__doc__)
    ap.add_argument("pages", nargs="+", type=Path, help="Markdown pages to bring up to date")
    for page in ap.parse_args().pages:
        text = page.read_text()
        new = refresh(text)
        print(f"{page}: {'updated' if new != text else 'up to date'} "
              f"({len(blocks(text))} blocks)")
        page.write_text(new)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
