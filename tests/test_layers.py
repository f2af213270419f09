"""The layers of ``service/``: a module imports only layers below its own (or its own layer).

io < geometry < inference < synthetic, pipeline < evaluation, api < cli; ``service/errors.py``
and the package root stand below everything. ``training/`` may use every layer but ``api`` and
``cli``, and nothing in ``service/`` imports ``training/`` except the CLI, which registers its
commands.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
RANKS = {
    "service": 0,
    "service.errors": 0,
    "service.io": 1,
    "service.geometry": 2,
    "service.inference": 3,
    "service.synthetic": 4,
    "service.pipeline": 4,
    "service.evaluation": 5,
    "service.api": 5,
    "service.cli": 6,
}


def layer(module: str) -> str:
    """The layer a dotted module name belongs to (its longest prefix in ``RANKS``)."""
    parts = module.split(".")
    for end in range(len(parts), 0, -1):
        if ".".join(parts[:end]) in RANKS:
            return ".".join(parts[:end])
    raise KeyError(module)


def imports_of(path: Path) -> list[str]:
    """Every module a file imports from ``service`` or ``training`` (absolute imports)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module == "service":
                found += [f"service.{a.name}" for a in node.names]
            else:
                found.append(node.module)
        elif isinstance(node, ast.Import):
            found += [a.name for a in node.names]
    return [m for m in found if m.split(".")[0] in ("service", "training")]


def module_of(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def test_every_module_has_a_layer():
    for path in sorted((ROOT / "service").rglob("*.py")):
        layer(module_of(path))


@pytest.mark.parametrize(
    "path",
    sorted((ROOT / "service").rglob("*.py")),
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_service_imports_point_down(path):
    own = layer(module_of(path))
    for target in imports_of(path):
        if target.startswith("training"):
            assert own == "service.cli", f"{path.name} imports {target}"
            continue
        other = layer(target)
        assert other == own or RANKS[other] < RANKS[own], f"{own} imports {target} ({other})"


def test_training_uses_neither_the_api_nor_the_cli():
    for path in sorted((ROOT / "training").rglob("*.py")):
        for target in imports_of(path):
            if target.startswith("service"):
                assert layer(target) not in ("service.api", "service.cli"), (path.name, target)


def test_a_wrong_import_is_caught(tmp_path):
    """The check itself can fail: a geometry module that imports the API."""
    bad = tmp_path / "bad.py"
    bad.write_text("from service.api.errors import ApiError\nimport service.io.codecs\n")
    targets = imports_of(bad)
    assert targets == ["service.api.errors", "service.io.codecs"]
    assert RANKS[layer(targets[0])] > RANKS["service.geometry"]
