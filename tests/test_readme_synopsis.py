"""The README's command synopsis (the ``` block under "## Command line") against the
argument parser, read at run time: every flag the synopsis shows for a command is one the
parser takes, every option of the parser appears in the synopsis, and a flag written with
its choices (`--target vulkan|gl|trace`) lists exactly the parser's choices."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from wgshlb.cli.command_line import build_parser

ROOT = Path(__file__).resolve().parent.parent
FLAG = re.compile(r"(?<![\w-])(--?[a-z][\w-]*)")
CHOICES = re.compile(r"(--?[a-z][\w-]*) ([\w-]+(?:\|[\w-]+)+)")
TOP = "wgshlb"  # the synopsis' name for the options of `wgshlb` itself (--version)


def synopsis_block(readme: str) -> list[str]:
    """The lines of the first ``` block after the "## Command line" heading."""
    section = readme.split("\n## Command line\n", 1)[1]
    return section.split("```", 2)[1].splitlines()[1:]


def synopsis_usages(lines: list[str]) -> dict[str, list[str]]:
    """Each command's usage text: its `wgshlb COMMAND ...` lines and their `[...]`
    continuation lines; the descriptions (indented prose) are left out. `wgshlb --FLAG`
    counts under TOP."""
    usages: dict[str, list[str]] = {}
    current = None
    for line in lines:
        if line.startswith("wgshlb "):
            usage = line[len("wgshlb "):].split("   ", 1)[0]  # the description follows
            word = usage.split()[0]
            current = TOP if word.startswith("-") else word
            usages.setdefault(current, []).append(usage)
        elif current is not None and line.strip().startswith("["):
            usages[current].append(line.strip())
    return usages


def parser_options() -> dict[str, list[argparse.Action]]:
    """Each command's options (and TOP's), without -h/--help."""
    parser = build_parser()
    found = {TOP: parser._actions}
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            found.update((name, sub._actions) for name, sub in action.choices.items())
    return {command: [a for a in actions if a.option_strings
                      and not isinstance(a, argparse._HelpAction)]
            for command, actions in found.items()}


USAGES = synopsis_usages(synopsis_block((ROOT / "README.md").read_text()))
OPTIONS = parser_options()


def test_the_synopsis_shows_every_command_of_the_parser() -> None:
    assert sorted(USAGES) == sorted(OPTIONS)


@pytest.mark.parametrize("command", sorted(OPTIONS))
def test_every_flag_in_the_synopsis_is_one_the_parser_takes(command: str) -> None:
    text = " ".join(USAGES.get(command, []))
    taken = {flag for action in OPTIONS[command] for flag in action.option_strings}
    assert sorted(set(FLAG.findall(text)) - taken) == [], f"wgshlb {command}: not in the parser"


@pytest.mark.parametrize("command", sorted(OPTIONS))
def test_every_option_of_the_parser_is_in_the_synopsis(command: str) -> None:
    shown = set(FLAG.findall(" ".join(USAGES.get(command, []))))
    missing = [action.option_strings[-1] for action in OPTIONS[command]
               if not shown & set(action.option_strings)]
    assert missing == [], f"wgshlb {command}: the README's synopsis omits them"


@pytest.mark.parametrize("command", sorted(OPTIONS))
def test_choices_in_the_synopsis_are_the_parsers(command: str) -> None:
    written: dict[str, set[str]] = {}
    for usage in USAGES.get(command, []):
        for flag, choices in CHOICES.findall(usage):
            written.setdefault(flag, set()).update(choices.split("|"))
    for action in OPTIONS[command]:
        if action.choices is None:
            continue
        shown = [written[flag] for flag in action.option_strings if flag in written]
        assert shown == [set(map(str, action.choices))], \
            f"wgshlb {command} {action.option_strings[-1]}: the synopsis lists {shown}"
