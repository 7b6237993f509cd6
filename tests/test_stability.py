"""The stability catalogue (docs/stability.md) and the tests stay in step.

Each row's test lives with its concept's tests; this file holds only the consistency check (and
tests for rows that have no concept file yet — none today). The tests are found by parsing the
test files (``ast``), so the check needs no collection run and sees parametrized tests once.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CATALOGUE = ROOT / "docs" / "stability.md"
TEST_NAME = re.compile(r"`(tests/[\w/]+\.py)::(\w+)`")


def catalogue_rows():
    """(method, condition, test cell) of every row of the catalogue's table."""
    rows = []
    for line in CATALOGUE.read_text(encoding="utf-8").splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if not line.startswith("|") or len(cells) < 4 or set(cells[0]) <= set("-: ") or cells[0] == "method":
            continue
        rows.append((cells[0], cells[1], cells[-1]))
    return rows


def _is_stability_mark(decorator):
    target = decorator.func if isinstance(decorator, ast.Call) else decorator
    return ast.unparse(target) == "pytest.mark.stability"


def defined_tests(path):
    """name → whether it is marked ``@pytest.mark.stability``, for every test function of a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = {}
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name.startswith("test_"):
            found[node.name] = any(_is_stability_mark(d) for d in node.decorator_list)
    return found


def test_every_row_names_an_existing_test_and_every_stability_test_has_a_row():
    rows = catalogue_rows()
    assert len(rows) >= 30, "the catalogue's table was not found"
    named = set()
    for method, condition, cell in rows:
        match = TEST_NAME.fullmatch(cell)
        if match is None:
            assert cell.startswith("pending (issue "), f"row {method} / {condition}: no test named ({cell!r})"
            continue
        file, name = match.groups()
        path = ROOT / file
        assert path.is_file(), f"row {method} / {condition}: {file} does not exist"
        functions = defined_tests(path)
        assert name in functions, f"row {method} / {condition}: {file} has no {name}"
        assert functions[name], f"{file}::{name} is in the catalogue but not marked @pytest.mark.stability"
        named.add((file, name))
    marked = {
        (f"tests/{path.name}", name)
        for path in sorted((ROOT / "tests").glob("test_*.py"))
        for name, is_marked in defined_tests(path).items()
        if is_marked
    }
    missing = sorted(marked - named)
    assert not missing, f"marked @pytest.mark.stability but in no row of docs/stability.md: {missing}"


def test_the_consistency_check_sees_marks_and_rows():
    """The parser itself: it finds this repository's marks and tells a marked test from another."""
    functions = defined_tests(ROOT / "tests" / "test_frames.py")
    assert functions["test_tangent_parallel_to_the_normal_falls_back"] is True
    assert functions["test_world_and_tangent_are_exact_inverses"] is False
    cells = [cell for _, _, cell in catalogue_rows()]
    assert "`tests/test_codec.py::test_zero_length_decodes_to_flat_and_is_counted`" in cells
    assert TEST_NAME.fullmatch("`tests/test_bake.py::test_rays_that_miss_are_reported_flat_and_finite`")
    assert TEST_NAME.fullmatch("pending (issue 9)") is None  # a pending row names no test
