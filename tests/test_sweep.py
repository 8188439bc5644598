"""`swarm sweep`: a grid of inproc runs whose rows are those of distributed lockstep runs of
the same seeds (real processes over Zenoh), its figures per swept value, its errors."""

from __future__ import annotations

import csv
import json
import signal
import subprocess
import sys
import time

import pytest

from swarm.recording import load, samples
from tests.helpers import ctrl_c_as_from_a_terminal, find_free_port
from tests.helpers.recordings import first_held, formed_by_hand
from tools import report

DURATION = "6"  # s: enough for the seeds' runs to differ in their errors


def _sweep(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "swarm.cli", "sweep", *args],
                          capture_output=True, text=True, timeout=timeout)


def _rows(out) -> list[dict]:
    with open(out / "runs.csv") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.e2e
@pytest.mark.timing  # the distributed runs repeat only if no bounded wait runs out
def test_sweep_rows_equal_distributed_runs(spawn, tmp_path):
    out = tmp_path / "sweep"
    r = _sweep("--n", "6", "--formation", "hexagon", "--duration", DURATION, "--seeds", "1-4",
               "--jobs", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    rows = _rows(out)
    assert [int(x["seed"]) for x in sorted(rows, key=lambda x: int(x["run"]))] == [1, 2, 3, 4]
    finals = {}
    for seed in (1, 2, 3, 4):
        rec = tmp_path / f"d{seed}.mcap"
        child = spawn([sys.executable, "-m", "swarm.cli", "up", "--n", "6", "--formation",
                       "hexagon", "--clock", "lockstep", "--duration", DURATION, "--seed",
                       str(seed), "--quiet", "--record", str(rec), "--listen",
                       f"tcp/127.0.0.1:{find_free_port()}"])
        assert child.wait(timeout=120) == 0, child.err[-10:]
        seg = report.analyse(rec)["teams"][0]["segments"][-1]
        finals[seed] = repr(seg["final_error"])
        row = next(x for x in rows if int(x["seed"]) == seed)
        mine = out / row["recording"]
        assert [s.data for s in samples(mine, ["swarm/world/truth"])] == \
            [s.data for s in samples(rec, ["swarm/world/truth"])], seed
    assert {int(x["seed"]): x["final_error"] for x in rows} == finals
    assert len(set(finals.values())) == 4  # the seeds' runs differ: the equality means something
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] and len(summary["runs"]) == 4
    assert (out / "all.png").stat().st_size > 0


def test_sweep_over_a_value_plots_each_value(tmp_path):
    out = tmp_path / "sweep"
    r = _sweep("--n", "3", "--formation", "triangle", "--duration", "4", "--seeds", "1-2",
               "--set", "params.t_delta=1.5,4.0", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    rows = _rows(out)
    assert sorted((x["seed"], x["params.t_delta"]) for x in rows) == [
        ("1", "1.5"), ("1", "4.0"), ("2", "1.5"), ("2", "4.0")]
    summary = json.loads((out / "summary.json").read_text())
    assert [g["value"] for g in summary["by_value"]["params.t_delta"]] == [1.5, 4.0]
    assert all(g["runs"] == 2 for g in summary["by_value"]["params.t_delta"])
    assert (out / "params.t_delta.png").stat().st_size > 0
    # the value is the scenario's: the two values' runs differ
    assert len({x["final_error"] for x in rows}) == 4


def test_sweep_formed_columns_and_summary_match_the_recordings(tmp_path):
    """The `formed`, `time_to_formation` and `held_from` columns and the summary's aggregate,
    against times computed by hand from each run's recording (tests/helpers/recordings.py,
    the report's rule written again). Seeds 1, 3 and 4 of a 20 s triangle form (at 3.26, 3.30 and 3.42 s)
    and stay formed to the end, so "formed" means the same whether it is "formed once" or
    "formed and held to the end". The same seeds over 4 s never form (3.26 s + the 1 s hold
    > 4 s)."""
    out = tmp_path / "sweep"
    r = _sweep("--n", "3", "--formation", "triangle", "--duration", "20", "--seeds", "1,3,4",
               "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    rows = {int(x["seed"]): x for x in _rows(out)}
    assert sorted(rows) == [1, 3, 4]
    mine = {}
    for seed, row in rows.items():
        good = formed_by_hand(load(out / row["recording"]))
        t0 = first_held(good)
        assert t0 is not None and all(ok for t, ok in good if t >= t0 - 1e-9), \
            f"seed {seed}: not formed and held by hand ({t0})"
        mine[seed] = t0  # the run's one S is in force from t = 0
        assert row["formed"] == "True", row
        assert float(row["time_to_formation"]) == pytest.approx(t0, abs=1e-6), (seed, row)
        assert float(row["held_from"]) == pytest.approx(t0, abs=1e-6), (seed, row)  # no break
    assert mine == pytest.approx({1: 3.26, 3: 3.30, 4: 3.42}, abs=0.005)  # the docstring's
    (agg,) = json.loads((out / "summary.json").read_text())["by_value"]["all"]
    times = sorted(mine.values())
    assert (agg["runs"], agg["formed"], agg["success_rate"]) == (3, 3, 1.0)
    # percentiles as one of the values (inverted CDF): of three, the 2nd and the 3rd
    assert agg["time_to_formation_p50"] == pytest.approx(times[1], abs=1e-6)
    assert agg["time_to_formation_p90"] == pytest.approx(times[2], abs=1e-6)
    errs = [float(x["error_last_10s"]) for x in rows.values()]
    assert agg["error_last_10s_mean"] == pytest.approx(sum(errs) / 3)
    # too short to form: no row says formed, no time, and the summary counts none
    short = tmp_path / "short"
    r = _sweep("--n", "3", "--formation", "triangle", "--duration", "4", "--seeds", "1,3,4",
               "--out", str(short))
    assert r.returncode == 0, r.stderr[-2000:]
    for row in _rows(short):
        assert first_held(formed_by_hand(load(short / row["recording"]))) is None
        assert (row["formed"], row["time_to_formation"], row["held_from"]) == ("False", "", ""), row
    (agg,) = json.loads((short / "summary.json").read_text())["by_value"]["all"]
    assert (agg["runs"], agg["formed"], agg["success_rate"]) == (3, 0, 0.0)
    assert agg["time_to_formation_p50"] is None


@pytest.mark.parametrize("setting, named", [
    ("params.nonsense=1,2", "params.nonsense"),
    ("params.t_delta=1.5,-1", "params.t_delta"),
    ("team[2].start.spacing=1", "team[2]"),
    ("wrong=1", "wrong"),
])
def test_sweep_bad_set_is_one_line_exit_2(tmp_path, setting, named):
    r = _sweep("--n", "3", "--formation", "triangle", "--duration", "1", "--seeds", "1",
               "--set", setting, "--out", str(tmp_path / "o"), timeout=60)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0], lines
    assert not (tmp_path / "o" / "runs.csv").exists()


def test_sweep_ctrl_c_keeps_what_finished(tmp_path):
    out = tmp_path / "sweep"
    p = subprocess.Popen([sys.executable, "-m", "swarm.cli", "sweep", "--n", "3", "--formation",
                          "triangle", "--duration", "2", "--seeds", "1-200", "--jobs", "2",
                          "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=ctrl_c_as_from_a_terminal)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (
                not (out / "runs.csv").exists() or len(_rows(out)) < 2):
            time.sleep(0.2)
        assert len(_rows(out)) >= 2, "no run finished"
        p.send_signal(signal.SIGINT)  # what Ctrl-C sends the command (its workers ignore it)
        _, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 130, err[-2000:]
    rows = _rows(out)
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and summary["runs_planned"] == 200
    assert 2 <= len(summary["runs"]) < 200
    assert sorted(r["run"] for r in summary["runs"]) == sorted(int(r["run"]) for r in rows)
    assert "stopped:" in err
