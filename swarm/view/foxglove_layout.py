"""A layout for Foxglove's app (Layouts > Import from file): the arena from above, the
formation errors against simulated time, and each robot's path speed.

The file format is the app's own export (a panel config per id, and a mosaic tree of the
ids); only the channels `swarm foxglove` and a recording carry are named, so that the same
layout serves a live swarm and an opened MCAP file.
"""

from __future__ import annotations

import json

from swarm.errors import InputError
from swarm.topics import Topics

ARENA, ERRORS, SPEEDS, EVENTS = "3D!swarm-arena", "Plot!swarm-errors", "Plot!swarm-speeds", \
    "RawMessages!swarm-events"
SCENE, METRICS = "/viz/scene", "/viz/metrics"


def _series(value: str, label: str, x: str = "receiveTime") -> dict:
    return {"value": value, "enabled": True, "timestampMethod": x, "label": label}


def layout(robots: int = 6, teams: int = 1, prefix: str = "swarm") -> dict:
    """The layout for a run of `robots` robots (ids 1..robots) in `teams` teams."""
    if not 1 <= robots <= 64:
        raise InputError(f"--robots: between 1 and 64 robots in one layout, got {robots}")
    if not 1 <= teams <= 8:
        raise InputError(f"--teams: between 1 and 8, got {teams}")
    t = Topics(prefix)
    errors = []
    for k in range(teams):
        errors += [_series(f"{METRICS}.formation_error[{k}]", f"team {k + 1}: formation error (m)"),
                   _series(f"{METRICS}.relative_error[{k}]",
                           f"team {k + 1}: relative error (good under 0.1)")]
    plot = {"showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "floating", "isSynced": True, "sidebarDimension": 240}
    return {
        "configById": {
            ARENA: {
                # a top view of the world frame, where every entity of /viz/scene lives
                "cameraState": {"perspective": False, "distance": 30, "phi": 0,
                                "thetaOffset": 0, "target": [0, 0, 0],
                                "targetOffset": [10, 0, 0], "targetOrientation": [0, 0, 0, 1],
                                "fovy": 45, "near": 0.5, "far": 5000},
                "followMode": "follow-none", "followTf": "world",
                "scene": {"enableStats": False},
                "topics": {SCENE: {"visible": True}},
                "layers": {},
            },
            ERRORS: {"title": "Formation error", "paths": errors, "minYValue": 0,
                     "xAxisVal": "custom",
                     "xAxisPath": {"value": f"{METRICS}.t", "enabled": True}, **plot},
            SPEEDS: {"title": "Path speed (m/s)", "xAxisVal": "timestamp",
                     "paths": [_series(f"{t.state(i)}.speed", f"R{i}")
                               for i in range(1, robots + 1)], **plot},
            EVENTS: {"topicPath": t.event, "diffEnabled": False,
                     "expansion": "all"},
        },
        "globalVariables": {},
        "userNodes": {},
        "playbackConfig": {"speed": 1},
        "layout": {"direction": "row", "splitPercentage": 55, "first": ARENA,
                   "second": {"direction": "column", "splitPercentage": 40, "first": ERRORS,
                              "second": {"direction": "column", "splitPercentage": 60,
                                         "first": SPEEDS, "second": EVENTS}}},
    }


def dumps(robots: int = 6, teams: int = 1, prefix: str = "swarm") -> str:
    return json.dumps(layout(robots, teams, prefix), indent=2) + "\n"
