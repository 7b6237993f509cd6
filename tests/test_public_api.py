"""The public API: what each module exports, what the command line may import, and the import graph.

Read from the source (an AST scan of ``normaltools/`` and ``cli/``, imports inside functions
included), so a new module, a new command or a new lazy import is checked without listing it here.

* Every library module (not ``normaltools/bench/``, ``normaltools/reference/``) has ``__all__``
  listing every public name it defines, and each name there is documented: a docstring for a
  function or class, a ``#:`` comment or a docstring for a constant.
* Every name ``cli/`` imports from the library is in its module's ``__all__``, and every function
  and class it imports is also reachable as ``normaltools.<name>``.
* No module imports another module's underscore name, nor reads one off an imported module.
* ``normaltools.__all__`` and ``dir(normaltools)`` are the lazy ``_EXPORTS`` table.
* Every library module is on a page of the API reference (docs/api/), and the reference's index
  names every top-level name.
* No import cycle: none when modules load, and none through the imports inside functions either.
"""

from __future__ import annotations

import ast
import importlib
import types
from pathlib import Path

import pytest

import normaltools

ROOT = Path(__file__).resolve().parent.parent

#: Names the command line imports that stay off the top level, and why.
NOT_AT_TOP_LEVEL = {
    # ``normaltools.render`` is the rendering subpackage; the function is ``normaltools.render.render``.
    "render": "the name is the subpackage's",
    # ``normaltools.unwrap`` and ``normaltools.decimate`` are modules named for their one function.
    "unwrap": "the name is the module's",
    "decimate": "the name is the module's",
}

#: Private names one module may take from another, and why. None today.
ALLOWED_CROSSINGS: dict[tuple[str, str, str], str] = {}

#: Imports (importer, imported) left out of the cycle check, and why: each closes a cycle. None today.
ALLOWED_CYCLE_EDGES: dict[tuple[str, str], str] = {}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[0] == "cli":  # cli/ installs as normaltools.cli
        parts = ["normaltools", "cli", *parts[1:]]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


SOURCES = {
    _module_name(path): path for path in sorted([*(ROOT / "normaltools").rglob("*.py"), *(ROOT / "cli").rglob("*.py")])
}
PACKAGES = {name for name, path in SOURCES.items() if path.name == "__init__.py"}
TREES = {name: ast.parse(path.read_text(encoding="utf-8"), str(path)) for name, path in SOURCES.items()}

#: The library's public modules: every module but the benchmarks, the references and ``__main__``.
LIBRARY = sorted(
    name
    for name in SOURCES
    if not name.startswith(("normaltools.cli", "normaltools.bench", "normaltools.reference"))
    and name not in ("normaltools", "normaltools.__main__")
)


def _source_module(importer: str, node: ast.ImportFrom) -> str:
    """The absolute name of the module an ``import from`` reads."""
    if node.level == 0:
        return node.module or ""
    package = importer.split(".") if importer in PACKAGES else importer.split(".")[:-1]
    package = package[: len(package) - node.level + 1]
    return ".".join([*package, *([node.module] if node.module else [])])


def _is_private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def _module_all(module: str) -> list[str] | None:
    for statement in TREES[module].body:
        if isinstance(statement, ast.Assign) and any(
            isinstance(target, ast.Name) and target.id == "__all__" for target in statement.targets
        ):
            return list(ast.literal_eval(statement.value))
    return None


def _top_level_statements(body):
    """Module-level statements, with those of top-level ``if`` and ``try`` blocks."""
    for statement in body:
        yield statement
        if isinstance(statement, (ast.If, ast.Try)):
            yield from _top_level_statements(statement.body)
            yield from _top_level_statements(statement.orelse)
            for handler in getattr(statement, "handlers", []):
                yield from _top_level_statements(handler.body)
            yield from _top_level_statements(getattr(statement, "finalbody", []))


def _is_logger(value) -> bool:
    return isinstance(value, ast.Call) and isinstance(value.func, ast.Attribute) and value.func.attr == "getLogger"


def _definitions(module: str) -> dict[str, ast.stmt]:
    """Name → the statement that defines it, for what the module itself defines (not imports),
    loggers left out."""
    defined = {}
    for statement in _top_level_statements(TREES[module].body):
        if isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if not any(isinstance(d, ast.Name) and d.id == "overload" for d in statement.decorator_list):
                defined.setdefault(statement.name, statement)  # the implementation, not its @overload signatures
        elif isinstance(statement, ast.Assign) and not _is_logger(statement.value):
            for target in statement.targets:
                for node in ast.walk(target):
                    if isinstance(node, ast.Name):
                        defined.setdefault(node.id, statement)
        elif isinstance(statement, ast.AnnAssign) and isinstance(statement.target, ast.Name):
            defined.setdefault(statement.target.id, statement)
    return defined


def _imported(module: str) -> dict[str, tuple[str, str]]:
    """Name bound by a module-level ``import from`` → (source module, name there)."""
    bound = {}
    for statement in _top_level_statements(TREES[module].body):
        if isinstance(statement, ast.ImportFrom):
            source = _source_module(module, statement)
            for alias in statement.names:
                bound[alias.asname or alias.name] = (source, alias.name)
    return bound


def _is_documented(module: str, name: str) -> bool:
    """A docstring for a function or class; a ``#:`` comment just above, or a docstring just
    below, for a constant. A re-exported name is documented where it is defined."""
    definition = _definitions(module).get(name)
    if definition is None:
        source, original = _imported(module).get(name, (None, None))
        if source in SOURCES and f"{source}.{original}" not in SOURCES:
            return _is_documented(source, original)
        return source is not None  # a module, or a name from outside the package
    if isinstance(definition, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
        return bool(ast.get_docstring(definition))
    lines = SOURCES[module].read_text(encoding="utf-8").splitlines()
    above = definition.lineno - 2  # a #: comment above it, or above the run of assignments it ends
    while above >= 0 and lines[above].strip() and not lines[above].lstrip().startswith("#"):
        above -= 1
    if above >= 0 and lines[above].lstrip().startswith("#:"):
        return True
    body = list(_top_level_statements(TREES[module].body))
    following = body[body.index(definition) + 1 : body.index(definition) + 2]
    return (
        bool(following)
        and isinstance(following[0], ast.Expr)
        and isinstance(following[0].value, ast.Constant)
        and isinstance(following[0].value.value, str)
    )


@pytest.mark.parametrize("module", LIBRARY)
def test_every_library_module_lists_its_public_names_in_all(module):
    exported = _module_all(module)
    assert exported is not None, f"{module} has no __all__"
    assert len(exported) == len(set(exported)), f"{module}.__all__ lists a name twice"
    assert not [name for name in exported if _is_private(name)], f"{module}.__all__ lists a private name"
    public = {name for name in _definitions(module) if not name.startswith("_")}
    missing = sorted(public - set(exported))
    assert not missing, f"{module} defines public names that __all__ leaves out: {missing}"
    unbound = sorted(set(exported) - set(_definitions(module)) - set(_imported(module)))
    assert not unbound, f"{module}.__all__ lists names the module does not bind: {unbound}"


@pytest.mark.parametrize("module", LIBRARY)
def test_every_name_in_all_exists_and_is_documented(module):
    loaded = importlib.import_module(module)
    exported = _module_all(module) or []
    assert not [name for name in exported if not hasattr(loaded, name)], f"{module}.__all__ names what is not there"
    undocumented = [name for name in exported if not _is_documented(module, name)]
    assert not undocumented, f"{module}: no docstring (or #: comment) for {undocumented}"


def _cli_imports():
    """(importing module, source module, name) for each name ``cli/`` takes from the library."""
    for module in SOURCES:
        if not module.startswith("normaltools.cli"):
            continue
        for node in ast.walk(TREES[module]):
            if isinstance(node, ast.ImportFrom):
                source = _source_module(module, node)
                if source.startswith("normaltools") and not source.startswith(("normaltools.cli", "normaltools.bench")):
                    for alias in node.names:
                        yield module, source, alias.name


def test_the_command_line_imports_only_public_names():
    private = []
    for importer, source, name in _cli_imports():
        if f"{source}.{name}" in SOURCES or name == "__version__":
            continue  # a module, or the version
        exported = normaltools.__all__ if source == "normaltools" else _module_all(source)
        if _is_private(name) or exported is None or name not in exported:
            private.append(f"{importer}: {source}.{name}")
    assert not private, "the command line imports names outside their module's __all__:\n" + "\n".join(private)


def test_every_function_and_class_the_command_line_imports_is_at_the_top_level():
    missing = set()
    for _, source, name in _cli_imports():
        if f"{source}.{name}" in SOURCES or name in NOT_AT_TOP_LEVEL:
            continue
        value = getattr(importlib.import_module(source), name)
        if isinstance(value, (types.FunctionType, type)) and name not in normaltools._EXPORTS:
            missing.add(f"{source}.{name}")
    assert not missing, f"not reachable as normaltools.<name>: {sorted(missing)}"


def test_the_top_level_exports_are_the_table():
    table = next(
        node.value
        for node in TREES["normaltools"].body
        if isinstance(node, ast.AnnAssign | ast.Assign) and "_EXPORTS" in ast.unparse(node).split("=")[0]
    )
    keys = [key.value for key in table.keys]
    assert len(keys) == len(set(keys)), "a name is in _EXPORTS twice (the dict keeps the last)"
    assert normaltools.__all__ == sorted(normaltools._EXPORTS)
    for name, module in normaltools._EXPORTS.items():
        assert name in (_module_all(f"normaltools.{module}") or []), f"{name} is not in normaltools.{module}.__all__"
        assert getattr(normaltools, name) is getattr(importlib.import_module(f"normaltools.{module}"), name)
    listed = {
        name
        for name in dir(normaltools)
        if not name.startswith("_") and not isinstance(getattr(normaltools, name), types.ModuleType)
    }
    assert listed == set(normaltools._EXPORTS)
    with pytest.raises(AttributeError):
        normaltools.no_such_name  # noqa: B018


def _api_pages() -> dict[str, str]:
    return {path.name: path.read_text(encoding="utf-8") for path in sorted((ROOT / "docs" / "api").glob("*.md"))}


def test_every_library_module_is_on_an_api_page():
    import re

    documented = {name for text in _api_pages().values() for name in re.findall(r"^::: (\S+)", text, re.M)}
    assert not sorted(set(LIBRARY) - documented), "modules on no page of docs/api/"
    index = _api_pages()["index.md"]
    assert not [name for name in documented if f"`{name}`" not in index], "docs/api/index.md's table misses a module"


def test_the_api_index_lists_every_top_level_name():
    index = _api_pages()["index.md"]
    assert not [name for name in normaltools._EXPORTS if f"`{name}`" not in index]


def _crossings():
    """(importer, source module, private name) for each underscore name a module takes from
    another: by ``from m import _x``, or as ``m._x`` on a module it imported."""
    found = set()
    for module, tree in TREES.items():
        modules = {}  # local name → imported module
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                source = _source_module(module, node)
                if not source.startswith("normaltools"):
                    continue
                for alias in node.names:
                    if f"{source}.{alias.name}" in SOURCES:
                        modules[alias.asname or alias.name] = f"{source}.{alias.name}"
                    elif _is_private(alias.name) and source != module:
                        found.add((module, source, alias.name))
            elif isinstance(node, ast.Import):
                for alias in node.names:
                    if alias.name.startswith("normaltools."):
                        modules[alias.asname or alias.name] = alias.name
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and _is_private(node.attr):
                target = ast.unparse(node.value)
                if target in modules and modules[target] != module:
                    found.add((module, modules[target], node.attr))
    return found


def test_no_module_uses_another_modules_private_names():
    crossings = sorted(_crossings() - set(ALLOWED_CROSSINGS))
    assert not crossings, "private names crossing modules:\n" + "\n".join(
        f"{importer} takes {source}.{name}" for importer, source, name in crossings
    )


def _import_graph(*, inside_functions: bool) -> dict[str, set[str]]:
    """Module → the package modules importing it runs: each imported module and every package
    above it that is not above the importer (those have run already)."""

    def imports_in(module, body):
        for statement in body:
            if isinstance(statement, (ast.Import, ast.ImportFrom)):
                yield statement
            elif isinstance(statement, (ast.FunctionDef, ast.AsyncFunctionDef)) and not inside_functions:
                continue
            elif isinstance(statement, ast.If) and ast.unparse(statement.test) == "TYPE_CHECKING":
                continue
            else:
                children = [child for child in ast.iter_child_nodes(statement) if isinstance(child, ast.stmt)]
                for handler in getattr(statement, "handlers", []):
                    children += handler.body
                yield from imports_in(module, children)

    graph = {}
    for module, tree in TREES.items():
        targets = set()
        for statement in imports_in(module, tree.body):
            if isinstance(statement, ast.Import):
                targets.update(alias.name for alias in statement.names)
            else:
                source = _source_module(module, statement)
                targets.add(source)
                targets.update(
                    f"{source}.{alias.name}" for alias in statement.names if f"{source}.{alias.name}" in SOURCES
                )
        above = {".".join(module.split(".")[:i]) for i in range(1, module.count(".") + 2)}
        runs = set()
        for target in targets:
            parts = target.split(".")
            runs.update(".".join(parts[:i]) for i in range(1, len(parts) + 1))
        graph[module] = {name for name in runs if name in SOURCES and name not in above}
    return graph


def _cycles(graph):
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node):
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for successor in sorted(graph[node]):
            if successor not in index:
                visit(successor)
                low[node] = min(low[node], low[successor])
            elif successor in on_stack:
                low[node] = min(low[node], index[successor])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(tuple(sorted(component)))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


@pytest.mark.parametrize("inside_functions", [False, True], ids=["at-load", "with-lazy-imports"])
def test_no_import_cycle(inside_functions):
    graph = _import_graph(inside_functions=inside_functions)
    for importer, imported in ALLOWED_CYCLE_EDGES:
        graph[importer].discard(imported)
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(
        " ".join(f"{a}->{b}" for a in cycle for b in sorted(graph[a] & set(cycle))) for cycle in cycles
    )


def test_every_allowed_exception_is_still_needed():
    assert set(ALLOWED_CROSSINGS) <= _crossings()
    graph = _import_graph(inside_functions=True)
    assert all(imported in graph[importer] for importer, imported in ALLOWED_CYCLE_EDGES)
    at_top = {source_name for _, source, source_name in _cli_imports()}
    assert set(NOT_AT_TOP_LEVEL) <= at_top


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [("a", "b", "c")]
    assert _cycles({"a": {"b"}, "b": set()}) == []
