"""The kernels' shared helpers are written once (STYLE.md §3): every function of ``kernels/*.cl``
and ``kernels/*.h`` has one definition, and what two programs share lives in a header.

Not a device test: it reads the sources only.
"""

from __future__ import annotations

import collections
import re
from pathlib import Path

from normaltools import runtime

#: A function definition at the start of a line: qualifiers, a one-word return type (pointers
#: allowed), the name, "(", and a body ("{" before any ";", so a prototype is not one).
DEFINITION = re.compile(
    r"^(?:(?:static|inline|__kernel|TORUS_INLINE|__attribute__\(\(\w+\)\))\s+)*(?:const\s+)?"
    r"[A-Za-z_]\w*\s+\**(?P<name>[A-Za-z_]\w*)\s*\(",
    re.MULTILINE,
)

#: Names allowed more than one definition, each with the reason. None today: two copies of a
#: helper go to a header; two different functions get different names.
ALLOWED_DUPLICATES: dict[str, str] = {}


def _sources() -> list[Path]:
    folder = Path(runtime.kernels_dir())
    return sorted([*folder.glob("*.cl"), *folder.glob("*.h")])


def _definitions() -> dict[str, list[str]]:
    found = collections.defaultdict(list)
    for path in _sources():
        text = path.read_text(encoding="utf-8")
        for match in DEFINITION.finditer(text):
            rest = text[match.end() :]
            brace, semicolon = rest.find("{"), rest.find(";")
            if brace != -1 and (semicolon == -1 or brace < semicolon):
                line = text.count("\n", 0, match.start()) + 1
                found[match["name"]].append(f"{path.name}:{line}")
    return found


def test_the_scan_finds_the_shared_helpers_in_their_headers():
    """The pattern sees helpers of every form (inline, static, TORUS_INLINE, kernels)."""
    definitions = _definitions()
    expected = {
        "wrap_index": "common.h",
        "unit_or_flat": "common.h",
        "sin_cos_turns4": "torus.h",
        "duff_first_vector": "frames.h",
        "sample_index": "samples.h",
        "height_to_normal": "height.cl",
        "safe_normalize": "shading.cl",
        "make_ray": "raycast.h",
    }
    for name, file in expected.items():
        assert [where.split(":")[0] for where in definitions[name]] == [file], (name, definitions[name])


def test_no_kernel_helper_is_defined_twice():
    twice = {name: where for name, where in _definitions().items() if len(where) > 1 and name not in ALLOWED_DUPLICATES}
    assert not twice, f"defined more than once (move it to a header, or rename one): {twice}"


def test_kernels_include_only_headers():
    """A ``.cl`` file is a program, never included by another: shared code goes to a ``.h``, which
    the verdict key hashes (``runtime.verdict_key``), where an included ``.cl`` would be missed."""
    included = {
        (path.name, name)
        for path in _sources()
        for name in re.findall(r'^\s*#\s*include\s+"([^"]+)"', path.read_text(encoding="utf-8"), re.M)
    }
    assert included and all(name.endswith(".h") for _, name in included), sorted(included)
    headers = {path.name for path in _sources() if path.suffix == ".h"}
    assert {name for _, name in included} <= headers


def test_every_include_is_seen_by_pyopencls_binary_cache():
    """pyopencl keys its binary cache on a program's own text and re-checks only the headers its
    pattern finds (``pyopencl.cache.C_INCLUDE_RE``: the line must end after the closing quote), so
    a header behind an ``#include`` with a trailing comment could change while the cache kept
    serving the program built from its old text (it did: a changed raycast.h left occlusion.cl's
    old binary walking the new node layout, which never returned)."""
    from pyopencl.cache import C_INCLUDE_RE

    for path in _sources():
        text = path.read_text(encoding="utf-8")
        lines = [line for line in text.splitlines() if re.match(r"\s*#\s*include\b", line)]
        found = C_INCLUDE_RE.findall(text.encode())
        assert len(found) == len(lines), (path.name, lines)
