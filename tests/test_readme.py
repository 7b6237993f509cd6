"""Every example of the README and of docs/ runs as written, in order, as a reader would paste it.

One test per page. The page's blocks run in the order they appear, in one fresh folder holding
``samples/`` (a copy of the repository's) and the files a reader brings (``reader_files``: small
stand-ins with the names the examples use). ``python`` blocks run in one namespace per page;
each line of a ``sh`` block runs as a command (``normaltools …`` through ``main`` in this process),
as do the ``$ …`` lines of a transcript, whose printed output is compared too; commands that
make pictures run at a small size (``SMALLER``). A command whose comment says ``(exit N)`` must
exit with N; every other one with 0. What the tests do not run is
listed in ``NOT_RUN``, each with its reason, and every entry must still match a line of the docs.
"""

from __future__ import annotations

import contextlib
import logging
import re
import shlex
import shutil
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = ["README.md"] + sorted(f"docs/{page.name}" for page in (ROOT / "docs").glob("*.md"))

#: Lines of sh blocks not run here (a prefix of the line → why).
NOT_RUN = {
    "python3 -m venv .venv": "the README's two install commands: .ci/run runs the second one as written",
    "pip install": "installs packages",
    "normaltools bench": "a benchmark run takes minutes; tests/test_bench.py runs the suite at tiny sizes",
    "python benchmarks/": "a benchmark run takes minutes; tests/test_bench.py runs the suite at tiny sizes",
    "python docs/make_figures.py": "the full benchmark run behind every figure",
    "pytest -m stability": "part of this test suite",
    "python tests/fuzz_readers.py": "fuzzing rounds from the repository; tests/test_fuzz.py runs a short one",
    "dask scheduler &": "starts servers in the background",
    "normaltools studio": "serves the page until Ctrl-C; tests/test_studio_page.py drives it in a browser",
    "NORMALTOOLS_DEVICE=intel python my_script.py": "the reader's own script; tests/test_devices.py tests the variable",
    "normaltools height2normal heights/ --out-dir normals/ --scheduler tcp://": "needs a cluster of your own",
    "normaltools height2normal big.tif big_normal.zarr --scheduler tcp://": "needs a cluster of your own",
}
_used = set()

#: Options the tests set on commands that make pictures, so that the suite stays quick: the
#: command runs as written otherwise (name → (option, values)).
SMALLER = {
    "render": [("--size", ["96", "64"])],
    "preview": [("--size", ["48"]), ("--light-orbit", ["2"])],
    "bake": [("--size", ["128"])],
    "bake-torus": [("--size", ["128"])],
}


def smaller(words):
    """``words`` with SMALLER's options replacing (or, for --size, added to) the command's."""
    words = list(words)
    for option, values in SMALLER.get(words[1] if len(words) > 1 else "", []):
        if option in words:
            at = words.index(option)
            words[at + 1 : at + 1 + len(values)] = values
        elif option == "--size":
            words += [option, *values]
    return words


def blocks(page):
    """(language, text, line) of each fenced block of a page, in order."""
    text = (ROOT / page).read_text(encoding="utf-8")
    for match in re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M):
        yield match.group(1), match.group(2), text[: match.start()].count("\n") + 2


def commands(language, text):
    """(command line, expected output or None) of a block: every line of an sh block, the ``$``
    lines of a transcript with the lines printed after each."""
    lines = text.splitlines()
    if language == "sh":
        return [(line, None) for line in lines if line.strip() and not line.lstrip().startswith("#")]
    if language == "" and lines and lines[0].startswith("$ "):
        found = []
        for line in lines:
            if line.startswith("$ "):
                found.append([line[2:], []])
            else:
                found[-1][1].append(line)
        return [(line, " ".join(" ".join(output).split())) for line, output in found]
    return []


def _not_run(line):
    for prefix, reason in NOT_RUN.items():
        if line.startswith(prefix):
            _used.add(prefix)
            return reason
    return None


def run_command(line, expected_output, where, capsys, monkeypatch):
    from normaltools.cli.main import main

    words = shlex.split(line, comments=True)
    environment = {}
    while words and re.fullmatch(r"[A-Z_]+=.*", words[0]):
        name, value = words.pop(0).split("=", 1)
        environment[name] = value
    status = re.search(r"\(exit (\d+)\)", line)
    expected = int(status.group(1)) if status else 0
    if expected_output is not None and f"normaltools {words[1]}: error:" in expected_output:
        expected = 2  # a transcript of a usage error
    assert words[0] == "normaltools", f"{where}: `{line}`: only normaltools commands run here (or add to NOT_RUN)"
    with monkeypatch.context() as patch:
        for name, value in environment.items():
            patch.setenv(name, value)
        capsys.readouterr()
        try:
            got = main(smaller(words)[1:])
        except Exception:  # noqa: BLE001 - with --debug the error propagates: the script's exit 1
            if "--debug" not in words:
                raise
            got = 1
        out, err = capsys.readouterr()
    assert got == expected, f"{where}: `{line}` exited {got}, not {expected}:\n{out}{err}"
    if expected_output is not None:
        printed = " ".join((out + err).split())
        assert printed == expected_output, f"{where}: `{line}` printed\n{printed}\nnot\n{expected_output}"


def _normal_map(heights, **options):
    import normaltools as nt

    return nt.height_to_normal_map(heights, strength=4, **options)


@pytest.fixture(scope="session")
def reader_files(tmp_path_factory):
    """The files the examples take as given, small, under the names the examples use."""
    import tifffile
    import zarr

    import normaltools as nt
    from normaltools.torus import tessellate_torus

    folder = tmp_path_factory.mktemp("reader")
    rng = np.random.default_rng(22)
    rows, cols = np.mgrid[0:64, 0:64] / 64.0
    smooth = (0.5 + 0.25 * np.sin(2 * np.pi * cols * 2) * np.cos(2 * np.pi * rows * 3)).astype(np.float32)
    grainy = (0.5 * smooth + 0.5 * rng.random((64, 64))).astype(np.float32)
    nt.write_image(folder / "brick.png", nt.read_image(ROOT / "samples" / "brick.png")[:128, :128])
    for name, heights in [("rock.png", grainy), ("huge.png", smooth), ("terrain32k.png", smooth)]:
        nt.write_image(folder / name, np.rint(heights * 65535).astype(np.uint16))
    nt.write_image(folder / "rock.exr", grainy)
    nt.write_image(folder / "terrain.tif", grainy)
    for batch in ("heights", "textures"):
        (folder / batch).mkdir()
        for index, heights in enumerate((smooth, grainy)):
            nt.write_image(folder / batch / f"h{index}.png", np.rint(heights * 255).astype(np.uint8))
    albedo = np.dstack([np.full((64, 64, 3), 140, np.uint8), np.rint(smooth * 255).astype(np.uint8)])
    nt.write_image(folder / "albedo_bump.png", albedo)
    for name, heights, y in [
        ("wall_n.png", smooth, "opengl"),
        ("pores_n.png", grainy, "opengl"),
        ("mystery_n.png", grainy, "directx"),
        ("old_n.png", smooth, "directx"),
        ("unreal_n.png", grainy, "directx"),
        ("model_normal.png", grainy, "opengl"),
    ]:
        nt.write_image(folder / name, _normal_map(heights, y=y))
    nt.write_image(folder / "wear.png", np.rint(smooth * 255).astype(np.uint8))
    nt.write_image(folder / "brick_normal.png", nt.height_to_normal_map(nt.read_image(folder / "brick.png")))
    with_nan = grainy.copy()
    with_nan[3, 5] = np.nan
    nt.write_image(folder / "h.tif", with_nan)
    tifffile.imwrite(folder / "big64.tif", np.full((8, 8), 1e300))
    tifffile.imwrite(folder / "dem.tif", np.where(rng.random((64, 64)) < 0.01, np.nan, grainy * 1000))
    tifffile.imwrite(folder / "big.tif", np.tile(grainy, (2, 2)), tile=(64, 64))
    store = zarr.create_array(str(folder / "heights.zarr"), shape=(128, 128), chunks=(64, 64), dtype="float32")
    store[:] = np.tile(smooth, (2, 2))
    nt.write_mesh(folder / "model.glb", tessellate_torus(1.0, 0.25, segments=(24, 12)))
    nt.write_mesh(folder / "low.obj", tessellate_torus(1.0, 0.25, segments=(24, 12)))
    nt.write_mesh(folder / "cage.obj", tessellate_torus(1.0, 0.28, segments=(24, 12)))
    nt.write_mesh(folder / "high.ply", tessellate_torus(1.0, 0.25, segments=(96, 48)))
    # The out-dir of the batch examples: height2normal --out-dir still needs it to exist.
    (folder / "normals").mkdir()
    return folder


@pytest.mark.parametrize("page", PAGES)
def test_examples_run_in_order(page, reader_files, tmp_path, monkeypatch, capsys):
    where_ = tmp_path / "reader"
    shutil.copytree(reader_files, where_, symlinks=True)
    shutil.copytree(ROOT / "samples", where_ / "samples")  # a copy: examples may write beside it
    monkeypatch.chdir(where_)
    monkeypatch.delenv("NORMALTOOLS_BACKEND", raising=False)
    namespace = {"__name__": "__main__"}
    with _logging_restored():
        ran = _run_page(page, namespace, capsys, monkeypatch)
    if page == "README.md":
        assert ran and (where_ / "brick_normal.png").is_file() and (where_ / "torus.glb").is_file()


@contextlib.contextmanager
def _logging_restored():
    """A page may configure logging (docs/troubleshooting.md does): undo it for the next tests."""
    loggers = [logging.getLogger(), logging.getLogger("normaltools")]
    saved = [(logger, logger.level, list(logger.handlers)) for logger in loggers]
    try:
        yield
    finally:
        for logger, level, handlers in saved:
            logger.setLevel(level)
            logger.handlers[:] = handlers


def _run_page(page, namespace, capsys, monkeypatch):
    ran = 0
    for language, text, line in blocks(page):
        where = f"{page}:{line}"
        if language == "python":
            exec(compile(text, where, "exec"), namespace)
            ran += 1
            continue
        for command, expected_output in commands(language, text):
            if _not_run(command) is None:
                run_command(command, expected_output, where, capsys, monkeypatch)
                ran += 1
    return ran


def test_not_run_lines_exist():
    """Every NOT_RUN entry still names a line of the docs (so the list cannot go stale)."""
    for page in PAGES:
        for language, text, _ in blocks(page):
            for command, _ in commands(language, text):
                _not_run(command)
    assert _used == set(NOT_RUN), f"NOT_RUN entries matching no line: {set(NOT_RUN) - _used}"


def test_dask_example_without_the_extra_names_it(monkeypatch):
    """The README's ``import normaltools.dask`` without dask installed says which extra to install."""
    import importlib
    import sys

    import normaltools

    monkeypatch.setitem(sys.modules, "dask", None)  # import dask now raises ImportError
    monkeypatch.delitem(sys.modules, "normaltools.dask", raising=False)
    monkeypatch.delattr(normaltools, "dask", raising=False)
    with pytest.raises(ModuleNotFoundError, match=r"pip install 'normaltools\[dask\]'"):
        importlib.import_module("normaltools.dask")


def _anchor(heading):
    """GitHub's anchor of a Markdown heading."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _headings(path):
    return [
        line.lstrip("#").strip() for line in path.read_text(encoding="utf-8").splitlines() if re.match(r"#{1,6} ", line)
    ]


def test_links_between_pages_resolve():
    """Every relative link of the README and docs names a file that exists, and a heading in it."""
    broken = []
    for page in PAGES:
        text = (ROOT / page).read_text(encoding="utf-8")
        text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            if re.match(r"[a-z]+:", target):
                continue
            path, _, anchor = target.partition("#")
            file = (ROOT / page).parent / path if path else ROOT / page
            if not file.exists():
                broken.append(f"{page}: {target} (no such file)")
            elif anchor and file.suffix == ".md" and anchor not in {_anchor(h) for h in _headings(file)}:
                broken.append(f"{page}: {target} (no such heading)")
    assert not broken, "\n".join(broken)


def test_conventions_cited_by_the_source_exist():
    """Docstrings and kernel comments cite docs/conventions.md by section: each section exists,
    and nothing cites the internal design notes the repository does not ship."""
    sections = set(_headings(ROOT / "docs" / "conventions.md"))
    missing, design = [], []
    for folder in ("normaltools", "kernels", "cli", "tests", "docs", "benchmarks", "samples"):
        for path in sorted((ROOT / folder).rglob("*")):
            if path.suffix not in (".py", ".cl", ".h", ".md") or path.name == "test_readme.py":
                continue
            text = path.read_text(encoding="utf-8")
            if "DESIGN.md" in text:
                design.append(str(path.relative_to(ROOT)))
            flat = re.sub(r"\s*\n\s*(?:\*|#|//)?\s*", " ", text)
            for name in re.findall(r"conventions\.md(?:'s)?,? \(?\"([^\"]+)\"", flat):
                if name not in sections:
                    missing.append(f"{path.relative_to(ROOT)}: {name!r}")
    if "DESIGN.md" in (ROOT / "README.md").read_text(encoding="utf-8"):
        design.append("README.md")
    assert not design, f"cite docs/conventions.md, not DESIGN.md: {design}"
    assert not missing, f"no such section in docs/conventions.md: {missing}"
