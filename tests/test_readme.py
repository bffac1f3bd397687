"""The README and docs/ say what is true: the commands they quote exist, the files they name
are there, the links resolve, and the library example runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from companion.cli import build_parser

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]


def _subcommands() -> dict[str, set[str]]:
    parser = build_parser()
    action = next(a for a in parser._actions if a.dest == "command")
    commands = {}
    for name, sub in action.choices.items():
        nested = [a for a in sub._actions if a.dest == "target"]
        commands[name] = set(nested[0].choices) if nested else set()
    return commands


def test_every_command_the_readme_quotes_exists():
    commands = _subcommands()
    quoted = re.findall(r"(?:`|bin/)companion ([a-z][a-z0-9-]+)(?: ([a-z]+))?", README.read_text())
    assert quoted
    for name, target in quoted:
        assert name in commands, f"README quotes `companion {name}`, which does not exist"
        if commands[name] and target and not target.startswith("cbf|"):
            assert target in commands[name] or target in ("run",), f"companion {name} {target}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_file_and_link_a_page_names_exists(page: Path):
    text = page.read_text()
    base = page.parent
    missing = []
    for link in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
        if not link.startswith("http") and not (base / link).exists():
            missing.append(link)
    for path in re.findall(r"`((?:scripts|examples|config|systemd|docs|\.ci)/[\w./-]+)`", text):
        if "*" not in path and not (ROOT / path).exists():
            missing.append(path)
    assert missing == []


def test_the_readme_is_a_front_page_not_the_manual():
    assert len(README.read_text().splitlines()) <= 300


def test_library_example_runs_and_the_filter_acts():
    library = ROOT / "docs" / "library.md"
    blocks = re.findall(r"```python\n(.*?)```", library.read_text(), re.S)
    assert blocks, "docs/library.md has no python example"
    namespace: dict = {}
    exec(compile(blocks[0], str(library), "exec"), namespace)
    result = namespace["result"]
    assert result.active == ("collision_barrier",)
    assert result.u_safe[1] > 0.0
