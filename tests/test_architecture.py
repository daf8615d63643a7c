"""The house in order: the import graph of polymech has no cycle, the core never imports the
outer rooms, the library never prints, and every public function says what it does."""

import ast
import pathlib

import pytest

PKG = pathlib.Path(__file__).resolve().parents[1] / "polymech"

#: layers of the data flow; a module may import its own layer and those below it
LAYERS = [
    {"_version", "errors", "status", "tolerances", "box", "geometry", "meanfield"},
    {"mesh"},
    {"generate", "energy"},
    {"assembly", "model", "linalg"},
    {"relaxation"},
    {"response"},
    {"io", "plot"},
    {"scene"},
    {"cli"},
]


def _modules():
    out = {}
    for f in PKG.rglob("*.py"):
        rel = f.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


def _imports(name, path, modules):
    """polymech modules imported anywhere in ``path`` (function-level imports included)."""
    tree = ast.parse(path.read_text())
    is_pkg = path.name == "__init__.py"
    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()

    def resolve(mod):
        while mod and mod not in modules:
            mod = mod.rpartition(".")[0]
        return mod

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("polymech"):
                    found.add(resolve(a.name))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = pkg[: len(pkg) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if not mod.startswith("polymech"):
                continue
            for a in node.names:
                sub = f"{mod}.{a.name}"
                found.add(sub if sub in modules else resolve(mod))
    found.discard(name)
    return {m for m in found if m}


@pytest.fixture(scope="module")
def graph():
    modules = _modules()
    return {n: _imports(n, p, modules) for n, p in modules.items()}


def test_import_graph_has_no_cycle(graph):
    state, path = {}, []

    def visit(n):
        state[n] = 1
        path.append(n)
        for m in sorted(graph.get(n, ())):
            if state.get(m) == 1:
                cyc = path[path.index(m):] + [m]
                pytest.fail("import cycle: " + " -> ".join(cyc))
            if m not in state:
                visit(m)
        path.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)


def _layer(mod):
    parts = mod.split(".")
    if len(parts) == 1:
        return None  # the package root re-exports everything
    for i, names in enumerate(LAYERS):
        if parts[1] in names:
            return i
    raise AssertionError(f"module {mod} is in no layer of LAYERS")


def test_arrows_point_one_way(graph):
    bad = []
    for n, deps in graph.items():
        ln = _layer(n)
        if ln is None:
            continue
        for d in deps:
            ld = _layer(d)
            if ld is not None and ld > ln:
                bad.append(f"{n} (layer {ln}) imports {d} (layer {ld})")
            if d == "polymech":
                bad.append(f"{n} imports the package root")
    assert not bad, "\n".join(bad)


def test_library_never_prints():
    bad = []
    for f in PKG.rglob("*.py"):
        if "cli" in f.relative_to(PKG).parts or f.name == "__main__.py":
            continue
        for node in ast.walk(ast.parse(f.read_text())):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id == "print"):
                bad.append(f"{f.relative_to(PKG.parent)}:{node.lineno}")
    assert not bad, "print() in the library (use logging): " + ", ".join(bad)


def test_public_functions_and_classes_have_docstrings():
    missing = []
    for f in PKG.rglob("*.py"):
        tree = ast.parse(f.read_text())
        for node in tree.body:
            items = [node]
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                items += [n for n in node.body if isinstance(n, (ast.FunctionDef,))]
            for it in items:
                if not isinstance(it, (ast.FunctionDef, ast.ClassDef)):
                    continue
                if it.name.startswith("_"):
                    continue
                if it.name in ("add_parser", "run") and "cli" in f.parts:
                    continue  # the verb protocol, documented in cli/__init__
                if ast.get_docstring(it) is None:
                    missing.append(f"{f.relative_to(PKG.parent)}:{it.lineno} {it.name}")
    assert not missing, f"{len(missing)} public definitions without docstring:\n" + \
        "\n".join(missing)


def test_user_errors_are_polymech_errors():
    """No bare ValueError / RuntimeError / KeyError raised by the library."""
    bad = []
    for f in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                if isinstance(exc, ast.Name) and exc.id in ("ValueError", "RuntimeError",
                                                            "KeyError", "TypeError",
                                                            "Exception"):
                    bad.append(f"{f.relative_to(PKG.parent)}:{node.lineno} {exc.id}")
    assert not bad, "\n".join(bad)
