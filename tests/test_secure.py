"""`--secure`: per-run credentials and the router's access-control list, on a real router."""

from __future__ import annotations

import stat
import sys
import threading
import time

import pytest

from swarm import secure
from swarm.bus import Bus, BusError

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


def test_no_credentials_no_connection(secured):
    s, ep = secured
    with pytest.raises(BusError):
        Bus(ep, connect_timeout=2.0).close()
    with pytest.raises(BusError):
        Bus(ep, user="robot-1", password="wrong", connect_timeout=2.0).close()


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
