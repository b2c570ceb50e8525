"""The house's layering, read from the source with `ast` (nothing is imported):
jslew never imports fitting; fitting imports from jslew only `jslew` and
`jslew.internal`; neither package's modules import one another in a cycle, and no
module imports from a layer above its own. The last two count every import: at module
level, inside a function (the command line's deferred work, a method's lazy import)
and under `if TYPE_CHECKING` (an annotation names what it needs as much as a call does).
"""

from __future__ import annotations

import ast
import pathlib
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parent.parent


def _modules(package: str) -> dict[str, pathlib.Path]:
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _imports(name: str, path: pathlib.Path, *, module_level: bool):
    """The absolute module names `path` (module `name`) imports, each with `from`'s
    imported names (a package's `lazy_exports` table counts as its imports: they run
    when a name is first read); `module_level`: only the statements run on import (not
    in a function, not under `if TYPE_CHECKING`)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    if module_level:
        nodes = []
        todo = list(tree.body)
        while todo:  # every statement run on import: not inside a function body
            node = todo.pop()
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                continue
            if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
                continue
            nodes.append(node)
            todo.extend(ast.iter_child_nodes(node))
    else:
        nodes = list(ast.walk(tree))
    for node in nodes:
        if (
            isinstance(node, ast.Call)
            and getattr(node.func, "id", "") == "lazy_exports"
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Dict)
        ):  # a lazy re-export (jslew._lazy) imports its modules when a name is read
            for key, value in zip(node.args[1].keys, node.args[1].values, strict=True):
                relative = key.value
                level = len(relative) - len(relative.lstrip("."))
                base = relative.lstrip(".")
                if level:
                    parts = package.split(".")[: len(package.split(".")) - (level - 1)]
                    base = ".".join(parts + ([base] if base else []))
                yield base, tuple(e.value for e in getattr(value, "elts", ()))
        elif isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                base = ".".join(parts + ([node.module] if node.module else []))
            yield base, tuple(a.name for a in node.names)


def _rel(path: pathlib.Path) -> str:
    return path.relative_to(ROOT).as_posix()


def test_the_module_lists_are_the_packages():
    jslew, fitting = _modules("jslew"), _modules("fitting")
    assert "jslew.internal" in jslew and "jslew.model._model" in jslew
    assert "fitting.cli._commands" in fitting and "fitting.cli._fit" in fitting


def test_jslew_never_imports_fitting():
    bad = [
        f"{_rel(path)} imports {module}"
        for name, path in _modules("jslew").items()
        for module, _ in _imports(name, path, module_level=False)
        if module == "fitting" or module.startswith("fitting.")
    ]
    assert not bad, "; ".join(bad)


def test_fitting_uses_only_jslew_and_jslew_internal():
    bad = []
    for name, path in _modules("fitting").items():
        for module, names in _imports(name, path, module_level=False):
            if module == "jslew":
                private = [n for n in names if n.startswith("_")]
                if private:
                    bad.append(f"{_rel(path)} imports {', '.join(private)} from jslew")
            elif module.startswith("jslew.") and module != "jslew.internal":
                bad.append(f"{_rel(path)} imports {module}")
    assert not bad, "; ".join(bad)


def test_fitting_names_no_private_jslew_attribute():
    """`jslew._x` reached as an attribute of the imported package counts too."""
    bad = []
    for _, path in _modules("fitting").items():
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id == "jslew"
                and node.attr.startswith("_")
            ):
                bad.append(f"{_rel(path)}:{node.lineno} uses jslew.{node.attr}")
    assert not bad, "; ".join(bad)


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def _graph(package: str, *, module_level: bool) -> dict[str, set[str]]:
    modules = _modules(package)
    graph = {}
    for name, path in modules.items():
        deps = set()
        for module, names in _imports(name, path, module_level=module_level):
            for n in names or ("",):
                sub = f"{module}.{n}"
                deps.add(sub if sub in modules else module)
        graph[name] = {d for d in deps if d in modules and d != name}
    return graph


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


@pytest.mark.parametrize("package", ["jslew", "fitting"])
@pytest.mark.parametrize("module_level", [True, False], ids=["module-level", "every-import"])
def test_no_import_cycle(package, module_level):
    """No cycle among the imports run on import, nor among all of them (a cycle closed
    by a function-level import is a cycle all the same: what both modules need belongs
    below both)."""
    graph = _graph(package, module_level=module_level)
    assert graph[f"{package}"], f"{package}/__init__.py imports none of its modules"
    assert not _cycles(graph)


@pytest.mark.parametrize(
    "closing",
    [
        "def f():\n    from . import a\n",
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .a import A\n",
    ],
    ids=["in-a-function", "type-checking"],
)
def test_the_cycle_check_sees_a_deferred_import(tmp_path, monkeypatch, closing):
    """A cycle closed only inside a function, or only for the type checker, is found by
    the every-import graph alone."""
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from . import a\n")
    (pkg / "a.py").write_text("from . import b\n")
    (pkg / "b.py").write_text(closing)
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    assert not _cycles(_graph("pkg", module_level=True))
    assert _cycles(_graph("pkg", module_level=False)) == [["pkg.a", "pkg.b"]]


def test_the_architecture_page_names_every_module():
    """docs/architecture.md lists each module of both packages (by file name)."""
    text = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    words = set(text.split())
    missing = [
        _rel(path)
        for package in ("jslew", "fitting")
        for path in _modules(package).values()
        if path.name != "__init__.py" and path.name not in words
    ]
    assert not missing, f"docs/architecture.md does not name {', '.join(missing)}"


def _command_names() -> list[str]:
    import argparse

    from jslew.cli import _main as _cli

    parser = _cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(sub.choices)


def test_fittings_commands_join_the_jslew_command_with_or_without_entry_points(monkeypatch):
    """Through the installed entry point, and through pyproject.toml's table where no
    entry point is installed (a source tree): the same commands in the same order."""
    import importlib.metadata

    installed = _command_names()
    assert installed[:4] == ["simulate", "modes", "paper", "import"]
    assert installed[-2:] == ["fit", "closeloop"]
    monkeypatch.setattr(importlib.metadata, "entry_points", lambda **kw: ())
    assert _command_names() == installed


#: Each package's layers, lowest first (docs/architecture.md): a module imports only
#: from its own layer and the layers below, when it is imported and in its functions
#: alike; so importing any layer (which runs its `__init__`, re-exporting its family),
#: or calling into it, never needs one above.
LAYERS = {
    "jslew": ("model", "solve", "io", "analysis", "sweeps", "cli", "internal"),
    "fitting": ("problem", "optimisation", "statistics", "loop", "reports", "cli"),
}


@pytest.mark.parametrize("package", ["jslew", "fitting"])
def test_layers_import_only_downward(package):
    order = {layer: i for i, layer in enumerate(LAYERS[package])}
    top = _modules(package)
    on_disk = {name.split(".")[1] for name in top if name.count(".") >= 1}
    assert on_disk <= set(order) | {name.split(".")[1] for name in top if name.count(".") == 1}
    bad = []
    for name, path in top.items():
        parts = name.split(".")
        if len(parts) < 2 or parts[1] not in order:
            continue
        for module, _ in _imports(name, path, module_level=False):
            target = module.split(".")
            if target[0] == package and len(target) > 1 and target[1] in order:
                if order[target[1]] > order[parts[1]]:
                    bad.append(f"{_rel(path)} ({parts[1]}) imports {module} ({target[1]})")
    assert not bad, "; ".join(bad)
    for layer in LAYERS[package]:
        assert (ROOT / package / layer / "__init__.py").is_file(), f"{package}/{layer}/"
