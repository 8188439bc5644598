"""The figures a test measures, kept for the page that quotes them.

Run a test with `SWARM_FIGURES=DIR` (e.g. `SWARM_FIGURES=docs/reliability python -m pytest
-n 0 -s TEST`) and each `keep(name, ...)` it calls writes DIR/NAME.json: the figures, the
command that measured them, when, and the load average of the machine then. Without the
variable `keep` does nothing. tests/test_doc_blocks.py checks that a page's figures are the
ones its JSON holds.
"""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

FIGURES = "SWARM_FIGURES"


def keep(name: str, test: str, **figures) -> None:
    folder = os.environ.get(FIGURES)
    if not folder:
        return
    path = Path(folder) / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"command": f"SWARM_FIGURES={folder} python -m pytest -n 0 -s {test}",
           "measured": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
           "machine": f"{os.cpu_count()} cores, Python {platform.python_version()}",
           "load_average": [round(x, 1) for x in os.getloadavg()], **figures}
    path.write_text(json.dumps(doc, indent=1) + "\n")
