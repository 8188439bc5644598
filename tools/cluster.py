"""Sweeps on a Dask distributed cluster: `--cluster ADDRESS` of `swarm sweep`, `swarm gauntlet`
and `swarm reproduce` (docs/multi-host.md, "Sweeps over hosts").

    A$ dask scheduler --port 8786
    B$ dask worker tcp://A:8786 --nworkers 4 --nthreads 1
    A$ swarm sweep ... --cluster tcp://A:8786 --out DIR [--fetch-recordings]
    $  swarm sweep ... --cluster local:4          # a cluster of 4 worker processes here

`Pool` is what tools/sweep.py's run_all needs of a pool (imap_unordered, terminate, join):
each job is a task running the very `run_job` a local pool runs, so a run is the same bytes
on any host. Results come back as they finish; the scheduler resubmits the runs of a worker
it loses (up to its `allowed-failures`), and each job's result is taken once. A run writes
its files under the sweep's folder as the worker sees it (a relative --out is under the
worker's working directory); what the run's post step lists in `outputs` (reproduce's
figures), and with `fetch` its recording, come back with the result and are written here.
`distributed` is the optional extra `swarm[cluster]`, imported only when --cluster is given.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import re
import socket
import sys
import uuid
from pathlib import Path

from swarm.errors import InputError

NEEDS = "--cluster: needs the cluster extra: pip install 'swarm[cluster]'"
CONNECT_TIMEOUT = "20s"
_ADDRESS = re.compile(r"^(?:[a-z]+://)?[^\s:/]+:\d{1,5}$")


def _distributed():
    try:
        import distributed
    except ImportError:
        raise InputError(NEEDS) from None
    return distributed


def _local_workers(address: str) -> int | None:
    """N of 'local:N', None for a scheduler's address."""
    if not address.startswith("local:"):
        return None
    n = address.partition(":")[2]
    if not n.isdigit() or int(n) < 1:
        raise InputError(f"--cluster {address}: expected local:N with N >= 1 worker processes")
    return int(n)


def check(address: str | None, fetch: bool = False) -> None:
    """Before any run: a well-formed --cluster, and the extra installed."""
    if address is None:
        if fetch:
            raise InputError("--fetch-recordings: only with --cluster (on this host the "
                             "recordings are already here)")
        return
    if _local_workers(address) is None and not _ADDRESS.match(address):
        raise InputError(f"--cluster {address}: expected a scheduler's address "
                         f"(tcp://HOST:PORT) or local:N")
    _distributed()


def _remote(fn, job, fetch: bool) -> dict:
    """In the worker: the job as a local pool runs it, on this host's filesystem."""
    if job.engine == "distributed":
        # the client's free port and scenario path mean nothing on this host (and a lost
        # worker's `swarm up` may still hold that port here)
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        path = job.path if job.path and Path(job.path).is_file() else ""
        job = dataclasses.replace(job, port=port, path=path)
    Path(job.out, job.folder).mkdir(parents=True, exist_ok=True)
    res = fn(job)
    names = [*res.pop("outputs", ()), *([res["row"]["recording"]] if fetch else [])]
    # a gauntlet's passed run has removed its recording: nothing to send
    res["files"] = {n: Path(job.out, n).read_bytes() for n in names
                    if Path(job.out, n).is_file()}
    return res


def _write(out: str, files: dict[str, bytes]) -> None:
    """A run's files under `out` here: whole or not at all (on a shared filesystem the
    worker's own file is replaced by the same bytes)."""
    for name, data in files.items():
        path = Path(out, name)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.part")
        tmp.write_bytes(data)
        tmp.replace(path)


class Pool:
    """A Dask client (and, for local:N, its local cluster) standing in for run_all's pool."""

    def __init__(self, address: str, fetch: bool = False):
        distributed = _distributed()
        self.fetch = fetch
        self._futures: list = []
        self._local = None
        n = _local_workers(address)
        try:
            if n is not None:
                # one thread a worker: a run holds its core, as a process of the local pool
                self._local = distributed.LocalCluster(
                    n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                    silence_logs=logging.ERROR)
            self.client = distributed.Client(self._local or address, timeout=CONNECT_TIMEOUT,
                                             set_as_default=False)
        except (OSError, TimeoutError) as e:
            self.terminate()
            raise InputError(f"--cluster {address}: no scheduler answered ({e}); is "
                             f"`dask scheduler` running there?") from None
        threads = sum(self.client.nthreads().values())
        self.where = (f"on {n} local workers" if n is not None else
                      f"on {address} ({len(self.client.nthreads())} workers, {threads} threads)")
        if not threads:
            print(f"swarm: {address} has no worker yet: runs wait for `dask worker {address}`",
                  file=sys.stderr)

    def imap_unordered(self, fn, jobs):
        """fn(job) for every job as a task, longest first as given; results as they end."""
        distributed = _distributed()
        jobs = list(jobs)
        tag = uuid.uuid4().hex[:8]  # a rerun of the sweep is new work, not a cached result
        self._futures = [
            self.client.submit(_remote, fn, job, self.fetch, key=f"swarm-run-{tag}-{job.index}",
                               pure=False, priority=len(jobs) - i)
            for i, job in enumerate(jobs)]
        by_key = {f.key: job for f, job in zip(self._futures, jobs, strict=True)}
        seen: set[int] = set()
        for fut, res in distributed.as_completed(self._futures, loop=self.client.loop,
                                                       with_results=True):
            job = by_key[fut.key]
            fut.release()  # its result (a recording, perhaps) leaves the worker's memory
            if job.index in seen:
                continue
            seen.add(job.index)
            _write(job.out, res.pop("files"))
            yield res

    def terminate(self) -> None:
        """Cancel what is left, then close the client and the local cluster."""
        client = getattr(self, "client", None)
        if client is not None:
            try:
                if self._futures:
                    client.cancel(self._futures, force=True)
            finally:
                client.close()
        if self._local is not None:
            self._local.close()

    def join(self) -> None:
        pass
