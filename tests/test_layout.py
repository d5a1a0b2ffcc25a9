"""The package's structure: no import cycle of any kind, a few floors, small modules and
functions, registries that know nothing of the config, kinds named only in their own modules."""

from __future__ import annotations

import ast
import functools

from conftest import ROOT

PKG = ROOT / "clhbvs"
MAX_MODULE_LINES = 450
MAX_FUNCTION_LINES = 80
MAX_FLOORS = 8  # the longest chain of imports between rooms (a top-level module or package)


def _modules() -> dict[str, ast.Module]:
    out = {}
    for f in PKG.rglob("*.py"):
        parts = f.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = ast.parse(f.read_text())
    return out


MODULES = _modules()


def _imports(tree: ast.Module) -> set[str]:
    """The clhbvs modules a module imports: anywhere in it (inside functions, under
    TYPE_CHECKING), a name imported from a package resolved to its module where it is one."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("clhbvs"):
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.add(sub if sub in MODULES else node.module)
        elif isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("clhbvs")}
    return out & set(MODULES)


GRAPH = {m: _imports(t) - {m} for m, t in MODULES.items()}


def _room(module: str) -> str:
    """The room a module belongs to: its top-level module or sub-package."""
    parts = module.split(".")
    return ".".join(parts[:2])


ROOMS: dict[str, set[str]] = {}
for _m, _deps in GRAPH.items():
    ROOMS.setdefault(_room(_m), set()).update(_room(d) for d in _deps if _room(d) != _room(_m))
ROOMS.pop("clhbvs", None)  # the package's face: its version only


def _find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1 = on the stack, 2 = done

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return path[path.index(d) :] + [d]
            if d not in state and (found := visit(d, path + [d])):
                return found
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (found := visit(m, [m])):
            return found
    return None


def _floors(graph: dict[str, set[str]]) -> dict[str, int]:
    @functools.cache
    def floor(m: str) -> int:
        return 1 + max((floor(d) for d in graph.get(m, ()) if d in graph), default=0)

    return {m: floor(m) for m in graph}


def test_no_import_cycle_of_any_kind():
    """Between modules and between rooms, counting imports inside functions and type-only
    imports."""
    assert (c := _find_cycle(GRAPH)) is None, "import cycle: " + " → ".join(c)
    assert (c := _find_cycle(ROOMS)) is None, "import cycle between rooms: " + " → ".join(c)
    assert {"clhbvs.setup", "clhbvs.experiment", "clhbvs.calibration"} <= set(ROOMS)


def test_few_floors():
    floors = _floors(ROOMS)
    top = max(floors.values())
    assert top <= MAX_FLOORS, sorted(floors.items(), key=lambda kv: -kv[1])[:5]
    assert floors["clhbvs.frames"] == 1 and floors["clhbvs.cli"] == top


def test_small_modules_and_functions():
    for f in PKG.rglob("*.py"):
        lines = f.read_text().count("\n")
        assert lines <= MAX_MODULE_LINES, f"{f.relative_to(ROOT)}: {lines} lines"
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                assert n <= MAX_FUNCTION_LINES, f"{f.relative_to(ROOT)}:{node.name}: {n} lines"


def test_registries_know_nothing_of_the_config():
    """Each kind owns its options: the arrow runs from the config to the registries."""
    registries = [m for m in GRAPH if m.startswith(("clhbvs.estimators", "clhbvs.cameras"))]
    for m in [*registries, "clhbvs.arm"]:
        assert not GRAPH[m] & {"clhbvs.config", "clhbvs.config_io"}, m


def test_kinds_are_named_only_in_their_own_modules():
    """No ``kind == "ml"``, ``model == "rendered"`` or ``interface == "libfranka"`` outside
    the module of that kind: the rest of the code asks the registry."""
    from clhbvs.arm import INTERFACES
    from clhbvs.cameras import CAMERA_MODELS
    from clhbvs.estimators import ESTIMATORS

    names = set(ESTIMATORS) | set(CAMERA_MODELS) | set(INTERFACES)
    own = {"ml": "estimators.ml", "fixed": "estimators.fixed", "rendered": "cameras.rendered"}
    for m, tree in MODULES.items():
        for node in ast.walk(tree):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            attrs = {s.attr for s in sides if isinstance(s, ast.Attribute)}
            consts = {s.value for s in sides if isinstance(s, ast.Constant)}
            for name in consts & names:
                if attrs & {"kind", "model", "interface"}:
                    assert m.endswith(own.get(name, "-")), f"{m}:{node.lineno} names {name}"
