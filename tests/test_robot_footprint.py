"""What a robot process carries: one runs for every robot of a run, so what it imports and
keeps resident is paid N times (docs/performance.md, memory). It parses its command line
with its own command's parser alone, imports none of the modules that only the other
commands or plugin discovery use, and hands the C heap's free pages back once declared."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from swarm.cli import COMMANDS, build_parser
from tests.helpers import ROOT

# modules a robot must not pull in: the bench (the CLI's `bench` parser), and the package
# metadata plugin discovery reads, with what it brings (email, zipfile, csv)
NOT_IN_A_ROBOT = ("tools.bench", "importlib.metadata", "email", "zipfile", "csv")


def _subparser(p: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_a_command_alone_has_the_arguments_and_help_of_the_whole_parser(command):
    whole, alone = _subparser(build_parser(), command), _subparser(build_parser(command), command)
    assert alone.format_help() == whole.format_help()
    assert ([a.option_strings or a.dest for a in alone._actions]
            == [a.option_strings or a.dest for a in whole._actions])


def test_a_command_alone_builds_no_other_commands_parser():
    sub = next(a for a in build_parser("robot")._actions
               if isinstance(a, argparse._SubParsersAction))
    assert list(sub.choices) == ["robot"]


@pytest.mark.parametrize("argv", [
    ["robot", "--id", "3", "--connect", "tcp/127.0.0.1:7447", "--prefix", "swarm", "--n", "24",
     "--formation", "wedge", "--clock", "realtime", "--seed", "1", "--duration", "3600"],
    ["robot", "--ids", "1-3", "--at", "2=0.5,1,0", "--clock", "lockstep"],
    ["world", "--n", "6", "--clock", "lockstep", "--dt", "0.01"],
    ["supervisor", "--n", "6", "--record", "x.mcap", "--on-failure", "reshape"],
    ["formation", "set", "wedge-5", "--team", "2"],
    ["bench", "--sections", "hosts", "--hosts-n", "24", "--per-process", "24"],
    ["up", "--n", "12", "--robots-per-process", "4", "--record", "r.mcap", "--quiet"],
])
def test_a_command_line_parses_the_same_with_its_parser_alone(argv):
    assert vars(build_parser(argv[0]).parse_args(argv)) == vars(build_parser().parse_args(argv))


def test_a_robot_process_imports_nothing_it_does_not_use():
    """`swarm robot` up to its bus (a stand-in for the session): the scenario, the host, its
    robots, their controllers; then which of NOT_IN_A_ROBOT got imported."""
    code = f"""
import contextlib, sys
import agents.host as h
h.Bus = lambda *a, **k: contextlib.nullcontext(None)
h.Host.run = lambda self: print("robots", [r.id for r in self.robots]) or 0
from swarm.cli import main
rc = main(["robot", "--ids", "1-2", "--n", "6", "--formation", "hexagon", "--clock", "lockstep"])
print("rc", rc)
print("imported", sorted(m for m in {NOT_IN_A_ROBOT!r} if m in sys.modules))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    lines = out.stdout.splitlines()
    assert "robots [1, 2]" in lines and "rc 0" in lines, out.stdout
    assert "imported []" in lines, out.stdout


def test_plugin_discovery_still_reads_the_installed_entry_points():
    """importlib.metadata is imported where the entry points are read, not at import."""
    code = """
import sys
from swarm import plugins
assert "importlib.metadata" not in sys.modules
plugins.available("formations")
print("metadata", "importlib.metadata" in sys.modules)
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["metadata", "True"]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc_trim")
def test_give_back_memory_returns_the_free_heap_pages():
    """Blocks freed in the middle of the heap stay resident until malloc_trim gives their
    pages back: 40 MB freed between kept blocks, and the process shrinks by most of it."""
    code = """
import re
from agents.host import give_back_memory

def rss():
    return int(re.search(r"VmRSS:\\s+(\\d+)", open("/proc/self/status").read()).group(1))

blocks = [bytearray(64 * 1024) for _ in range(1280)]  # under the mmap threshold: the heap
kept = blocks[1::2]
for i in range(0, len(blocks), 2):
    blocks[i] = None
before = rss()
give_back_memory()
print(before - rss(), len(kept))
"""
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr[-2000:]
    freed_kb = int(out.stdout.split()[0])
    assert freed_kb > 20 * 1024, out.stdout
