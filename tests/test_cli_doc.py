"""docs/cli.md against the argument parser (issue 22 item 3): every flag of every subcommand is documented in that
command's rows of the command table, and the page names no flag the parser lacks.

A row `| \\`zetagen CMD ...\\` | ... |` documents CMD's flags. A code span inside it that starts with another command's
name (`generate --law exact` in ops's row) is about that command, and its flags are checked against that command.
"""
from __future__ import annotations

import argparse
import re

import pytest
from conftest import ROOT

from generator.cli import parser

PAGE = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
FLAG = re.compile(r"--[a-z][a-z0-9-]*")


def _commands() -> dict[str, set[str]]:
    """Each subcommand's long flags (argparse's own --help left out), and "" for the top level's."""
    p = parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    flags = lambda q: {o for a in q._actions for o in a.option_strings if o.startswith("--") and o != "--help"}  # noqa: E731
    return {"": flags(p), **{name: flags(q) for name, q in sub.choices.items()}}


COMMANDS = _commands()


def _documented() -> dict[str, set[str]]:
    """The flags the page's command table gives each command, attributed as the module's docstring says."""
    out: dict[str, set[str]] = {name: set() for name in COMMANDS}
    for line in PAGE.splitlines():
        m = re.match(r"\| `zetagen ([a-z-]+)", line)
        if not m:
            continue
        own = m.group(1)
        for i, span in enumerate(re.findall(r"`([^`]*)`", line)):
            words = span.removeprefix("zetagen ").split()
            about = words[0] if i > 0 and words and words[0] in COMMANDS and words[0] != own else own
            out[about] |= set(FLAG.findall(span))
        # flags outside code spans (none today) are the row's own
        out[own] |= set(FLAG.findall(re.sub(r"`[^`]*`", "", line)))
    return out


DOCUMENTED = _documented()


@pytest.mark.parametrize("command", sorted(c for c in COMMANDS if c))
def test_every_flag_of_the_command_is_documented_and_none_invented(command):
    assert COMMANDS[command] - DOCUMENTED[command] == set(), f"docs/cli.md: zetagen {command}'s row lacks these flags"
    assert DOCUMENTED[command] - COMMANDS[command] == set(), f"docs/cli.md: zetagen {command}'s row names flags it lacks"


def test_the_top_level_flags_are_documented_and_every_flag_on_the_page_exists():
    assert "`zetagen --version`" in PAGE and COMMANDS[""] == {"--version"}
    known = set().union(*COMMANDS.values()) | {"--help"}
    zetagen_text = re.sub(r"`python [^`]*`", "", PAGE)  # a benchmark script's own flags (`python benchmarks/x.py --joints`)
    assert set(FLAG.findall(zetagen_text)) - known == set(), "docs/cli.md names flags no command has"


def test_the_check_can_fail():
    """A flag the parser has and the rows lack, and one the rows have and the parser lacks, are both caught."""
    assert "--overwrite" in COMMANDS["generate"] and "--overwrite" in DOCUMENTED["generate"]
    assert "--margins" in COMMANDS["simulate"] and "--margins" not in COMMANDS["verify"]
    fake = dict(COMMANDS, verify=COMMANDS["verify"] | {"--invented"})
    assert fake["verify"] - DOCUMENTED["verify"] == {"--invented"}
    assert DOCUMENTED["ops"] >= {"--zeta-sweep"} and "--law" not in DOCUMENTED["ops"]  # `generate --law exact` is generate's
    assert "--law" in DOCUMENTED["generate"]
