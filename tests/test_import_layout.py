"""The packages import in one direction only, zoo -> wrappers -> hdt_agent, without cycles.

The folders ``zoo/`` and ``wrappers/`` install as ``hdt_agent.zoo`` and ``hdt_agent.wrappers``
(pyproject.toml's package-dir); the core is the rest of ``hdt_agent``.

Read from the source with ``ast``: every import counts for the direction (lazy ones inside
functions too); imports at module level make the graph in which no package may have a cycle.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = {"hdt_agent": "hdt_agent", "wrappers": "hdt_agent.wrappers", "zoo": "hdt_agent.zoo"}
# A module may import lower layers only; the most specific package prefix decides the layer.
LAYERS = {"hdt_agent": 0, "hdt_agent.wrappers": 1, "hdt_agent.zoo": 2}


def layer(name: str) -> int | None:
    """The layer of a dotted module name, ``None`` outside the project."""
    found = [p for p in LAYERS if name == p or name.startswith(p + ".")]
    return LAYERS[max(found, key=len)] if found else None


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    parts = [*FOLDERS[parts[0]].split("."), *parts[1:]]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, root: Path) -> tuple[set[str], set[str]]:
    """Every name ``path`` imports, and those imported by top-level statements (``if`` and
    ``try`` blocks included), as absolute dotted names; ``from a import b`` gives ``a`` and
    ``a.b``."""
    name = module_name(path, root)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]

    def names(node: ast.AST) -> set[str]:
        if isinstance(node, ast.Import):
            return {alias.name for alias in node.names}
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
            return {base} | {f"{base}.{alias.name}" for alias in node.names}
        return set()

    tree = ast.parse(path.read_text(), filename=str(path))
    every = set().union(*(names(node) for node in ast.walk(tree)))
    top: set[str] = set()
    pending: list[ast.AST] = list(tree.body)
    while pending:
        node = pending.pop()
        top |= names(node)
        for block in ("body", "orelse", "handlers", "finalbody"):
            if isinstance(node, (ast.If, ast.Try, ast.ExceptHandler)):
                pending += getattr(node, block, [])
    return every, top


def sources(root: Path) -> dict[str, Path]:
    return {module_name(p, root): p
            for folder in FOLDERS for p in sorted((root / folder).rglob("*.py"))}


def upward_imports(path: Path, root: Path) -> list[str]:
    own = layer(module_name(path, root))
    return sorted(n for n in imports(path, root)[0] if (layer(n) or 0) > own)


def find_cycle(root: Path) -> list[str] | None:
    """A cycle of module-level imports among the project's modules, or ``None``."""
    modules = sources(root)
    graph = {name: sorted((imports(path, root)[1] & modules.keys()) - {name})
             for name, path in modules.items()}
    done: set[str] = set()

    def visit(name: str, trail: list[str]) -> list[str] | None:
        for target in graph[name]:
            if target in trail:
                return trail[trail.index(target):] + [target]
            if target not in done:
                cycle = visit(target, trail + [target])
                if cycle:
                    return cycle
        done.add(name)
        return None

    for name in graph:
        if name not in done:
            cycle = visit(name, [name])
            if cycle:
                return cycle
    return None


@pytest.mark.parametrize("name", sorted(sources(ROOT)))
def test_imports_point_down_the_layers(name):
    path = sources(ROOT)[name]
    assert not upward_imports(path, ROOT), f"{name} imports {upward_imports(path, ROOT)}"


def test_no_import_cycles():
    assert find_cycle(ROOT) is None


def test_the_checks_catch_a_cycle_and_an_upward_import(tmp_path):
    # A package __init__ importing a module that imports the package back, and a lazy import
    # of the zoo from the core: both rules must fail on them.
    (tmp_path / "hdt_agent").mkdir()
    (tmp_path / "hdt_agent" / "__init__.py").write_text("from hdt_agent.base import X\n")
    base = tmp_path / "hdt_agent" / "base.py"
    base.write_text("import hdt_agent\n\n\ndef f():\n    from hdt_agent.zoo import cli\n")
    assert find_cycle(tmp_path) == ["hdt_agent", "hdt_agent.base", "hdt_agent"]
    assert upward_imports(base, tmp_path) == ["hdt_agent.zoo", "hdt_agent.zoo.cli"]


def test_importing_the_library_leaves_the_zoo_and_heavy_packages_unloaded():
    """``import hdt_agent`` (what every user pays) loads neither the zoo nor the packages only
    some jobs need: Minari (read lazily by ``from_minari``), gymnasium-robotics, MuJoCo and
    matplotlib."""
    unwanted = ("hdt_agent.zoo", "hdt_agent.wrappers", "minari", "gymnasium_robotics", "mujoco",
                "matplotlib")
    code = ("import sys, hdt_agent; "
            f"print(' '.join(m for m in {unwanted!r} if m in sys.modules))")
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            check=True).stdout.split()
    assert loaded == []


def test_the_zoo_imports_without_the_adroit_notice():
    # gymnasium-robotics prints a notice about Adroit's reward versions on import; the zoo,
    # which makes no Adroit env, drops exactly that one (issue 27) and keeps other notices.
    code = ("import farama_notifications as f\n"
            "f.notifications.setdefault('gymnasium_robotics', {})["
            "'0.0.0-other'] = 'another notice'\n"
            "import hdt_agent.zoo.datasets.pointmaze\n"
            "import gymnasium_robotics\n"
            "assert 'another notice' in f.notifications['gymnasium_robotics'].values()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, check=True)
    assert "AdroitHand" not in done.stderr + done.stdout
