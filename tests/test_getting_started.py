"""docs/getting-started.md works as written: every command of its ```sh blocks runs, in
order, in one empty folder, with the files its `<!-- file: NAME -->` blocks hold; the
servers (`# runs until Ctrl-C`) answer on their port and stop on Ctrl-C; and the error lines
its troubleshooting quotes are the ones the commands print.

Only what a shared test machine needs is changed: each swarm listens on a free port instead
of 7447 and each server serves on one instead of its default."""

from __future__ import annotations

import csv
import re
import shlex
import signal
import socket
import sys

import pytest

from tests.helpers import ROOT, find_free_port, wait_for

PAGE = (ROOT / "docs" / "getting-started.md").read_text()
BLOCK = re.compile(r"(?:<!-- file: (?P<file>\S+) -->\n)?```(?P<lang>\w+)\n(?P<body>.*?)```", re.S)
SERVER = "runs until Ctrl-C"
INSTALL = ("python3 -m venv", "pip install")


def steps() -> list[tuple[str, str, str]]:
    """("file", name, text) and ("run", command line, comment), in page order."""
    out = []
    for m in BLOCK.finditer(PAGE):
        if m["file"]:
            out.append(("file", m["file"], m["body"]))
        elif m["lang"] == "sh":
            for line in m["body"].splitlines():
                cmd, _, comment = line.partition("#")
                if cmd.strip():
                    out.append(("run", cmd.strip(), comment.strip()))
    return out


def argv(line: str, port: int) -> list[str]:
    """The command as this interpreter runs it, on its own free port."""
    words = shlex.split(line)
    assert words[0] == "swarm", line
    words = [sys.executable, "-m", "swarm.cli", *words[1:]]
    if words[3] == "up" and "--engine" not in words:
        words += ["--listen", f"tcp/127.0.0.1:{port}"]
    if words[3] in ("view", "foxglove"):
        words += ["--port", str(port)]
    return words


def answers(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


# what a command's output must show beyond exit 0, by the command's start
EXPECT = {
    "swarm report run.mcap": ["held from", "complete"],
    "swarm report kill.mcap": ["robot 1"],
    "swarm formation show my-wedge.toml": ["my-wedge: lead robot 1, 4 robots"],
    "swarm scenario list": ["hexagon-random"],
    "swarm foxglove --layout swarm-layout.json": ["wrote swarm-layout.json"],
    "swarm scenario check posts.toml": ["posts.toml: valid"],
}


@pytest.mark.e2e
@pytest.mark.timeout(600)
def test_every_command_of_the_page_runs(tmp_path, spawn):
    ran = []
    for kind, what, extra in steps():
        if kind == "file":
            (tmp_path / what).write_text(extra)
            continue
        if what.startswith(INSTALL):  # the suite runs installed already
            continue
        port = find_free_port()
        if SERVER in extra:
            child = spawn(argv(what, port), cwd=tmp_path)
            wait_for(lambda p=port: answers(p), 60, f"{what!r} to serve", child)
            child.proc.send_signal(signal.SIGINT)
            assert child.wait(timeout=30) in (0, 130), (what, child.err[-5:])
        else:
            child = spawn(argv(what, port), cwd=tmp_path)
            rc = child.wait(timeout=300)
            assert rc == 0, (what, child.err[-8:])
            text = "\n".join(child.out + child.err)
            for needle in EXPECT.get(what, []):
                assert needle in text, (what, needle, text[-2000:])
        ran.append(what)
    assert len(ran) >= 10, ran
    assert (tmp_path / "figures").is_dir() and any((tmp_path / "figures").iterdir())
    with open(tmp_path / "sweep" / "runs.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 4


def quoted_errors() -> list[str]:
    """The error lines the troubleshooting section quotes (its ```text blocks)."""
    return [m["body"].strip() for m in BLOCK.finditer(PAGE) if m["lang"] == "text"]


def test_the_quoted_errors_are_the_real_ones(tmp_path, spawn):
    in_use, no_router = quoted_errors()
    port = find_free_port()
    with socket.socket() as s:  # the port held, as another swarm would
        s.bind(("127.0.0.1", port))
        s.listen()
        child = spawn(argv("swarm up --n 3 --formation line --duration 2", port), cwd=tmp_path)
        assert child.wait(timeout=60) == 2
    assert child.err[-1] == in_use.replace("7447", str(port))
    port = find_free_port()
    child = spawn([sys.executable, "-m", "swarm.cli", "status", "--connect",
                   f"tcp/127.0.0.1:{port}"], cwd=tmp_path)
    assert child.wait(timeout=60) == 1
    assert child.err[-1] == no_router.replace("7447", str(port))
