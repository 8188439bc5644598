"""Every `swarm ...` command that README.md and docs/ quote names a subcommand that exists and
only flags that subcommand takes, so that a page cannot keep a flag the CLI has dropped."""

from __future__ import annotations

import argparse
import re

import pytest

from swarm.cli import build_parser
from tests.helpers import ROOT

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
SPAN = re.compile(r"`(swarm [^`\n]+)`")
FENCE = re.compile(r"```(?:sh|bash|console)?\n(.*?)```", re.S)
FLAG = re.compile(r"--[a-z][a-z0-9-]*")


def quoted() -> list[tuple[str, str]]:
    """(page, command line) for every command quoted, in code spans and shell blocks."""
    out = []
    for page in PAGES:
        text = page.read_text()
        lines = SPAN.findall(text)
        for block in FENCE.findall(text):
            lines += [ln.strip().lstrip("$ ") for ln in block.splitlines()]
        for ln in lines:
            for part in re.split(r"\s*(?:&&|\||;)\s*", ln.split("#")[0]):
                words = part.split()
                # a quoted output line ('swarm up: error: ...') or an elision is no command
                if words[:1] == ["swarm"] and len(words) > 1 and not words[1].endswith(":") \
                        and words[1] != "...":
                    for alt in words[1].split("/"):  # `swarm stop/resume`
                        out.append((str(page.relative_to(ROOT)),
                                    " ".join(["swarm", alt, *words[2:]])))
    return out


def _subparsers(p: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            return dict(a.choices)
    return {}


def resolve(words: list[str]) -> tuple[argparse.ArgumentParser, str]:
    """The parser a command line's words land on, and its name ('formation set')."""
    p, name = build_parser(), []
    for w in words:
        subs = _subparsers(p)
        if not subs or w not in subs:
            break
        p, name = subs[w], name + [w]
    return p, " ".join(name)


COMMANDS = quoted()


def test_the_pages_quote_commands():
    assert len(COMMANDS) > 100, len(COMMANDS)


@pytest.mark.parametrize("page,line", COMMANDS, ids=[f"{p}:{ln[:60]}" for p, ln in COMMANDS])
def test_each_quoted_command_exists_with_its_flags(page, line):
    words = line.split()[1:]
    if words and words[0] in ("--version", "--help", "-h"):
        return
    p, name = resolve(words)
    assert name, f"{page}: `{line}` names no subcommand"
    known = {s for a in p._actions for s in a.option_strings}
    for flag in FLAG.findall(" ".join(words)):
        assert flag in known, f"{page}: `{line}`: `swarm {name}` has no {flag}"
