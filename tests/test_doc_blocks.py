"""Every table a page quotes from a JSON (`<!-- KIND: FILE.json -->` blocks: the reproduction
summary, the gauntlet's tables, the drift table, sweeps, the bandwidth, Foxglove and view
figures, a report's formation table, truth digests) is the one that JSON renders, and the
figures quoted in the prose of README.md and docs/ are the JSON's that measured them (kept
under docs/: bench runs, sweeps, `swarm report --json`, and the figures tests keep with
SWARM_FIGURES, tests/helpers/figures.py), so that a page and its figures cannot drift apart.
Two tests run a lockstep command again in one process and compare it with what is kept.
`python -m tools.doc_blocks PAGE` brings a page's blocks up to date after a new run."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys

import pytest

from tests.helpers import ROOT
from tools import doc_blocks, reproduce

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
QUOTED = [(p, *b) for p in PAGES for b in doc_blocks.blocks(p.read_text())]
REPRO = ROOT / "docs" / "reproduction.md"
DOC = json.loads((ROOT / "docs" / "reproduction" / "reproduce.json").read_text())


def test_the_reproduction_page_quotes_its_tables():
    kinds = {k for p, k, _, _ in QUOTED if p == REPRO}
    assert kinds == {"reproduce", "gauntlet", "gauntlet-sizes", "drift"}, kinds


@pytest.mark.parametrize("page,kind,name,body", QUOTED,
                         ids=[f"{p.name}:{k}:{n}" for p, k, n, _ in QUOTED])
def test_each_quoted_table_is_its_json(page, kind, name, body):
    assert body == doc_blocks.rendered(kind, name), (
        f"{page.name}: the {kind} table of {name} differs from its JSON; "
        f"python -m tools.doc_blocks {page.relative_to(ROOT)}")


def test_the_per_seed_page_is_the_json():
    page = (ROOT / "docs" / "reproduction" / "checks.md").read_text()
    assert page == reproduce.checks_page(DOC)


def test_every_figure_the_prose_quotes_is_measured():
    """A time, length or share quoted in "What differs, and why" is in the JSON's summary or
    its checks: a prose figure left from an older run fails here."""
    text = REPRO.read_text()
    prose = text[text.index("### What differs, and why"):text.index("## The gauntlet")]
    measured = "\n".join(reproduce.summary(DOC)) + reproduce.checks_page(DOC)
    figures = re.findall(r"(?<![\d.])-?\d+\.\d+ (?:m|s)\b", prose)
    assert len(figures) > 10, figures
    for a, b, unit in re.findall(r"(\d+\.\d+)-(\d+\.\d+) (m|s)\b", prose):  # ranges: both ends
        figures += [f"{a} {unit}", f"{b} {unit}"]
    missing = [f for f in figures if f not in measured]
    assert not missing, f"docs/reproduction.md quotes figures no run measured: {missing}"


# --- figures in the prose, against the JSON they were measured into ---------------------------

def kept(name: str):
    """A JSON file kept under docs/."""
    return json.loads((ROOT / "docs" / name).read_text())


def prose(page: str) -> str:
    """A page's text with its line breaks and runs of spaces as single spaces."""
    return " ".join((ROOT / page).read_text().split())


def assert_quotes(page: str, *phrases: str) -> None:
    text = prose(page)
    missing = [p for p in phrases if " ".join(p.split()) not in text]
    assert not missing, f"{page} does not say, as its source has it: {missing}"


BENCH = "bench/2026-12-24.json"


def test_the_multi_host_digests_are_those_a_run_gives_now(tmp_path):
    """The kept digests are the same for the split run and the single one, and the in-process
    engine (the same truth, byte for byte) gives that digest today."""
    from tools import truth_digest
    split, single = kept("multi-host/truth.json")
    assert split["sha256"] == single["sha256"] and split["truth_samples"] == 500
    rec = tmp_path / "inproc.mcap"
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc",
                        "--scenario", str(ROOT / "scenarios" / "hexagon-random.toml"),
                        "--duration", "10", "--record", str(rec), "--quiet"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    now = truth_digest.digest(str(rec))
    assert (now["truth_samples"], now["sha256"]) == (split["truth_samples"], split["sha256"])


def test_the_multi_host_prose_figures_are_the_jsons():
    cut = kept("multi-host/cut-link.json")
    rt, ls = kept("multi-host/split-realtime.json"), kept("multi-host/split-lockstep.json")
    bench = kept(BENCH)
    lock6 = bench["lockstep"]["6"]
    router = {n: bench["lockstep"][n]["processes"]["router"]["cpu_ms_per_tick"] for n in ("6", "48")}
    per_robot_tick = [router["6"] / 6, router["48"] / 48]
    robot_ticks = [int(n) * v["window_tick_rate"] for n, v in bench["lockstep"].items()]

    def key(doc, kind):  # mean payload of one per-robot key a tick
        xs = [v for k, v in doc["bandwidth"]["per_key_bytes_per_tick"].items()
              if k.endswith("/" + kind)]
        return sum(xs) / len(xs)

    def per_s(doc, way):
        return doc["wire_per_robot_per_tick"][way] * doc["world"]["ticks_per_s"] / 1000

    both = per_s(rt, "in") + per_s(rt, "out")
    trunk = key(rt, "sensors") + key(rt, "cmd")
    assert_quotes(
        "docs/multi-host.md",
        f"lost {cut['lost_after_cut_ms']} ms after the cut, back {cut['back_after_up_ms']} ms",
        f"together {lock6['processes']['total']['cpu_ms_per_tick']:.2f} ms at six robots",
        f"p50 {bench['realtime']['6']['world']['latency_p50_ms']:.2f} ms, p99 "
        f"{bench['realtime']['6']['world']['latency_p99_ms']:.2f} ms for six robots",
        f"load average at {rt['load_average'][0]}",
        f"it was p50 {rt['world']['latency_p50_ms']:.1f} ms, p99 {rt['world']['latency_p99_ms']:.1f}"
        f" ms, and {rt['world']['late_ticks']} of {rt['ticks']} ticks were late",
        f"its sensors ({key(ls, 'sensors'):.0f} B a tick in lockstep, {key(rt, 'sensors'):.0f} B in"
        " realtime", f"its leader's pose ({key(ls, 'pose'):.0f} B)",
        f"its command ({key(ls, 'cmd'):.0f} B), pose ({key(ls, 'pose'):.0f} B) and state "
        f"({key(ls, 'state'):.0f} B a tick", f"truth ({ls['bandwidth']['truth_per_tick']:.0f} B a tick",
        f"between about {round(min(robot_ticks), -2):.0f} and {round(max(robot_ticks), -2):.0f}"
        " robot-ticks",
        f"4000 x {(ls['wire_per_robot_per_tick']['in'] + ls['wire_per_robot_per_tick']['out']) / 1000:.2f}"
        f" kB",
        f"50 x {per_s(rt, 'out'):.1f} = {50 * per_s(rt, 'out') / 1000:.2f} MB/s in and 50 x "
        f"{per_s(rt, 'in'):.1f} = {50 * per_s(rt, 'in') / 1000:.2f} MB/s out, about "
        f"{50 * both * 8 / 1000:.0f} Mbit/s",
        f"about {min(per_robot_tick):.2f}-{max(per_robot_tick):.2f} ms a robot-tick",
        f"{router['6']:.2f} ms a tick at six robots, {router['48']:.2f} ms at 48",
        f"1000 x {both:.1f} kB/s = {both:.1f} MB/s, about {round(both * 8, -2):.0f} Mbit/s",
        f"({bench['recorder']['over_zenoh']['messages_per_s']} messages/s behind Zenoh)",
        f"({trunk:.0f} B a robot-tick of payload in realtime: {trunk * 50 * 50 / 1e6:.2f} MB/s)",
        f"1000 x {trunk:.0f} B x 50 = {trunk * 1000 * 50 / 1e6:.1f} MB/s")
    # what the page says of the bench's realtime runs
    late = {n: v["world"]["late_ticks"] for n, v in bench["realtime"].items()}
    assert late["48"] < 0.01 * bench["realtime"]["48"]["world"]["ticks"]  # "under 1 %"
    assert late["96"] > 0.01 * bench["realtime"]["96"]["world"]["ticks"]  # "fell behind"


def _span(xs, fmt: str) -> str:
    return f"{min(xs):{fmt}}-{max(xs):{fmt}}"


def test_the_reliability_faults_table_is_the_jsons():
    fd, cut = kept("reliability/failure-detection.json"), kept("multi-host/cut-link.json")
    world, rr = kept("reliability/world-killed.json"), kept("reliability/router-restart.json")
    sk = kept("reliability/supervisor-kills.json")
    soak = kept("chaos/soak.json")
    sup = [f for f in soak["faults"] if f["kind"] == "supervisor"]
    window = {k: [w["to"] - w["from"] for w in soak["recording"]["windows"]
                  if w["cause"].startswith(k)] for k in ("supervisor", "router")}
    assert len(window["supervisor"]) == len(sup) == soak["supervisor_restarts"]
    assert_quotes(
        "docs/reliability.md",
        f"SIGKILLed, {fd['sigkill_kills']} times | its liveliness token vanishes",
        f"p50 {fd['sigkill_lost_p50_ms']} ms, p99 {fd['sigkill_lost_p99_ms']} ms to the event",
        f"lost after {fd['sigstop_lost_ms']} ms; `robot_up` again "
        f"{fd['sigcont_up_after_freeze_ms'] - fd['sigstop_lost_ms']} ms after SIGCONT",
        f"lost after {cut['lost_after_cut_ms']} ms (lease {cut['lease_ms']} ms); back "
        f"{cut['back_after_up_ms']} ms after the link came up",
        f"stop commands {_span(world['stop_command_after_last_sensors_ms'].values(), 'd')} ms "
        "after each robot's last sensor message",
        f"supervisor SIGKILLed, {sk['kills']} times in one run",
        f"recordings end p50 {sk['recording_ends_before_kill_s']['p50']:.2f} s, max "
        f"{sk['recording_ends_before_kill_s']['max']:.2f} s before the kill over {sk['kills']} kills",
        f"made all {sk['recovered']} complete",
        f"robots moved {_span(sk['moved_over_gaps_m'].values(), '.1f')} m in all over the gaps, "
        f"p50 {sk['gaps_p50_s']:.2f} s each",
        f"held again {_span([f['recovery_s'] for f in sup], '.2f')} s after the kill; the "
        f"recording lacks {_span(window['supervisor'], '.1f')} s of truth around each kill (the "
        f"{len(sup)} supervisor kills",
        f"truth again {rr['truth_after_restart_ms']} ms after the router's restart, every robot's "
        f"commands {rr['every_robots_cmd_after_restart_ms']} ms",
        f"Each supervisor kill cost the recording {_span(window['supervisor'], '.1f')} s of truth, "
        f"each router restart {_span(window['router'], '.1f')} s")
    assert sk["recovered"] == sk["kills"]


def test_the_view_page_says_what_the_bench_measured_of_96_robots():
    rate = kept(BENCH)["lockstep"]["96"]["window_tick_rate"]
    assert_quotes("docs/view.md", f"A lockstep swarm of 96 robot processes runs at {rate:.1f} ticks/s")
    assert kept(BENCH)["realtime"]["96"]["world"]["late_ticks"] > 0  # "a realtime one falls behind"


def test_the_reliability_bad_input_and_foreign_s_figures_are_the_jsons():
    lock, rt = kept("reliability/fuzz-lockstep.json"), kept("reliability/fuzz-realtime.json")
    plain, secure = kept("reliability/foreign-plain.json"), kept("reliability/foreign-secure.json")
    ms = plain["override_ms"]
    assert lock["truth_identical"] and lock["samples"] == 30000 and lock["run_s"] == 30
    assert plain["override_ms"]["not_overridden"] == 0 and plain["highest_is_supervisors"]
    assert secure["foreign_s"] == secure["robots_dropped"] == secure["world_bad_samples"] == 0
    assert rt["states_off_supervisor_s"] == plain["states_off_supervisor_s"] == 0
    assert_quotes(
        "docs/reliability.md",
        f"the fuzzer `{lock['fuzzer']}`, the world dropped the {lock['world_bad_samples']} it got, "
        f"and the supervisor overrode {lock['foreign_formation_events']} valid foreign S",
        f"the fuzzer `{rt['fuzzer']}`", f"{rt['truth_ticks']} truth ticks; mean error over the "
        f"last 10 s {rt['error_last_10s_m']:.3f} m; the world dropped and counted "
        f"{rt['world_bad_samples']}; the supervisor overrode {rt['foreign_formation_events']} "
        f"valid foreign S ({rt['foreign_formation_events']} `foreign_formation` events)",
        f"{plain['foreign_s']} foreign S, {plain['foreign_formation_events']} `foreign_formation` "
        f"events, each overridden: the supervisor's next S {ms['median']:.2f} ms later (median, "
        f"max {ms['max']:.2f} ms, recording time), {plain['override_ticks_max']} world ticks later",
        f"the highest version at the end ({plain['highest_version']}) is the supervisor's",
        f"leader of the column S; mean error over the last 10 s {plain['error_last_s']:.3f} m",
        f"the world none; mean error over the last 10 s {secure['error_last_s']:.3f} m",
        f"the {ms['median']:.2f} ms (median; {ms['max']:.2f} ms at most) of (b)")
    assert plain["sent"] == plain["foreign_s"] and secure["sent"] == 10


def test_the_failures_page_is_its_jsons():
    fd = kept("reliability/failure-detection.json")
    lf = {r["run"].removeprefix("lf-"): r for r in kept("failures/leader-failure.json")["runs"]}
    late = kept("failures/late-failure-seed1.json")["runs"][0]["last_s"][0]
    assert_quotes("docs/failures.md",
                  f"{fd['sigkill_kills']} times: time to the supervisor's `robot_lost` event | p50 "
                  f"{fd['sigkill_lost_p50_ms']} ms, p99 {fd['sigkill_lost_p99_ms']} ms",
                  f"(lease {fd['lease_ms']} ms) | declared lost after {fd['sigstop_lost_ms']} ms")
    for name, r in lf.items():  # each row of the table, its numbers as the JSON has them
        back = ("never above it" if r["max_after"] < 0.15 else
                "never" if r["settled_at"] is None else f"{r['settled_at']:.1f} s")
        row = next(ln for ln in (ROOT / "docs" / "failures.md").read_text().splitlines()
                   if ln.startswith(f"| `{name}` |"))
        assert row.endswith(f"| {r['mean_before']:.3f} m | {r['max_after_20s']:.3f} m | "
                            f"{r['max_after']:.3f} m (t = {r['max_after_t']:.1f} s) | {back}"
                            + (", then again after the detour" if name == "hex3-body" else "")
                            + f" | {r['end']:.3f} m |"), row
        assert r["t_end"] == 79.98 and r["mean_before"] > 0  # "at 80 s"
    hex3, ra, body = lf["hex3"], lf["reassign"], lf["hex3-body"]
    assert ra["s_changes"] == hex3["s_changes"] == [39.98]
    assert ra["max_after_20s"] < 0.15 and hex3["max_after_20s"] < 0.15  # "under 10 %"
    assert (ra["last_s"][0]["6"][:2], hex3["last_s"][0]["6"][:2]) == ([5, 0.7854], [4, -0.7854])
    assert (ra["last_s"][0]["3"][2], hex3["last_s"][0]["3"][2]) == (2.121, 2.12)
    assert late["5"][0] == 1 and late["6"][0] == 5
    # "is back under 0.15 m at ...": reshape re-forms, later than S_penta
    assert lf["reshape"]["settled_at"] > lf["penta"]["settled_at"] and lf["reshape"]["end"] < 0.15
    assert_quotes("docs/failures.md",
                  f"({ra['max_after_20s']:.3f} against {hex3['max_after_20s']:.3f} m at worst",
                  f"both new S come at t = {ra['s_changes'][0]:.2f} s",
                  f"error peaks at {lf['reshape']['max_after']:.3f} m as the new S comes and is "
                  f"back under 0.15 m at {lf['reshape']['settled_at']:.1f} s",
                  f"S_penta's is at {lf['penta']['settled_at']:.1f} s",
                  f"lifts the error to {body['max_after']:.3f} m near t = {body['max_after_t']:.1f} s",
                  f"leader ({late['5'][2]:.2f} m, {math.degrees(late['5'][1]):.1f} deg)")


README_RUN = ["--n", "6", "--formation", "hexagon", "--clock", "lockstep", "--duration", "60",
              "--seed", "1"]


def test_the_readme_run_kept_is_the_run_the_command_gives_now(tmp_path):
    """The README's first command, in one process (the same truth, byte for byte): the kept
    digest, and the report's formation figures."""
    from tools import report, truth_digest
    rec = tmp_path / "run.mcap"
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "up", "--engine", "inproc", *README_RUN,
                        "--record", str(rec), "--quiet"], capture_output=True, text=True,
                       timeout=120, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    now, was = truth_digest.digest(str(rec)), kept("recordings/run-truth.json")
    assert (now["truth_samples"], now["sha256"]) == (was["truth_samples"], was["sha256"])
    assert report.analyse(rec)["teams"] == kept("recordings/run-report.json")["teams"]


def _leaves_agree(shown, full, path="") -> list[str]:
    """Where an abridged JSON example differs from the full JSON (a float as rounded there)."""
    if isinstance(shown, dict):
        return [d for k, v in shown.items()
                for d in (_leaves_agree(v, full[k], f"{path}.{k}") if k in full else [f"{path}.{k}"])]
    if isinstance(shown, list):
        return ([f"{path}: {len(shown)} items, {len(full)} kept"] if len(shown) != len(full) else
                [d for i, (a, b) in enumerate(zip(shown, full, strict=True))
                 for d in _leaves_agree(a, b, f"{path}[{i}]")])
    if isinstance(shown, float):
        places = len(repr(shown).split(".")[1])
        return [] if isinstance(full, (int, float)) and round(full, places) == shown else [
            f"{path}: {shown} against {full}"]
    return [] if shown == full else [f"{path}: {shown!r} against {full!r}"]


def test_the_report_json_the_recordings_page_shows_is_the_kept_one():
    text = (ROOT / "docs" / "recordings.md").read_text()
    part = text[text.index("`--json` prints one object:"):]
    shown = json.loads(part[part.index("```json\n") + 8:part.index("\n```", part.index("```json\n"))])
    assert not _leaves_agree(shown, kept("recordings/run-report.json"))


def test_the_readme_figures_are_the_jsons():
    rep, truth = kept("recordings/run-report.json"), kept("recordings/run-truth.json")
    (seg,) = rep["teams"][0]["segments"]
    eng = kept(BENCH)["engine"]["distributed_readme"]
    stop = max(kept("reliability/world-killed.json")["stop_command_after_last_sensors_ms"].values())
    repro = kept("reproduction/reproduce.json")
    assert seg["held"] and stop <= 450  # "held to the end"; "stop ... within 0.45 s"
    assert_quotes(
        "README.md",
        f"{eng['wall_s']:.1f} s of wall time, {eng['ticks_per_s']:.0f} ticks/s, recording included",
        f"the shape whole) at {seg['formed_at']:.2f} s and held to the end; mean formation error "
        f"{seg['mean_error']:.3f} m once formed",
        f"sha256 of the {truth['truth_samples']} truth payloads {truth['sha256'][:16]}",
        f"the same {truth['truth_samples']} truth samples",
        f"`{repro['command']}` ran them all, ten seeds each, in {repro['wall_s']:.0f} s here")
    assert repro["command"] == "swarm reproduce --seeds 10"
    sk = kept("reliability/supervisor-kills.json")
    assert_quotes("docs/recordings.md",
                  f"60 s of sim time in {eng['wall_s']:.1f} s on two cores",
                  f"{sk['recording_ends_before_kill_s']['max']:.2f} s at most over {sk['kills']} kills")


def test_the_performance_prose_is_its_bench_json():
    """The machine paragraph and "What limits it": each figure is the bench JSON's."""
    b = kept(BENCH)
    mach, lock, real = b["machine"], b["lockstep"], b["realtime"]
    v = mach["versions"]
    late = {n: r["world"]["late_ticks"] for n, r in real.items()}
    h100 = b["hosts"]["100"]["25"]
    robots = [r["processes"]["robot"] for r in real.values()]
    assert_quotes(
        "docs/performance.md",
        f"{mach['nproc']} cores ({mach['cpu']}, virtualised), Python {mach['python']}, eclipse-zenoh "
        f"{v['eclipse-zenoh']}, numpy {v['numpy']}, msgpack {v['msgpack']}, mcap {v['mcap']}; commit "
        f"{mach['commit']}, {mach['date']} UTC, load average {mach['loadavg_start']:.1f} when the run "
        f"began (the realtime runs of 96 and 128 robots load it to {mach['loadavg_end']:.0f} by the end)",
        f"The whole suite took {b['wall_s']:.0f} s",
        f"N = 6 about {lock['6']['processes']['total']['cpu_ms_per_tick']:.1f} ms over two cores, "
        f"against {1000 / b['floor']['single_process']['6']['ticks_per_s']:.2f} ms in one process",
        f"100 robots in {100 // h100['per_process']} processes of {h100['per_process']} keep up at 50 Hz",
        f"a hosted robot costs about "
        f"{h100['processes']['robot']['pss_mb_mean'] / h100['per_process']:.1f} MB",
        f"everything, about {b['wall_s'] / 60:.0f} minutes")
    assert max(n for n in map(int, late) if late[str(n)] == 0) == 24 and late["96"] > 0  # up to 24
    assert late["48"] < 0.01 * real["48"]["world"]["ticks"]  # "under 1 % of the ticks at 48"
    assert 100 * h100["world"]["late_ticks"] / h100["world"]["ticks"] < 1  # "keep up"
    assert all(round(r["rss_mb_mean"] / 5) * 5 == 55 for r in robots)  # "about 55 MB resident"
    assert all(0.4 < r["pss_mb_mean"] / r["rss_mb_mean"] < 0.6 for r in robots)  # "half is shared"
    eng = b["engine"]  # "more than ten times faster"; "about even with Robotarium's" loop at
    # six, "half as fast again at twenty"; "12 % slower" as plain Python
    assert eng["inproc_hexagon"]["ticks_per_s"] / eng["distributed_readme"]["ticks_per_s"] > 10
    assert 0.9 < eng["ratio_wall"] < 1.15 and 1.4 < eng["ratio_wall_20"] < 1.7
    plain = eng["inproc_100_obstacles_plain"]["ticks_per_s"] / eng["inproc_100_obstacles"]["ticks_per_s"]
    assert round(100 * (1 - plain)) == 12


def test_the_getting_started_rates_are_the_benchs():
    """'a few hundred ticks a second for six robots on two cores, where one process stepping
    everything makes thousands'."""
    b = kept(BENCH)
    assert "a few hundred ticks a second for six robots on two cores" in prose("docs/getting-started.md")
    assert 200 <= b["lockstep"]["6"]["window_tick_rate"] < 1000 and b["machine"]["nproc"] == 2
    assert b["engine"]["inproc_hexagon"]["ticks_per_s"] >= 2000


def test_the_tuning_prose_is_its_sweeps():
    tri, hex1 = ({(r["params.v_cruise"], r["params.t_delta"]): r for r in kept(f"tuning/{n}.json")["runs"]}
                 for n in ("triangle-column", "hex1-line"))
    assert_quotes("docs/tuning.md",
                  f"T_Delta = 4 s brings hex1 into formation at {hex1[0.4, 4.0]['held_from']:.2f} s "
                  f"at 0.4 m/s (Fig. 28: about 15 s to 20 s), the triangle at "
                  f"{tri[0.4, 4.0]['held_from']:.2f} s",
                  f"T_Delta = 1.5 s ({hex1[0.4, 1.5]['held_from']:.2f} s and "
                  f"{tri[0.4, 1.5]['held_from']:.2f} s)")
    assert 15 <= hex1[0.4, 4.0]["held_from"] <= 20  # "(Fig. 28: about 15 s to 20 s)"


def test_the_reproduction_page_times_are_the_jsons():
    g = kept("gauntlet/report.json")
    assert_quotes("docs/reproduction.md", f"took {DOC['wall_s']:.0f} s of wall time on two cores",
                  f"({g['runs_planned']} runs, {g['wall_s'] / 60:.0f} minutes on two cores)")


def test_the_count_of_bad_scenarios_is_the_tests():
    import ast
    tree = ast.parse((ROOT / "tests" / "test_scenario_check.py").read_text())
    (bad,) = [n.value for n in tree.body if isinstance(n, ast.Assign)
              and any(getattr(t, "id", None) == "BAD" for t in n.targets)]
    assert_quotes("docs/reliability.md", f"`tests/test_scenario_check.py` has {len(bad.elts)} bad scenarios")


def test_the_foxglove_windows_are_the_jsons():
    rt, rec = kept("foxglove/realtime.json"), kept("foxglove/recording.json")
    assert_quotes("docs/foxglove.md", f"for {rt['window_s']:.0f} s of a realtime swarm and "
                  f"{rec['window_s']:.0f} s of a recording")


def test_the_vision_prose_is_its_sweeps():
    """docs/paper.md says every hexagon run holds with and without the camera's errors, as
    the kept sweep has them."""
    runs = kept("vision/hexagon.json")["runs"]
    failed = [(r["vision.noise"], r["seed"]) for r in runs
              if r["held_from"] is None or r["collisions"]]
    assert not failed, f"the page says every seed holds; these do not: {failed}"
    assert_quotes("docs/paper.md", "With the camera's errors and without, every hexagon seed "
                  "forms and holds to the end.")


def test_the_robot_memory_prose_is_its_bench_json():
    """docs/performance.md's robot process memory after the table is the kept hosts run's."""
    one = kept("bench/robot-memory.json")["hosts"]["24"]["1"]["processes"]["robot"]
    assert_quotes("docs/performance.md", f"holds PSS {one['pss_mb_max']:.1f} MB at most",
                  f"(RSS {one['rss_mb_max']:.1f} MB; docs/bench/robot-memory.json")
