"""The house as docs/architecture.md draws it: who may import whom, no private names across modules,
modules of one concern and bounded size, and the package tree the document lists."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("sacrum_data", "sacrum_train")
MAX_LINES = 400
"""STYLE: modules of about 400 lines; longer needs a reason (none has one today)."""

# Which parts of sacrum_data a part may import (besides itself and the ground floor: errors, records).
MAY_IMPORT = {
    "sources": set(),
    "dataset": set(),
    "ingest": {"sources", "dataset", "parallel"},
    "labels": {"dataset"},
    "legacy": {"dataset", "ingest", "parallel"},
    "synth": {"dataset", "parallel"},
    "parallel": set(),
    "cli": {"sources", "dataset", "ingest", "labels", "legacy", "synth", "parallel"},
}
GROUND = {"errors", "records", "__init__"}
# What sacrum_train may import of sacrum_data: its public reading API, errors and the shared CLI module.
TRAIN_MAY_IMPORT = {
    "sacrum_data",
    "sacrum_data.dataset",
    "sacrum_data.errors",
    "sacrum_data.cli.common",
    "sacrum_data.ingest.settings",
    "sacrum_data.synth.scene",
}


def _modules(*tops: str) -> list[Path]:
    return sorted(p for top in tops for p in (ROOT / top).rglob("*.py") if "__pycache__" not in p.parts)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(path: Path) -> list[tuple[str, list[str], int]]:
    """(module, imported names, line) of every import in a file, relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module is not None:
            module = node.module
            if node.level:
                base = _module_name(path).split(".")
                keep = len(base) - node.level + (1 if path.name == "__init__.py" else 0)
                module = ".".join([*base[:keep], node.module])
            found.append((module, [a.name for a in node.names], node.lineno))
        elif isinstance(node, ast.Import):
            found.extend((a.name, [], node.lineno) for a in node.names)
    return found


def _part(module: str) -> str:
    """'sacrum_data.ingest.clock.sync' -> 'ingest'."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


@pytest.mark.parametrize("path", _modules("sacrum_data"), ids=lambda p: _module_name(p))
def test_sacrum_data_imports_only_what_its_layer_may(path: Path) -> None:
    own = _part(_module_name(path))
    wrong = []
    for module, _, line in _imports(path):
        if module.split(".")[0] in ("torch", "sacrum_train"):
            wrong.append(f"line {line}: {module} (sacrum_data never imports torch or sacrum_train)")
        if not module.startswith("sacrum_data.") or own in ("__init__",) or own in GROUND:
            continue
        target = _part(module)
        if target != own and target not in GROUND and target not in MAY_IMPORT.get(own, set()):
            wrong.append(f"line {line}: {module} ({own} may import {sorted(MAY_IMPORT.get(own, set()))})")
    assert not wrong, f"{path.relative_to(ROOT)}: " + "; ".join(wrong)


def test_the_ground_floor_imports_nothing_above_it() -> None:
    for name in ("errors", "records", "parallel"):
        path = ROOT / "sacrum_data" / f"{name}.py"
        above = [m for m, _, _ in _imports(path) if m.startswith("sacrum_data.") and _part(m) not in GROUND]
        assert not above, f"{path.name} imports {above}"


@pytest.mark.parametrize("path", _modules("sacrum_train"), ids=lambda p: _module_name(p))
def test_sacrum_train_reads_sacrum_data_through_its_public_api(path: Path) -> None:
    wrong = [
        f"line {line}: {module}"
        for module, _, line in _imports(path)
        if module.startswith("sacrum_data") and module not in TRAIN_MAY_IMPORT
    ]
    assert not wrong, f"{path.relative_to(ROOT)}: " + "; ".join(wrong)


@pytest.mark.parametrize(
    "path", _modules("sacrum_data", "sacrum_train", "tests", "bench", "tools"), ids=lambda p: _module_name(p)
)
def test_no_private_name_is_imported_from_another_module(path: Path) -> None:
    private = [
        f"line {line}: {name} from {module}"
        for module, names, line in _imports(path)
        if module.split(".")[0] in (*PACKAGES, "tests", "bench", "tools")
        for name in names
        if name.startswith("_") and not name.startswith("__")
    ]
    assert not private, f"{path.relative_to(ROOT)}: " + "; ".join(private)


@pytest.mark.parametrize("path", _modules(*PACKAGES), ids=lambda p: _module_name(p))
def test_modules_are_of_bounded_size_and_say_what_they_are(path: Path) -> None:
    text = path.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= MAX_LINES, f"{path.relative_to(ROOT)}: {len(text.splitlines())} lines"
    if text.strip():
        assert ast.get_docstring(ast.parse(text)), f"{path.relative_to(ROOT)} has no module docstring"


def _documented_tree() -> set[str]:
    """The module paths docs/architecture.md lists in its tree (e.g. 'sacrum_data/ingest/grid.py')."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = re.search(r"<!-- tree -->\n```\n(.*?)```", text, re.S)
    assert block is not None, "docs/architecture.md lost its tree block"
    paths: set[str] = set()
    stack: list[str] = []
    for line in block.group(1).splitlines():
        match = re.match(r"^( *)(\S+)", line)
        if match is None:
            continue
        depth, name = len(match.group(1)) // 2, match.group(2)
        stack = [*stack[:depth], name.rstrip("/")]
        if name.endswith(".py"):
            paths.add("/".join(stack))
    return paths


def test_the_documented_tree_is_the_tree() -> None:
    documented = _documented_tree()
    actual = {
        p.relative_to(ROOT).as_posix()
        for p in _modules(*PACKAGES)
        if p.name != "__init__.py" or p.parent.name in PACKAGES
    }
    assert not actual - documented, f"not in docs/architecture.md: {sorted(actual - documented)}"
    assert not documented - actual, (
        f"in docs/architecture.md but not in the tree: {sorted(documented - actual)}"
    )
