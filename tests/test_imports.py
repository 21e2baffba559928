"""Import directions: every layer imports only from the layers below it; cycles knows
nothing of CasADi; matplotlib only in reports; the CLI holds no physics; no private names
are imported across modules (package and benchmarks)."""

import ast
from pathlib import Path

import pytest

import evplan

PKG = Path(evplan.__file__).parent
ROOT = PKG.parent

#: evplan's layers, lowest first: a module may import its own subpackage and lower layers.
LAYERS = (
    ("evplan.errors", "evplan.units"),
    ("evplan.validate",),
    ("evplan.io", "evplan.kernels"),
    ("evplan.cycles",),
    ("evplan.routes",),
    ("evplan.model",),
    ("evplan.driving", "evplan.calibration", "evplan.importers"),
    ("evplan.ocp",),
    ("evplan.reports",),
    ("evplan.studies",),
    ("evplan.cli",),
    ("evplan.__main__",),
)


def _module(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _layer(module: str) -> int | None:
    for i, names in enumerate(LAYERS):
        if any(module == n or module.startswith(n + ".") for n in names):
            return i
    return None


def _unit(module: str) -> str:
    """The subpackage (or base module) a module belongs to."""
    return ".".join(module.split(".")[:2])


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """Runtime imports of a file (``if TYPE_CHECKING:`` blocks, type hints only, are not)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING":
            node.body = []
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.append((node.module, [a.name for a in node.names]))
    return out


PACKAGE_FILES = sorted(p for p in PKG.rglob("*.py") if _module(p) != "evplan")


def test_every_module_has_a_layer():
    assert [p for p in PACKAGE_FILES if _layer(_module(p)) is None] == []


@pytest.mark.parametrize("path", PACKAGE_FILES, ids=lambda p: _module(p))
def test_imports_flow_downwards(path):
    me = _module(path)
    mine = _layer(me)
    for target, names in _imports(path):
        if not target.startswith("evplan"):
            continue
        if target == "evplan":  # the root re-exports; only its version may be taken from it
            assert names == ["__version__"], f"{me} imports {names} from the package root"
            continue
        if _unit(target) == _unit(me):
            continue
        assert _layer(target) < mine, (
            f"{me} (layer {mine}) imports {target} (layer {_layer(target)})"
        )


@pytest.mark.parametrize(
    "path",
    PACKAGE_FILES
    + sorted((ROOT / "benchmarks").glob("*.py"))
    + sorted((ROOT / "examples").glob("*.py")),
    ids=lambda p: str(p.relative_to(ROOT)),
)
def test_no_private_imports_across_modules(path):
    me = _module(path) if PKG in path.parents else str(path)
    for target, names in _imports(path):
        if target.startswith("evplan") and target != me:
            private = [n for n in names if n.startswith("_") and n != "__version__"]
            assert not private, f"{me} imports private {private} from {target}"


def test_cycles_do_not_import_casadi():
    for f in (PKG / "cycles").rglob("*.py"):
        assert not any(t.split(".")[0] in ("casadi", "matplotlib") for t, _ in _imports(f)), f


def test_matplotlib_only_in_reports():
    for f in PACKAGE_FILES:
        if "reports" in f.relative_to(PKG).parts:
            continue
        assert not any(t.split(".")[0] == "matplotlib" for t, _ in _imports(f)), f


@pytest.mark.parametrize("path", sorted((PKG / "cli").glob("*.py")), ids=lambda p: p.name)
def test_cli_holds_no_physics(path):
    imps = {t for t, _ in _imports(path)}
    assert not imps & {"casadi", "numpy", "evplan.model.equations"}
