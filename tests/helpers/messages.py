"""Sample messages of every wire type, built by any module with the same classes (the msgspec
Structs of swarm.messages, or the old checkers of messages_reference), and one good payload
of each type to mutate: tests/test_messages_fast.py and tests/test_messages_schema.py share
them."""

from __future__ import annotations

import numpy as np

from swarm import messages as m


def samples(mod) -> list:
    f64 = np.float64
    return [
        mod.Sensors(3, 0.06, 0.02, (0.6,) * 9, (0.01, -0.002)),
        mod.Sensors(3, 0.06, 0.02, tuple(np.full(9, 0.5).tolist()), (f64(0.01), f64(0.0)),
                    ((2, 1.5, -0.3), (4, 2.0, 1.0)), 2, True),
        mod.Cmd(7, f64(0.3), -0.1), mod.Cmd(7, 0.3, np.float32(0.25)),
        mod.Pose(1, 0.02, 1.0, 2.0, -3.0, f64(0.3)),
        mod.State(5, 0.1, 0.2, f64(0.3), 0.01, "oblique", 1, np.bool_(False), f64(0.0), 0.3,
                  (f64(0.1), 2.0), (), None, np.float64(1.4)),
        mod.Truth(4, 0.08, {1: (0.0, 1.0, 2.0, 0.3), 12: (f64(1.0), 2.0, 3.0, 0.0)}, ((1.0, 2.0),)),
        mod.Truth(0, 0.0, {}, ()),
        mod.FormationMsg(2, ({"lead": 1, "target": (3.0, 4.0), "rows": {2: (1, 0.5, 1.5)},
                              "name": "x"},)),
        mod.FormationMsg(3, ({"lead": 4, "target": None, "rows": {4: (0, 0.0, 0.0), 5: [4, 1, 2.0]},
                              "name": None}, {"lead": 1, "rows": {1: (0, 0.0, 0.0)}})),
        mod.Event(1.0, "robot_up", 3, {"how": "liveliness", "n": np.int64(2)}),
        mod.Event(2.0, "formation", None, {"version": 3, "why": "command", "ok": True, "x": None}),
        mod.WorldInfo(0.0, "paper-sim", 0.3, "radio", "lockstep", 0.02, (1, 2),
                      ({"kind": "circle", "center": (1.0, 2.0), "radius": 0.5},)),
        mod.WorldInfo(0.0, "khepera", 0.07, "vision", "realtime", 0.05, (1,), (
            {"kind": "rect", "center": [6.0, 0.5], "size": [0.4, 0.2], "angle": 0.3, "velocity": [0.1, 0]},
            {"kind": "polygon", "points": [[0, 0], [2.0, 0.0], [2.0, 2.0]]}), "5e" * 32),
        mod.Control("stop"),
    ]


GOOD = {
    m.Sensors: {"v": 1, "tick": 1, "t": 0.02, "dt": 0.02, "ir": [0.6, 0.5], "odom": [0.1, 0.0],
                "blobs": [[2, 1.0, 0.2]], "fver": 3, "halt": False},
    m.Cmd: {"v": 1, "tick": 1, "speed": 0.1, "omega": 0.0},
    m.Pose: {"v": 1, "tick": 1, "t": 0.02, "x": 1.0, "y": 2.0, "phi": 0.5, "speed": 0.3},
    m.State: samples(m)[5].to_dict(),
    m.Truth: {"v": 1, "tick": 1, "t": 0.02, "robots": {"1": [0.0, 1.0, 2.0, 0.3]},
              "obstacles": [[1.0, 2.0]]},
    m.FormationMsg: samples(m)[9].to_dict(),
    m.Event: samples(m)[10].to_dict(),
    m.WorldInfo: samples(m)[13].to_dict(),
    m.Control: {"v": 1, "order": "stop"},
}
