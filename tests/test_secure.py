"""`--secure`: per-run credentials and the router's access-control list, on a real router."""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from swarm import secure
from swarm.bus import Bus, BusError
from tests.helpers import ROOT, find_free_port
from tests.helpers.recordings import why_runs_differ
from tests.helpers.runs import LEADERS_SCENARIO

ROUTER = r'''
import json, sys
from swarm.bus import run_router
from swarm import secure
from pathlib import Path
d, ep = Path(sys.argv[1]), sys.argv[2]
s = secure.RunSecrets(d, d / "users.txt", d / "acl.json", {})
run_router([ep], extra=secure.router_extra(s),
           ready=lambda eps: print("router listening on", *eps, flush=True))
'''


@pytest.fixture
def secured(tmp_path, spawn, free_port):
    s = secure.make_run_secrets(tmp_path / "run", [1, 2, 3])
    ep = f"tcp/127.0.0.1:{free_port}"
    router = spawn([sys.executable, "-c", ROUTER, str(s.dir), ep])
    router.expect("router listening on", timeout=20)
    return s, ep


def login(s, ep, user):
    return Bus(ep, user=user, password=s.users[user], connect_timeout=3.0)


def delivered(s, ep, sender: str, key: str, listener: str = "monitor") -> bool:
    got = threading.Event()
    with login(s, ep, listener) as rx, login(s, ep, sender) as tx:
        rx.subscribe(key, lambda k, p, a: got.set())
        time.sleep(0.3)
        for _ in range(5):
            tx.put(key, b"\x81\xa1v\x01")
            if got.wait(0.3):
                return True
    return False


def test_secrets_are_owner_only(tmp_path):
    s = secure.make_run_secrets(tmp_path / "run", [1, 2])
    for p in [s.dir, s.dictionary, s.acl, s.credentials("robot-1")]:
        mode = stat.S_IMODE(p.stat().st_mode)
        assert mode & 0o077 == 0, (p, oct(mode))
    assert secure.read_credentials(s.credentials("world")) == ("world", s.users["world"])
    assert len(set(s.users.values())) == len(s.users)  # one password each


@pytest.mark.timing
def test_no_credentials_no_connection(secured):
    s, ep = secured
    with pytest.raises(BusError):
        Bus(ep, connect_timeout=2.0).close()
    with pytest.raises(BusError):
        Bus(ep, user="robot-1", password="wrong", connect_timeout=2.0).close()


@pytest.mark.timing
def test_only_the_right_identity_publishes(secured):
    s, ep = secured
    assert delivered(s, ep, "supervisor", "swarm/formation")  # the one who may
    assert delivered(s, ep, "robot-2", "swarm/robot/2/cmd")
    assert delivered(s, ep, "world", "swarm/robot/1/sensors")
    # a robot's identity on S, on another robot's keys, on sensors and truth: nothing
    assert not delivered(s, ep, "robot-2", "swarm/formation")
    assert not delivered(s, ep, "robot-2", "swarm/robot/3/cmd")
    assert not delivered(s, ep, "robot-2", "swarm/robot/3/pose")
    assert not delivered(s, ep, "robot-2", "swarm/robot/1/sensors")
    assert not delivered(s, ep, "robot-2", "swarm/world/truth")
    assert not delivered(s, ep, "control", "swarm/formation")


# --- `swarm up --secure`: the whole swarm on a locked-down router ----------------------------

def _cred_file(child) -> str:
    line = next(x for x in child.err if "SWARM_CREDENTIALS=" in x)
    return line.split("SWARM_CREDENTIALS=", 1)[1].strip()


@pytest.mark.timing  # as tests/test_lockstep_leaders.py: the two runs must not time out a wait
@pytest.mark.e2e
def test_secure_lockstep_run_equals_a_plain_one(spawn, tmp_path):
    """The ACL lets through all the swarm needs, late leaders' cached broadcasts included:
    a secured lockstep run with a formation change and a kill repeats the plain one exactly."""
    from swarm.recording import samples

    sc = tmp_path / "s.toml"
    sc.write_text(LEADERS_SCENARIO)
    truths, errs = [], []
    for flags in ([], ["--secure"]):
        rec = tmp_path / f"r{len(truths)}.mcap"
        up = spawn([sys.executable, "-m", "swarm.cli", "up", *flags, "--quiet", "--scenario",
                    str(sc), "--listen", f"tcp/127.0.0.1:{find_free_port()}", "--record", str(rec)])
        assert up.wait(timeout=90) == 0, up.err[-10:]
        truths.append([s.data for s in samples(rec, ["swarm/world/truth"])])
        errs.append(up.err)
    assert len(truths[1]) == 250
    assert truths[0] == truths[1], why_runs_differ(tmp_path / "r0.mcap", tmp_path / "r1.mcap", errs)
    cred = Path(_cred_file(up))
    assert not cred.parent.exists()  # the run's secrets go with the run


@pytest.mark.timing
@pytest.mark.e2e
def test_secure_swarm_up_shuts_out_strangers_and_obeys_control(spawn, free_port):
    ep = f"tcp/127.0.0.1:{free_port}"
    up = spawn([sys.executable, "-m", "swarm.cli", "up", "--secure", "--n", "3", "--formation",
                "triangle", "--clock", "realtime", "--duration", "60", "--listen", ep])
    deadline = time.monotonic() + 40
    while time.monotonic() < deadline and not any("tick" in x and "robots 3/3" in x
                                                  for x in up.err):
        time.sleep(0.3)
    cred = _cred_file(up)
    assert stat.S_IMODE(Path(cred).stat().st_mode) & 0o077 == 0
    with pytest.raises(BusError):  # no credentials: no session at all
        Bus(ep, connect_timeout=2.0).close()

    def cli(*args, creds=True):
        env = {**os.environ, secure.CRED_ENV: cred} if creds else {
            k: v for k, v in os.environ.items() if k != secure.CRED_ENV}
        return subprocess.run([sys.executable, "-m", "swarm.cli", *args, "--connect", ep],
                              capture_output=True, text=True, timeout=30, env=env, cwd=ROOT)

    st = cli("status", "--json")
    assert st.returncode == 0, st.stderr
    robots = json.loads(st.stdout)["robots"]
    assert sorted(int(i) for i, r in robots.items() if r["alive"]) == [1, 2, 3]
    assert cli("status", creds=False).returncode != 0
    kill = cli("kill", "3")
    assert kill.returncode == 0, kill.stderr
    deadline = time.monotonic() + 15  # the supervisor's order reached robot 3 through the ACL
    while time.monotonic() < deadline and json.loads(cli("status", "--json").stdout)[
            "robots"]["3"]["alive"]:
        time.sleep(0.5)
    assert not json.loads(cli("status", "--json").stdout)["robots"]["3"]["alive"]
    up.proc.send_signal(signal.SIGTERM)
    assert up.wait(timeout=30) == 0, up.err[-5:]
    assert not Path(cred).parent.exists()
