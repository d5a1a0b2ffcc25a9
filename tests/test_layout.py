"""The package's import graph has no cycle at run time (type-only imports excepted)."""

from __future__ import annotations

import ast

from conftest import ROOT

PKG = ROOT / "clhbvs"


def _modules() -> dict[str, ast.Module]:
    out = {}
    for f in PKG.rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = ast.parse(f.read_text())
    return out


def _runtime_imports(tree: ast.Module, known: set[str]) -> set[str]:
    """clhbvs modules imported anywhere in the module, except under ``if TYPE_CHECKING:``."""
    skip = {
        id(n)
        for node in ast.walk(tree)
        if isinstance(node, ast.If) and getattr(node.test, "id", "") == "TYPE_CHECKING"
        for n in ast.walk(node)
    }
    out = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clhbvs"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in known else node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("clhbvs")}
    return out & known


def test_no_import_cycle():
    mods = _modules()
    graph = {m: _runtime_imports(t, set(mods)) - {m} for m, t in mods.items()}
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            assert state.get(d) != 1, "import cycle: " + " → ".join(path[path.index(d) :] + [d])
            if d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])
    assert {"clhbvs.setup", "clhbvs.experiment", "clhbvs.calibration"} <= set(graph)
