"""Import directions: cycles knows nothing of CasADi or the model; matplotlib only in reports;
the CLI holds no physics."""

import ast
from pathlib import Path

import evplan

PKG = Path(evplan.__file__).parent


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_cycles_do_not_import_casadi_or_model():
    for f in (PKG / "cycles").rglob("*.py"):
        imps = _imports(f)
        assert not any(i.split(".")[0] in ("casadi", "matplotlib") for i in imps), f
        assert not any(
            i.startswith(("evplan.model", "evplan.ocp", "evplan.reports")) for i in imps
        ), f


def test_matplotlib_only_in_reports():
    for f in PKG.rglob("*.py"):
        if "reports" in f.relative_to(PKG).parts:
            continue
        assert not any(i.split(".")[0] == "matplotlib" for i in _imports(f)), f


def test_cli_holds_no_physics():
    imps = _imports(PKG / "cli.py")
    assert "casadi" not in imps and "numpy" not in imps
