"""docs/architecture.md's layer table against the package's imports: every module in one layer, no import upward.

The imports are read with `ast` (module level, inside functions and under `TYPE_CHECKING` alike); a name
imported from a package's `__init__` counts as an import of the submodule that defines it (the `__init__`
re-exports it, eagerly or through its lazy `_EXPORTS` map).
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SRC = ROOT / "src"
PACKAGE = "narmax_ctrl"
DOC = ROOT / "docs" / "architecture.md"

#: a table row of the doc: "| <n>. <name> | <modules> | <owns> |"
ROW = re.compile(r"^\|\s*(\d+)\.[^|]*\|([^|]*)\|")
#: a module or folder named in the modules column: `plants/`, `metrics.py`, `offline/cache.py`
ENTRY = re.compile(r"`([\w/]+(?:\.py|/))`")


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    found = {}
    for f in (SRC / PACKAGE).rglob("*.py"):
        found[".".join(f.relative_to(SRC).with_suffix("").parts).removesuffix(".__init__")] = f
    return found


MODULES = modules()


def doc_layers() -> dict[str, int]:
    """Each table entry (a path relative to the package: `plants/`, `metrics.py`) -> its layer number."""
    layers = {}
    for line in DOC.read_text(encoding="utf-8").splitlines():
        row = ROW.match(line)
        if row:
            for entry in ENTRY.findall(row.group(2)):
                assert entry not in layers, f"{entry} is in two layers of the table"
                layers[entry] = int(row.group(1))
    return layers


LAYERS = doc_layers()


def layer_of(module: str) -> int | None:
    """The layer of a module: the entry naming its file, else the deepest folder entry holding it."""
    f = MODULES[module].relative_to(SRC / PACKAGE).as_posix()
    if f in LAYERS:
        return LAYERS[f]
    parts = f.split("/")[:-1]
    for depth in range(len(parts), 0, -1):
        folder = "/".join(parts[:depth]) + "/"
        if folder in LAYERS:
            return LAYERS[folder]
    return None


def package_base(module: str) -> list[str]:
    """The package a relative import in `module` starts from."""
    parts = module.split(".")
    return parts if MODULES[module].name == "__init__.py" else parts[:-1]


def absolute(module: str, node: ast.ImportFrom) -> str:
    """The module a `from ... import` statement in `module` imports from."""
    if not node.level:
        return node.module or ""
    base = package_base(module)
    return ".".join(base[: len(base) - node.level + 1] + ([node.module] if node.module else []))


def reexports(package: str) -> dict[str, str]:
    """Each name a package's `__init__` exports -> the module it comes from (lazy `_EXPORTS` or imported)."""
    names: dict[str, str] = {}
    for node in ast.walk(ast.parse(MODULES[package].read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom):
            source = absolute(package, node)
            for alias in node.names:
                names[alias.asname or alias.name] = source
        elif isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            for name, where in ast.literal_eval(node.value).items():
                names[name] = f"{package}.{where.partition(':')[0]}"
    return names


def provider(source: str, name: str, seen: frozenset[str] = frozenset()) -> str:
    """The module that defines `name` imported from `source` (through packages' re-exports)."""
    if f"{source}.{name}" in MODULES:
        return f"{source}.{name}"
    if source in MODULES and MODULES[source].name == "__init__.py" and source not in seen:
        origin = reexports(source).get(name)
        if origin in MODULES and origin != source:
            return provider(origin, name, seen | {source})
    return source


def imports(module: str) -> set[str]:
    """The package's modules `module` imports (anywhere in its file)."""
    found = set()
    tree = ast.parse(MODULES[module].read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = absolute(module, node)
            if source == PACKAGE or source.startswith(PACKAGE + "."):
                found |= {provider(source, alias.name) for alias in node.names}
        elif isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith(PACKAGE)}
    if MODULES[module].name == "__init__.py":
        found |= {provider(where, name) for name, where in reexports(module).items() if where.startswith(PACKAGE)}
    resolved = set()
    for target in found:
        while target and target not in MODULES:
            target = target.rpartition(".")[0]
        if target and target != module:
            resolved.add(target)
    return resolved


def test_the_table_names_real_modules_and_folders():
    assert LAYERS, "no layer table found in docs/architecture.md"
    missing = [entry for entry in LAYERS if not (SRC / PACKAGE / entry).exists()]
    assert not missing, f"docs/architecture.md names modules that do not exist: {missing}"


def test_every_module_is_in_a_layer():
    missing = sorted(m for m in MODULES if layer_of(m) is None)
    assert not missing, f"modules missing from docs/architecture.md's layer table: {missing}"


def test_no_module_imports_from_a_higher_layer():
    upward = sorted(
        f"{m} (layer {layer_of(m)}) imports {t} (layer {layer_of(t)})"
        for m in MODULES
        for t in imports(m)
        if layer_of(m) is not None and layer_of(t) is not None and layer_of(t) > layer_of(m)
    )
    assert not upward, "imports from a higher layer:\n" + "\n".join(upward)


@pytest.mark.parametrize(
    ("module", "target"),
    [
        ("narmax_ctrl.experiment", "narmax_ctrl.offline.cache"),  # `from .offline import load_or_train`: lazy map
        ("narmax_ctrl.limits", "narmax_ctrl.config.rules"),  # `from .config import ConfigError`: eager re-export
        ("narmax_ctrl.cli", "narmax_ctrl.experiment"),  # `from . import experiment` inside a function
        ("narmax_ctrl.offline", "narmax_ctrl.offline.cache"),  # the package's own lazy exports
    ],
)
def test_the_reader_sees_imports_through_reexports_and_inside_functions(module, target):
    assert target in imports(module)


def test_a_layer_violation_is_reported(monkeypatch):
    """The check itself can fail: lowering the layer of `cli.py` below `experiment.py` breaks it."""
    monkeypatch.setitem(LAYERS, "cli.py", 0)
    with pytest.raises(AssertionError, match="narmax_ctrl.cli"):
        test_no_module_imports_from_a_higher_layer()
