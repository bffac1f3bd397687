"""The layering of the packages: imports point down, never up, and product code never imports
the simulation. Read from the source (every ``import`` and ``from`` of ``companion``,
top-level or inside a function), so a lazy import counts as much as any other.

    core                              the mathematics: no I/O, no clocks, no asyncio
    config  safety  native_threads  security  analysis  odometry
    edges                             PX4, the operator channel, systemd, the Zenoh session
    perception  flightlog  teleop  host_checks
    app                               the composition root and the tick
    sim                               the mocked PX4, physics, the simulated LiDAR, scenes
    bench                             benchmarks
    commands                          one module per subcommand
    cli                               the dispatcher
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "companion"
LAYERS = [
    {"core"},
    {"config", "safety", "native_threads", "security", "analysis", "odometry"},
    {"edges"},
    {"perception", "flightlog", "teleop", "host_checks"},
    {"app"},
    {"sim"},
    {"bench"},
    {"commands"},
    {"cli"},
]
RANK = {room: rank for rank, rooms in enumerate(LAYERS) for room in rooms}
PRODUCT = {room for room, rank in RANK.items() if rank <= RANK["app"]}


def _room(module: str) -> str:
    """``companion.app.app`` -> ``app``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module) of every companion import in ``path``."""
    module = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return _imports_of(path.read_text(), module, path.name == "__init__.py")


def _imports_of(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join([*base, node.module] if node.module else base)
            else:
                target = node.module or ""
            names = [target] if node.module else [f"{target}.{a.name}" for a in node.names]
            found += [(node.lineno, name) for name in names if name.startswith("companion")]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("companion")]
    return found


def _sources() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_room_has_a_layer():
    rooms = {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in _sources()}
    assert sorted(rooms - set(RANK) - {"__init__"}) == []


def _upward(here: str, imports: list[tuple[int, str]]) -> list[str]:
    wrong = []
    for line, target in imports:
        there = _room(target)
        if there in ("", here) or there not in RANK:
            continue
        if RANK[there] >= RANK[here]:
            wrong.append(f"line {line}: {target} ({there} is not below {here})")
        elif here in PRODUCT and there in ("sim", "bench"):
            wrong.append(f"line {line}: product code imports the simulation ({target})")
    return wrong


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(path: Path):
    here = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    if here != "__init__":
        assert _upward(here, _imports(path)) == []


def test_the_checker_sees_an_upward_import():
    """The rule can fail: an edge importing the app, relative or absolute, lazily or not."""
    source = (
        "from ..app.app import CompanionApp\n"
        "def f():\n    import companion.sim.fast\n"
        "from . import px4\n"
    )
    imports = _imports_of(source, "companion.edges.probe", is_package=False)
    assert sorted(t for _, t in imports) == [
        "companion.app.app", "companion.edges.px4", "companion.sim.fast"
    ]  # fmt: skip
    assert len(_upward("edges", imports)) == 2
