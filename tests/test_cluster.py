"""`swarm sweep --cluster`: runs as tasks on a real `dask scheduler` and two `dask worker`
processes, each in its own scratch folder (as on its own host): the rows are those of the
same sweep with --jobs, a worker killed mid-run loses no row, recordings stay on the workers
unless --fetch-recordings; `--cluster local:N` and Ctrl-C; exit 2 without the extra."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from swarm.recording import samples
from tests.helpers import ROOT, find_free_port, wait_for

DURATION = "20"  # s simulated: a run lasts long enough on a worker for it to be killed mid-run
SEEDS = "1-6"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}  # the workers and the client run this tree


def _sweep_args(*args: str) -> list[str]:
    return [sys.executable, "-m", "swarm.cli", "sweep", "--n", "6", "--formation", "hexagon",
            *args]


def _rows(out: Path) -> list[dict]:
    if not (out / "runs.csv").exists():
        return []
    with open(out / "runs.csv") as fh:
        return list(csv.DictReader(fh))


def _same(rows: list[dict]) -> dict[int, dict]:
    """Rows by seed, less the wall time (the one column a host's load changes)."""
    return {int(r["seed"]): {k: v for k, v in r.items() if k != "wall_s"} for r in rows}


def _truth(rec: Path) -> list[bytes]:
    return [s.data for s in samples(rec, ["swarm/world/truth"])]


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    """The sweep on this host's pool (--jobs 2): what the cluster's rows must equal."""
    out = tmp_path_factory.mktemp("jobs") / "sweep"
    r = subprocess.run(_sweep_args("--duration", DURATION, "--seeds", SEEDS, "--jobs", "2",
                                   "--out", str(out)), capture_output=True, text=True,
                       timeout=240, cwd=ROOT)
    assert r.returncode == 0, r.stderr[-2000:]
    return out


@pytest.fixture
def dask_processes():
    """start(args, cwd) -> Popen in its own session, its output in cwd/log.txt; each is killed
    with its whole group (a worker's nanny and its worker process) at teardown."""
    procs: list[subprocess.Popen] = []

    def start(args: list[str], cwd: Path) -> subprocess.Popen:
        cwd.mkdir(parents=True, exist_ok=True)
        with open(cwd / "log.txt", "w") as log:
            p = subprocess.Popen(args, cwd=cwd, env=ENV, stdin=subprocess.DEVNULL, stdout=log,
                                 stderr=subprocess.STDOUT, start_new_session=True)
        procs.append(p)
        return p

    try:
        yield start
    finally:
        for p in procs:
            kill_group(p)


def kill_group(p: subprocess.Popen) -> None:
    try:
        os.killpg(p.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    p.wait(timeout=20)


# the two tests that compare with `baseline` run on one xdist worker, so that the baseline
# sweep (module scope) runs once, not once a worker
@pytest.mark.xdist_group("cluster")
@pytest.mark.e2e
def test_cluster_rows_equal_jobs_and_a_lost_worker_loses_no_row(baseline, dask_processes,
                                                                 spawn, tmp_path):
    import distributed

    address = f"tcp://127.0.0.1:{find_free_port()}"
    dask_processes([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host",
                    "127.0.0.1", "--port", address.rsplit(":", 1)[1], "--no-dashboard"],
                   tmp_path / "scheduler")
    workers = {}
    for name in ("w1", "w2"):  # each in its own folder: a relative --out lands there
        workers[name] = dask_processes(
            [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1",
             "--name", name, "--no-dashboard", "--local-directory", str(tmp_path / name / "dask")],
            tmp_path / name)
    with distributed.Client(address, timeout="60s") as c:
        c.wait_for_workers(2, timeout=120)

    client_dir = tmp_path / "client"
    client_dir.mkdir()
    out, w1_runs = client_dir / "sweep", tmp_path / "w1" / "sweep" / "runs"
    p = spawn(_sweep_args("--duration", DURATION, "--seeds", SEEDS, "--cluster", address,
                          "--fetch-recordings", "--out", "sweep"), env=ENV, cwd=client_dir)

    def w1_mid_run():  # a recording begun on w1 whose result has not come back
        here = {f.name for f in (out / "runs").glob("*.mcap")}
        return {f.name for f in w1_runs.glob("*.mcap")} - here or p.proc.poll() is not None
    wait_for(w1_mid_run, 180, "a run under way on worker w1", p)
    assert p.proc.poll() is None and len(_rows(out)) < 6, "the sweep ended before w1 was killed"
    kill_group(workers["w1"])
    assert p.wait(timeout=240) == 0, p.err[-20:]
    rows, want = _rows(out), _rows(baseline)
    assert len(rows) == 6  # once each: the lost run resubmitted, no row twice
    assert _same(rows) == _same(want)
    assert len({r["final_error"] for r in rows}) == 6  # the seeds differ: equality means something
    assert json.loads((out / "summary.json").read_text())["complete"]
    for r in want:  # fetched: every recording here, the truth byte for byte the pool's
        assert _truth(out / r["recording"]) == _truth(baseline / r["recording"]), r["seed"]

    # without --fetch-recordings the recordings stay where the worker (w2, the one left) ran
    r = subprocess.run(_sweep_args("--duration", "5", "--seeds", "1-2", "--cluster", address,
                                   "--out", "kept"), cwd=client_dir, env=ENV,
                       capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    assert len(_rows(client_dir / "kept")) == 2
    assert not list((client_dir / "kept" / "runs").glob("*.mcap"))
    assert len(list((tmp_path / "w2" / "kept" / "runs").glob("*.mcap"))) == 2

    # gauntlet through the same machinery: its judged rows and scenario files come back
    r = subprocess.run([sys.executable, "-m", "swarm.cli", "gauntlet", "--seeds", "1",
                        "--families", "random-start", "--cluster", address, "--out", "g"],
                       cwd=client_dir, env=ENV, capture_output=True, text=True, timeout=180)
    assert r.returncode == 0, r.stderr[-2000:]
    g = json.loads((client_dir / "g" / "gauntlet.json").read_text())
    assert g["complete"] and [x["family"] for x in g["runs"]] == ["random-start"]


@pytest.mark.xdist_group("cluster")
@pytest.mark.e2e
def test_local_cluster_rows_equal_jobs_and_ctrl_c_cancels_the_rest(baseline, spawn, tmp_path):
    out = tmp_path / "sweep"
    p = spawn(_sweep_args("--duration", DURATION, "--seeds", "1-60", "--cluster", "local:2",
                          "--out", str(out)))
    wait_for(lambda: len(_rows(out)) >= 2 or p.proc.poll() is not None, 180, "two rows", p)
    assert p.proc.poll() is None, p.err[-20:]
    kids = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True,
                          text=True).stdout.split()
    assert kids  # the local cluster's worker processes
    p.proc.send_signal(signal.SIGINT)  # what Ctrl-C sends the command
    assert p.wait(timeout=60) == 130, p.err[-20:]
    assert any(line.startswith("stopped:") for line in p.err)
    summary = json.loads((out / "summary.json").read_text())
    assert not summary["complete"] and 2 <= len(summary["runs"]) < 60
    got, want = _same(_rows(out)), _same(_rows(baseline))
    common = set(got) & set(want)  # the first seeds go first
    assert common and {s: got[s] for s in common} == {s: want[s] for s in common}
    wait_for(lambda: not any(Path(f"/proc/{k}").exists() for k in kids), 30,
             "the local cluster's processes to end")


@pytest.mark.parametrize("command", [["sweep", "--n", "3", "--formation", "triangle",
                                      "--seeds", "1"],
                                     ["gauntlet", "--seeds", "1"], ["reproduce"]])
def test_cluster_without_the_extra_is_one_line_exit_2(tmp_path, command):
    code = ("import sys; sys.modules['distributed'] = None; from swarm.cli import main; "
            "sys.exit(main(sys.argv[1:]))")
    r = subprocess.run([sys.executable, "-c", code, *command, "--cluster", "local:2", "--out",
                        str(tmp_path / "o")], capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [
        f"swarm {command[0]}: error: --cluster: needs the cluster extra: pip install "
        f"'swarm[cluster]'"]
    assert not (tmp_path / "o").exists()
