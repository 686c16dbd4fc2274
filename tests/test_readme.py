"""The README documents every command-line option, and CI runs its test command."""

import re
from pathlib import Path

import pytest

from texfuse.cli import build_parser

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def _subparsers():
    parser = build_parser()
    action = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    return action.choices


@pytest.mark.parametrize("command", sorted(_subparsers()))
def test_every_option_is_documented(command):
    sub = _subparsers()[command]
    missing = [opt for a in sub._actions for opt in a.option_strings
               if opt.startswith("--") and opt != "--help" and f"`{opt}" not in README]
    assert not missing, f"README does not document {command} {missing}"


def test_quick_start_has_the_two_commands_and_ci_runs_the_test_one():
    quick = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands = re.findall(r"```\n(.*?)\n```", quick, flags=re.S)
    assert commands == ['pip install . && texfuse demo -o demo-out', 'pip install ".[test]" && python -m pytest']
    assert commands[1] in (ROOT / ".ci" / "run").read_text()


def test_option_tables_come_from_the_parameter_dataclasses():
    from texfuse.cli._docs import blocks, option_table
    from texfuse.params import STAGES

    found = blocks(README)
    assert sorted(found) == sorted(STAGES), "the README needs one generated table per stage"
    for section, table in found.items():
        assert table == option_table(section), (f"README's {section} table is out of date: "
                                                "run python -m texfuse.cli._docs README.md")
