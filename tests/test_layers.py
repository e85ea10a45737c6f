"""The layers of docs/design.md hold: an import graph over the sources' syntax trees.

robot ← fmu ← controllers ← cosim: each part imports only the parts below it (and itself),
at module level or inside a function alike; nothing imports cosim but the command line's
entry points and the Python interface (api.py) over them all, which only the command line
imports. The figures' process imports nothing of the master but its own subpackage, the
results reader and the process lifetime.
"""

from __future__ import annotations

import ast
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
PARTS = ("robot", "fmu", "controllers", "cosim")
BELOW = {part: set(PARTS[:i + 1]) for i, part in enumerate(PARTS)}
"""What each part may import of ours: the parts below it and itself."""


def modules() -> dict[str, Path]:
    """Every module of the package by its dotted name (selfmotion.X.Y is X/Y.py)."""
    found = {}
    for part in PARTS:
        for path in (ROOT / part).rglob("*.py"):
            relative = path.relative_to(ROOT).with_suffix("")
            parts = relative.parts[:-1] if relative.name == "__init__" else relative.parts
            found[".".join(("selfmotion", *parts))] = path
    return found


def _typing_only(tree: ast.Module) -> set[ast.AST]:
    """The nodes inside `if TYPE_CHECKING:` blocks: imports for annotations, not run."""
    return {child for node in ast.walk(tree) if isinstance(node, ast.If)
            and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING"
            for statement in node.body for child in ast.walk(statement)}


def imports(path: Path, typing: bool = True) -> set[str]:
    """The selfmotion modules (or packages) that the file imports, anywhere in it (but in
    `if TYPE_CHECKING:` blocks unless `typing`)."""
    found = set()
    tree = ast.parse(path.read_text(), str(path))
    skipped = set() if typing else _typing_only(tree)
    for node in ast.walk(tree):
        if node in skipped:
            continue
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.startswith("selfmotion")}
        elif isinstance(node, ast.ImportFrom) and node.module \
                and node.module.startswith("selfmotion"):
            assert node.level == 0, f"{path}: a relative import"
            found |= {f"{node.module}.{a.name}" for a in node.names} | {node.module}
    return found


def part_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[1] in PARTS else None


GRAPH = {name: imports(path) for name, path in modules().items()}
RUN = {name: imports(path, typing=False) for name, path in modules().items()}
"""The imports that run (a cycle through annotations alone is none)."""


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_each_part_imports_only_the_parts_below_it(module: str) -> None:
    allowed = BELOW[part_of(module)]
    climbing = sorted(m for m in GRAPH[module] if part_of(m) not in allowed | {None})
    assert not climbing, f"{module} imports {', '.join(climbing)}"


def test_only_the_command_line_imports_the_python_interface() -> None:
    """selfmotion/api.py is the top layer, over cosim; the command line is a layer over it."""
    assert "selfmotion.cosim" in {part for m in imports(ROOT / "api.py")
                                  for part in [".".join(m.split(".")[:2])]}
    users = sorted(m for m, imported in GRAPH.items()
                   if any(i == "selfmotion.api" or i.startswith("selfmotion.api.")
                          for i in imported))
    assert users == ["selfmotion.cosim.cli"]


def test_the_figures_import_nothing_of_the_master() -> None:
    allowed = ("selfmotion.cosim.figures", "selfmotion.cosim.output.results",
               "selfmotion.cosim.run.lifetime")
    for module, imported in GRAPH.items():
        if module.startswith("selfmotion.cosim.figures"):
            wrong = [m for m in imported if part_of(m) == "cosim"
                     and not m.startswith(allowed)]
            assert not wrong, f"{module} imports {', '.join(sorted(wrong))}"


def test_no_module_imports_itself_back() -> None:
    """No cycle among the modules (imports inside functions count; those for annotations
    alone do not)."""
    known = set(RUN)
    edges = {m: {i if i in known else i.rsplit(".", 1)[0] for i in imported} & known - {m}
             for m, imported in RUN.items()}
    done: set[str] = set()

    def visit(module: str, path: tuple[str, ...]) -> None:
        assert module not in path, "a cycle: " + " → ".join((*path, module))
        if module in done:
            return
        for other in edges[module]:
            if other != module.rsplit(".", 1)[0] and not module.startswith(other + "."):
                visit(other, (*path, module))  # (a package's __init__ is not its modules)
        done.add(module)

    for module in sorted(edges):
        visit(module, ())


def test_every_package_is_installed() -> None:
    """Each folder of the parts with an __init__.py is in pyproject.toml's package list, so
    that `selfmotion.X.Y` resolves to X/Y/ when installed as it does here."""
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())
                 ["tool"]["setuptools"]["packages"])
    packages = {name for name, path in modules().items() if path.name == "__init__.py"}
    assert packages - listed == set()
    assert listed - packages == {"selfmotion"}
