"""The package's import graph keeps the architecture the tree shows (README, "Layout").

The graph is read from the source (``ast``), function-local imports included, so an import
moved into a function to dodge a cycle still counts as the cycle it is.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import damperml

PKG_DIR = Path(damperml.__file__).resolve().parent

VOCABULARY = {"damperml", "damperml.channels", "damperml.components", "damperml.scenarios",
              "damperml.schema"}
"""The shared vocabulary every layer may use (``damperml.schema``: the config schemas, which
import nothing of the package)."""

SIM_MAY_IMPORT = VOCABULARY | {"damperml.io", "damperml.runs", "damperml.lti"}
"""What ``damperml.sim`` may import besides itself (issue 11, section 1)."""


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG_DIR.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


MODULES = {module_name(p): p for p in sorted(PKG_DIR.rglob("*.py"))}


def imports_of(path: Path) -> list[tuple[str, str, int]]:
    """``(imported module, imported name or '', line)`` for every damperml import in ``path``.

    ``from damperml.x import y`` gives module ``damperml.x.y`` when that is a module of the
    package (a submodule import), else ``damperml.x`` with name ``y``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out += [(a.name, "", node.lineno) for a in node.names if a.name.startswith("damperml")]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0 \
                and node.module.split(".")[0] == "damperml":
            for a in node.names:
                sub = f"{node.module}.{a.name}"
                out.append((sub, "", node.lineno) if sub in MODULES
                           else (node.module, a.name, node.lineno))
    return out


def graph() -> dict[str, set[str]]:
    return {m: {imp for imp, _, _ in imports_of(p) if imp in MODULES and imp != m}
            for m, p in MODULES.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import cycle as a list of modules (first == last), or None (iterative DFS)."""
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    for root in sorted(edges):
        if state.get(root):
            continue
        stack = [(root, iter(sorted(edges[root])))]
        path = [root]
        state[root] = 1
        while stack:
            node, it = stack[-1]
            nxt = next(it, None)
            if nxt is None:
                state[node] = 2
                stack.pop()
                path.pop()
            elif state.get(nxt) == 1:
                return path[path.index(nxt):] + [nxt]
            elif not state.get(nxt):
                state[nxt] = 1
                stack.append((nxt, iter(sorted(edges.get(nxt, ())))))
                path.append(nxt)
    return None


def test_cycle_finder_finds_a_cycle_and_accepts_a_dag():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None
    cycle = find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}})
    assert cycle is not None and cycle[0] == cycle[-1] and set(cycle) == {"a", "b", "c"}


def test_the_layers_exist():
    for pkg in ("damperml.sim", "damperml.ml", "damperml.diagnosis"):
        assert pkg in MODULES, f"{pkg} missing"
        assert any(m.startswith(pkg + ".") for m in MODULES), f"{pkg} holds no module"


def test_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


@pytest.mark.parametrize("layer, allowed, forbidden", [
    ("damperml.sim", SIM_MAY_IMPORT, None),
    ("damperml.ml", None, "damperml.sim"),
    ("damperml.diagnosis", None, "damperml.ml"),
])
def test_layer_imports(layer, allowed, forbidden):
    bad = []
    for m, p in MODULES.items():
        if m != layer and not m.startswith(layer + "."):
            continue
        for imp, _, line in imports_of(p):
            inside = imp == layer or imp.startswith(layer + ".")
            if allowed is not None and not inside and imp not in allowed:
                bad.append(f"{p.relative_to(PKG_DIR)}:{line} imports {imp}")
            if forbidden is not None and (imp == forbidden or imp.startswith(forbidden + ".")):
                bad.append(f"{p.relative_to(PKG_DIR)}:{line} imports {imp}")
    assert not bad, f"{layer} breaks its import rule:\n" + "\n".join(bad)


def test_no_private_name_imported_across_modules():
    bad = [f"{p.relative_to(PKG_DIR)}:{line} imports {name} from {imp}"
           for m, p in MODULES.items() for imp, name, line in imports_of(p)
           if name.startswith("_") and imp != m]
    assert not bad, "\n".join(bad)


LIBRARY_MODULES = {m: p for m, p in MODULES.items()
                   if p.name != "__init__.py" and not m.startswith("damperml.apps")}


@pytest.mark.parametrize("module", sorted(LIBRARY_MODULES))
def test_public_module_declares_all_and_every_listed_name_exists(module):
    import importlib

    mod = importlib.import_module(module)
    assert hasattr(mod, "__all__"), f"{module} has no __all__"
    missing = [n for n in mod.__all__ if not hasattr(mod, n)]
    assert not missing, f"{module}.__all__ lists undefined names {missing}"
    assert len(set(mod.__all__)) == len(mod.__all__), f"{module}.__all__ repeats a name"


MAX_MODULE_LINES = 1000
"""Issue 20, item 4 ("one concept per module"): a module that outgrows this is split."""


def test_tracking_is_a_package_whose_modules_stay_short():
    pkg = PKG_DIR / "tracking"
    assert (pkg / "__init__.py").is_file(), "damperml.tracking is not a package"
    assert not (PKG_DIR / "tracking.py").exists(), "tracking.py shadows the package"
    lengths = {p.relative_to(PKG_DIR).as_posix(): len(p.read_text().splitlines())
               for p in sorted(pkg.rglob("*.py"))}
    assert len(lengths) > 1, "damperml.tracking holds no module besides __init__.py"
    long = {name: n for name, n in lengths.items() if n >= MAX_MODULE_LINES}
    assert not long, f"modules of damperml.tracking over {MAX_MODULE_LINES - 1} lines: {long}"


LONG_MODULE_REASON = "Longer than 1000 lines:"
"""What the docstring of a module over :data:`MAX_MODULE_LINES` lines says, followed by why."""


def test_no_module_is_long_without_a_reason_in_its_docstring():
    """One concept per module: a module over 1000 lines says in its docstring why it stays one."""
    bad = []
    for m, p in MODULES.items():
        n = len(p.read_text().splitlines())
        doc = ast.get_docstring(ast.parse(p.read_text())) or ""
        if n >= MAX_MODULE_LINES and LONG_MODULE_REASON not in doc:
            bad.append(f"{p.relative_to(PKG_DIR)} ({n} lines)")
    assert not bad, (f"modules of {MAX_MODULE_LINES} lines or more without "
                     f"{LONG_MODULE_REASON!r} and a reason in their docstring: {bad}")


def test_the_matrix_exponential_discretisations_are_defined_once_in_lti():
    """ZOH, Van Loan and the hold integrals are damperml.lti's; no other module takes an
    ``expm`` of a block matrix of its own (the sim and diagnosis layers call lti)."""
    users = []
    for m, p in MODULES.items():
        tree = ast.parse(p.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "expm":
                users.append(m)
    assert set(users) == {"damperml.lti"}, f"expm called outside damperml.lti: {sorted(set(users) - {'damperml.lti'})}"
    import damperml.lti as lti

    assert {"zoh", "van_loan", "hold_integrals"} <= set(lti.__all__)


def test_importing_the_package_has_no_side_effect_on_disk(tmp_path):
    """Importing every module writes and deletes nothing in the source tree (numba's cache is
    keyed, not pruned at import)."""
    import subprocess
    import sys

    before = {p: p.stat().st_mtime_ns for p in PKG_DIR.rglob("*") if p.is_file()
              and "__pycache__" not in p.parts}
    code = "import importlib, pkgutil, damperml\n" + "".join(
        f"importlib.import_module({m!r})\n" for m in sorted(MODULES) if not m.startswith("damperml.apps"))
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path, timeout=300)
    after = {p: p.stat().st_mtime_ns for p in PKG_DIR.rglob("*") if p.is_file()
             and "__pycache__" not in p.parts}
    assert after == before
