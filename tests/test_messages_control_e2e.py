"""A running supervisor decodes its control requests with the strict request Structs: a robot id
of 2.9, true or "3" is refused with an error naming the field, and nothing is done."""

from __future__ import annotations

import signal

import msgpack
import pytest

from swarm import messages as m
from swarm.bus import Bus, BusError
from swarm.topics import Topics
from tests.helpers import swarm_pids, up, wait_for

pytestmark = pytest.mark.e2e


def test_supervisor_refuses_loose_ids_naming_the_field(spawn, free_port):
    child = up(spawn, free_port, "--n", "3", "--formation", "triangle", "--clock", "realtime",
               "--duration", "60")
    ep = f"tcp/127.0.0.1:{free_port}"
    wait_for(lambda: swarm_pids(f"robot --id 3 --connect {ep}"), 30, "robots")
    with Bus(ep, connect_timeout=5.0) as bus:
        def ask(req) -> dict:
            payload = req.to_wire() if isinstance(req, m.Request) else msgpack.packb(req)
            return m.unpack(bus.query(Topics().query_control, payload, timeout=5.0)[0])

        def all_alive() -> bool:
            try:
                return all(r["alive"] for r in ask(m.Status())["robots"].values())
            except BusError:  # the supervisor is not answering yet
                return False

        wait_for(all_alive, 30, "the supervisor, and every robot alive")
        v0 = ask(m.Status())["version"]
        for op in ("kill", "stop", "resume"):
            for bad in (2.9, True, "3", None):
                reply = ask({"op": op, "id": bad})
                assert reply["ok"] is False and reply["error"].startswith("request.id: Expected `int`"), reply
        for req, where in (({"op": "kill", "id": 2, "remove": "yes"}, "request.remove"),
                           ({"op": "formation", "spec": "line", "team": True}, "request.team"),
                           ({"op": "event", "index": -1}, "request.index"),
                           ({"op": "event", "index": 10**6}, "request.index"),
                           ({"op": "reboot"}, "request.op"), ([1], "request")):
            reply = ask(req)
            assert reply["ok"] is False and reply["error"].startswith(where), reply
        st = ask(m.Status())
        assert st["version"] == v0 and all(r["alive"] for r in st["robots"].values())  # nothing done
        reply = ask(m.Stop(2))
        assert reply == {"ok": True, "did": "robot 2: stop"}
        assert ask(m.Kill(9)) == {"ok": False, "error": "ID: robot 9 is not in the swarm"}
    child.proc.send_signal(signal.SIGTERM)
    assert child.wait(timeout=30) == 0
