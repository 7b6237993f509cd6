"""Hostile and odd inputs of issue 22, command by command: each is refused in one line naming the
file, with a non-zero exit, no output (partial or hidden) and its inputs untouched; or, where
the input is merely unusual (a mesh with no normals), the command does what it can.

One parametrized test per class of failure, one case per reproduction of the issue.
"""

from __future__ import annotations

import numpy as np
import pytest

from normaltools.cli.main import main
from normaltools.io import read_image


def _folder_state(folder):
    """Every name under ``folder`` (hidden ones included) with its bytes (links: their target)."""
    state = {}
    for path in sorted(folder.rglob("*")):
        if path.is_symlink():
            state[str(path.relative_to(folder))] = ("link", str(path.readlink()))
        elif path.is_file():
            state[str(path.relative_to(folder))] = path.read_bytes()
        else:
            state[str(path.relative_to(folder))] = "other"
    return state


def refused(folder, capsys, arguments, *, expect, status=1):
    """Run ``arguments`` in ``folder``: exit ``status``, one stderr line holding ``expect``, the
    folder as it was."""
    before = _folder_state(folder)
    assert main(arguments) == status
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1, lines
    assert expect in lines[0], lines[0]
    assert "internal error" not in lines[0]
    assert _folder_state(folder) == before
    return lines[0]


# ---------------------------------------------------------------------------------------------
# render MESH: what a mesh file lacks is computed, what cannot be drawn is refused

TRIANGLE = "v 0 0 0\nv 1 0 0\nv 0 1 0\n"
MESHES_THAT_RENDER = {
    "one triangle": TRIANGLE + "f 1 2 3\n",
    "one triangle with uv": TRIANGLE + "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "uv all at one point": TRIANGLE + "vt 0 0\nvt 0 0\nvt 0 0\nf 1/1 2/2 3/3\n",
    "zero-length normals": TRIANGLE + "vn 0 0 0\nvn 0 0 0\nvn 0 0 0\nf 1//1 2//2 3//3\n",
    "far from the origin": "v 1e7 1e7 1e7\nv 10000001 1e7 1e7\nv 1e7 10000001 1e7\nf 1 2 3\n",
    "tiny": "v 0 0 0\nv 1e-9 0 0\nv 0 1e-9 0\nf 1 2 3\n",
}


@pytest.mark.parametrize("case", MESHES_THAT_RENDER)
def test_render_of_a_mesh_without_normals_or_tangents(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.obj").write_text(MESHES_THAT_RENDER[case])
    assert main(["render", "m.obj", "out.png", "--size", "24", "24", "-q"]) == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""
    picture = read_image(tmp_path / "out.png")
    assert len(np.unique(picture.reshape(-1, 3), axis=0)) > 1  # the triangle shows


MESHES_REFUSED = {
    "degenerate": (TRIANGLE.replace("v 0 1 0", "v 2 0 0") + "f 1 2 3\n", "zero area"),
    "one point": ("v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n", "zero area"),
    "no faces": (TRIANGLE, "no triangles"),
    "huge": ("v 0 0 0\nv 1e30 0 0\nv 0 1e30 0\nf 1 2 3\n", "beyond ±1e+18"),
    "smaller than float32 resolves": ("v 0 0 0\nv 1e-30 0 0\nv 0 1e-30 0\nf 1 2 3\n", "scale it up"),
}


@pytest.mark.parametrize("case", MESHES_REFUSED)
def test_render_refuses_a_mesh_with_nothing_to_draw_in_one_line(tmp_path, monkeypatch, capsys, case):
    monkeypatch.chdir(tmp_path)
    text, expect = MESHES_REFUSED[case]
    (tmp_path / "m.obj").write_text(text)
    line = refused(tmp_path, capsys, ["render", "m.obj", "out.png", "--size", "24", "24"], expect=expect)
    assert line.startswith("normaltools render: error: m.obj: ")


@pytest.mark.parametrize(
    "arguments, expect",
    [
        (["torus", "out.png", "--segments", "40", "40"], "a torus of 40 × 40 segments: 3,200 triangles"),
        (["bump-vs-displaced", "out.png", "--segments", "40", "40"], "2 tori of 40 × 40 segments: 6,400 triangles"),
        (["m.obj", "out.png"], "m.obj: the mesh: 1 triangles"),
    ],
)
def test_render_refuses_more_triangles_than_memory_holds_before_building_them(
    tmp_path, monkeypatch, capsys, arguments, expect
):
    """The issue's case was --segments 3000 3000 (18 M triangles, ≈ 19 GB); here a machine of
    2 MiB, so that the code before the check renders a small torus instead of filling memory."""
    import normaltools.io.images as images
    from normaltools.render import scenes

    monkeypatch.chdir(tmp_path)
    (tmp_path / "m.obj").write_text(MESHES_THAT_RENDER["one triangle"])
    monkeypatch.setattr(images, "available_memory", lambda: 2 * 2**20)
    if arguments[0] == "m.obj":
        monkeypatch.setattr(scenes, "RENDER_BYTES_PER_TRIANGLE", 4 * 2**20)
    status = 1 if arguments[0] == "m.obj" else 2
    refused(tmp_path, capsys, ["render", "--size", "24", "24", *arguments], expect=expect, status=status)


# ---------------------------------------------------------------------------------------------
# What is not a regular file is refused before it is opened (a FIFO would block, /dev/zero never end)

import contextlib  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import signal  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import textwrap  # noqa: E402


@contextlib.contextmanager
def _alarm(seconds):
    """Turn a hang into an exception (the test fails instead of blocking the suite)."""

    def ring(signum, frame):
        raise TimeoutError(f"still blocked after {seconds} s")

    previous = signal.signal(signal.SIGALRM, ring)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


@pytest.mark.parametrize(
    "arguments",
    [
        ["convert", "in.png", "out.png"],
        ["convert", "in.dds", "out.png"],
        ["convert", "in.ktx2", "out.png"],
        ["height2normal", "in.png", "out.png"],
        ["height2normal", "in.dds", "out.png"],
        ["inspect", "in.png"],
        ["preview", "in.png", "out.png"],
        ["blend", "in.png", "in.png", "out.png"],
        ["normal2height", "in.png", "out.exr"],
        ["curvature", "in.png", "out.png"],
        ["render", "in.obj", "out.png"],
        ["render", "in.glb", "out.png"],
        ["render", "in.ply", "out.png"],
        ["bake", "in.obj", "in.obj", "out.png"],
    ],
    ids=lambda arguments: "-".join(arguments[:2]),
)
def test_a_fifo_is_refused_by_every_reader_of_the_command_line(tmp_path, monkeypatch, capsys, arguments):
    monkeypatch.chdir(tmp_path)
    name = arguments[1]
    os.mkfifo(tmp_path / name)
    with _alarm(20):
        refused(tmp_path, capsys, arguments, expect=f"{name}: not a regular file")


READERS = {
    "read_image": ("normaltools.io", "read_image", ".png"),
    "read_texture dds": ("normaltools.io", "read_texture", ".dds"),
    "read_texture ktx2": ("normaltools.io", "read_texture", ".ktx2"),
    "read_ktx_cubemap": ("normaltools.io", "read_ktx_cubemap", ".ktx"),
    "read_mesh obj": ("normaltools.io", "read_mesh", ".obj"),
    "read_mesh glb": ("normaltools.io", "read_mesh", ".glb"),
    "read_mesh ply": ("normaltools.io", "read_mesh", ".ply"),
}


def test_links_to_devices_and_fifos_are_refused_by_every_reader(tmp_path):
    """Every library reader on a FIFO and on links to /dev/zero and /dev/urandom, in a child
    bounded in time (an alarm per read) and memory (RLIMIT_AS), which reports what each raised."""
    cases = []
    for label, (module, function, extension) in READERS.items():
        for kind, target in (("fifo", None), ("zero", "/dev/zero"), ("urandom", "/dev/urandom")):
            path = tmp_path / f"{kind}_{function}{extension}"
            if not path.exists() and not path.is_symlink():
                os.mkfifo(path) if target is None else os.symlink(target, path)
            cases.append((f"{label} {kind}", module, function, str(path)))
    script = textwrap.dedent("""
        import importlib, json, resource, signal, sys
        resource.setrlimit(resource.RLIMIT_AS, (3 * 2**30, 3 * 2**30))
        def ring(signum, frame):
            raise TimeoutError("blocked")
        signal.signal(signal.SIGALRM, ring)
        results = {}
        for label, module, function, path in json.loads(sys.argv[1]):
            signal.alarm(5)
            try:
                getattr(importlib.import_module(module), function)(path)
                results[label] = "read"
            except BaseException as error:
                results[label] = f"{type(error).__name__}: {error}"
            finally:
                signal.alarm(0)
        print(json.dumps(results))
    """)
    done = subprocess.run(
        [sys.executable, "-c", script, json.dumps(cases)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "NORMALTOOLS_TEST_NO_OPENCL": "1"},
    )
    assert done.returncode == 0, done.stderr
    results = json.loads(done.stdout)
    expected = {label: f"ImageFileError: {path}: not a regular file" for label, _, _, path in cases}
    assert results == expected


# ---------------------------------------------------------------------------------------------
# Internal errors where a clean line belongs


@pytest.fixture
def stores(tmp_path):
    """A good zarr store of heights, one whose first chunk is truncated, and a lone zarr.json
    declaring 4000² float32 in 1 × 1 chunks."""
    zarr = pytest.importorskip("zarr")
    rows, cols = np.mgrid[0:128, 0:128]
    good = zarr.create_array(str(tmp_path / "good.zarr"), shape=(128, 128), chunks=(64, 64), dtype="float32")
    good[:] = (0.5 + 0.25 * np.sin(cols / 9.0) * np.cos(rows / 7.0)).astype(np.float32)
    import shutil

    shutil.copytree(tmp_path / "good.zarr", tmp_path / "bad.zarr")
    chunk = tmp_path / "bad.zarr" / "c" / "0" / "0"
    chunk.write_bytes(chunk.read_bytes()[: len(chunk.read_bytes()) // 2])
    metadata = json.loads((tmp_path / "good.zarr" / "zarr.json").read_text())
    metadata["shape"] = [4000, 4000]
    metadata["chunk_grid"]["configuration"]["chunk_shape"] = [1, 1]
    (tmp_path / "absurd.zarr").mkdir()
    (tmp_path / "absurd.zarr" / "zarr.json").write_text(json.dumps(metadata))
    return tmp_path


@pytest.mark.parametrize(
    "store, target, expect",
    [
        ("bad.zarr", "out.zarr", "bad.zarr: cannot read rows 0..128, columns 0..128 of the zarr array (RuntimeError"),
        ("bad.zarr", "out.tif", "bad.zarr: cannot read rows 0..128"),
        ("absurd.zarr", "out.zarr", "absurd.zarr: 4000 × 4000 in chunks of 1 × 1 is 16,000,000 chunks"),
    ],
)
def test_a_corrupt_or_absurd_zarr_store_is_one_line(stores, monkeypatch, capsys, store, target, expect):
    monkeypatch.chdir(stores)
    with _alarm(60):
        line = refused(stores, capsys, ["height2normal", store, target], expect=expect)
    assert line.startswith("normaltools height2normal: error: ")


def test_a_corrupt_zarr_chunk_on_local_workers_is_one_line(stores, monkeypatch, capfd):
    """The workers' own 'Compute Failed' tracebacks stay off the terminal too."""
    pytest.importorskip("distributed")
    monkeypatch.chdir(stores)
    before = _folder_state(stores)
    with _alarm(120):
        status = main(["height2normal", "bad.zarr", "out.tif", "--scheduler", "local:2"])
    out, err = capfd.readouterr()
    assert status == 1
    assert [line for line in err.splitlines() if line] == [
        "normaltools height2normal: error: bad.zarr: cannot read rows 0..128, columns 0..128 of the zarr array "
        "(RuntimeError: Zstd decompression error: invalid input data)"
    ], err
    assert _folder_state(stores) == before


def test_the_zarr_reader_reads_what_zarr_holds(stores):
    from normaltools.io.tiles import read_tiles

    zarr = pytest.importorskip("zarr")
    source = read_tiles(stores / "good.zarr", tile=32)
    assert source.array.chunks == ((64, 64), (64, 64))  # whole store chunks, at least the tile
    assert np.array_equal(source.array.compute(), zarr.open_array(str(stores / "good.zarr"), mode="r")[:])


@pytest.fixture
def maps(tmp_path):
    from normaltools import encode_normals, height_to_normal
    from normaltools.io import write_image

    rows, cols = np.mgrid[0:32, 0:32]
    heights = (0.5 + 0.25 * np.sin(cols / 3.0) * np.cos(rows / 5.0)).astype(np.float32)
    write_image(tmp_path / "n.png", encode_normals(height_to_normal(heights, backend="numpy"), bits=8, backend="numpy"))
    write_image(tmp_path / "h.png", np.rint(heights * 65535).astype(np.uint16))
    write_image(tmp_path / "nan.exr", np.full((16, 16, 3), np.nan, np.float32))
    write_image(tmp_path / "nan_height.exr", np.full((16, 16), np.nan, np.float32))
    write_image(tmp_path / "huge.exr", np.full((16, 16, 3), 1e30, np.float32))
    return tmp_path


@pytest.mark.parametrize(
    "arguments, status, expect",
    [
        (["normal2height", "n.png", "out.exr", "--strength=1e-40"], 2, "strength 1e-40 is too small"),
        (["blend", "nan.exr", "n.png", "out.exr"], 1, "nan.exr: stored normals contain NaN"),
        (["blend", "n.png", "nan.exr", "out.exr"], 1, "nan.exr: stored normals contain NaN"),
        (["normal2height", "nan.exr", "out.exr"], 1, "nan.exr: stored normals contain NaN"),
        (["curvature", "nan.exr", "out.exr"], 1, "nan.exr: stored normals contain NaN"),
        (["inspect", "nan.exr"], 1, "nan.exr: the map contains NaN"),
        (["preview", "nan.exr", "out.png"], 1, "nan.exr: stored normals contain NaN"),
        (["render", "wall", "out.png", "--normal-map", "nan.exr", "--size", "8", "8"], 1, "nan.exr: stored normals"),
        (["convert", "nan.exr", "out.png"], 1, "nan.exr: stored normals contain NaN"),
        (
            ["bake-torus", "out.png", "--height", "nan_height.exr", "--displace", "0.1", "--size", "8"],
            1,
            "nan_height.exr: height contains NaN",
        ),
        (
            ["bake-torus", "out.png", "--height", "n.png", "--displace", "1e30", "--size", "8"],
            2,
            "--displace 1e+30: the displaced torus would reach beyond ±1e+18",
        ),
    ],
    ids=[
        "normal2height-tiny-strength",
        "blend-base",
        "blend-detail",
        "normal2height",
        "curvature",
        "inspect",
        "preview",
        "render-normal-map",
        "convert",
        "bake-torus-nan",
        "bake-torus-huge",
    ],
)
def test_bad_data_is_one_line_naming_its_file(maps, monkeypatch, capsys, arguments, status, expect):
    monkeypatch.chdir(maps)
    refused(maps, capsys, arguments, expect=expect, status=status)


def test_inspect_of_huge_components_says_not_a_normal_map_quietly(maps, monkeypatch, capfd):
    import warnings

    monkeypatch.chdir(maps)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # NumPy's overflow RuntimeWarning was printed
        assert main(["inspect", "huge.exr", "--json"]) == 0
    out, err = capfd.readouterr()
    assert err == ""
    report = json.loads(out)
    assert report["encoding"]["verdict"] == "not a normal map"


BAKE_MESHES = {
    "big.obj": "v 0 0 0\nv 1e19 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "big_uv.obj": TRIANGLE + "vt 0 0\nvt 1e19 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "point.obj": "v 0 0 0\nv 0 0 0\nv 0 0 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
    "uv_point.obj": TRIANGLE + "vt 0 0\nvt 0 0\nvt 0 0\nf 1/1 2/2 3/3\n",
    "line.obj": "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
    "good.obj": TRIANGLE + "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n",
}


@pytest.mark.parametrize(
    "low, high, expect",
    [
        ("big.obj", "good.obj", "big.obj: the low mesh's positions reach beyond ±1e+18"),
        ("big_uv.obj", "good.obj", "big_uv.obj: the low mesh's uv reach beyond ±1e+18"),
        ("point.obj", "good.obj", "point.obj: every one of the low mesh's 1 triangles has zero area"),
        ("uv_point.obj", "good.obj", "uv_point.obj: every one of the low mesh's 1 triangles has zero area in uv"),
        ("good.obj", "line.obj", "line.obj: every one of the high mesh's 1 triangles has zero area"),
        ("good.obj", "big.obj", "big.obj: the high mesh's positions reach beyond ±1e+18"),
    ],
)
def test_bake_names_the_mesh_it_cannot_bake(tmp_path, monkeypatch, capsys, low, high, expect):
    """The low mesh at one point got 'front + rear must be positive' though neither was given."""
    monkeypatch.chdir(tmp_path)
    for name, text in BAKE_MESHES.items():
        (tmp_path / name).write_text(text)
    line = refused(tmp_path, capsys, ["bake", low, high, "out.png", "--size", "8"], expect=expect)
    assert "front + rear" not in line


# ---------------------------------------------------------------------------------------------
# Open files, pictures, messages


def test_a_light_orbit_holds_no_open_file_per_frame(maps):
    """preview --light-orbit N kept two descriptors per frame until the end: 'Too many open
    files' at 24 frames under ulimit -n 40. A child under that limit writes 30."""
    script = (
        "import resource, sys; resource.setrlimit(resource.RLIMIT_NOFILE, (40, 40)); "
        "from normaltools.cli.main import main; sys.exit(main(sys.argv[1:]))"
    )
    done = subprocess.run(
        [
            sys.executable,
            "-c",
            script,
            "preview",
            str(maps / "n.png"),
            str(maps / "f.png"),
            "--light-orbit",
            "30",
            "--size",
            "16",
            "-q",
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=maps.parent,
    )
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in maps.glob("f_*.png")) == [f"f_{k:04d}.png" for k in range(30)]
    assert not [p for p in maps.iterdir() if p.name.startswith(".")]  # no temporary left


def test_parked_outputs_publish_together_or_not_at_all(tmp_path):
    from normaltools.io import publication, write_image

    descriptors = len(os.listdir("/proc/self/fd"))
    with pytest.raises(KeyboardInterrupt):
        with publication() as transaction:
            for k in range(50):
                write_image(tmp_path / f"a{k}.png", np.full((2, 2), k, np.uint8), transaction=transaction)
            assert len(os.listdir("/proc/self/fd")) <= descriptors + 2  # one for the folder
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []  # nothing published, no temporary left
    (tmp_path / "a3.png").write_bytes(b"old")
    with publication() as transaction:
        for k in range(50):
            write_image(tmp_path / f"a{k}.png", np.full((2, 2), k, np.uint8), transaction=transaction)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"a{k}.png" for k in range(50))
    assert read_image(tmp_path / "a3.png")[0, 0, 0] == 3
    assert len(os.listdir("/proc/self/fd")) == descriptors


def test_a_bake_with_misses_says_how_many_and_which_distance_to_raise(tmp_path, monkeypatch, capsys):
    """bake --front 0.02 --rear 0.02 onto a displaced torus missed 145,244 texels with no hint."""
    import re

    monkeypatch.chdir(tmp_path)
    bump = str(__import__("pathlib").Path(__file__).resolve().parent.parent / "samples" / "bump.png")
    assert main(["torus", "low.obj", "--segments", "24", "12", "-q"]) == 0
    assert main(["torus", "high.glb", "--segments", "96", "48", "--height", bump, "--displace", "0.1", "-q"]) == 0
    assert (
        main(["bake", "low.obj", "high.glb", "a.png", "--size", "32", "--front", "0.01", "--rear", "0.01", "-q"]) == 0
    )
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1, lines
    found = re.fullmatch(
        r"([\d,]+) of 1,024 covered texels missed the high mesh \(rays from 0.01 above to 0.01 "
        r"below the low surface\); the hits lie \+[\d.]+ … \+([\d.]+) from it, up to the limit: "
        r"try --front ([\d.]+)",
        lines[0],
    )
    assert found, lines[0]
    missed, highest, front = int(found[1].replace(",", "")), float(found[2]), float(found[3])
    assert missed > 0 and highest <= 0.01 and front == pytest.approx(2 * 0.01, rel=1e-3)
    assert main(["bake", "low.obj", "high.glb", "b.png", "--size", "32", "--front", "0.2", "--rear", "0.01", "-q"]) == 0
    assert capsys.readouterr().err == ""  # the displacement (≤ 0.1) is covered: no miss, no line


def test_caption_writes_white_text_on_a_dark_box_and_nothing_else():
    from normaltools.render.captions import BOX_SHADE, caption

    image = np.full((64, 160, 3), 0.5, np.float32)
    captioned = caption(image, "OpenGL (green up)")
    assert captioned.dtype == np.float32 and captioned.shape == image.shape
    changed = np.any(captioned != image, axis=2)
    rows, cols = np.nonzero(changed)
    assert rows.max() < 20 and cols.max() < 140  # the top left corner only
    assert captioned.max() > 0.9 and captioned.min() == pytest.approx(0.5 * BOX_SHADE)  # antialiased glyphs
    assert np.any(caption(image, "DirectX (green down)") != captioned)


def test_preview_labels_its_opengl_and_directx_columns(maps, monkeypatch):
    monkeypatch.chdir(maps)
    size = 96
    assert main(["preview", "n.png", "both.png", "--size", str(size), "-q"]) == 0
    assert main(["preview", "n.png", "gl.png", "--size", str(size), "--y", "opengl", "-q"]) == 0
    assert main(["preview", "n.png", "dx.png", "--size", str(size), "--y", "directx", "-q"]) == 0
    both, gl, dx = (read_image(maps / name) for name in ("both.png", "gl.png", "dx.png"))
    right = both.shape[1] - size
    for column, single in ((both[:, :size], gl), (both[:, right:], dx)):
        assert np.array_equal(column[size:], single[size:])  # below the caption, the same picture
        top = column[: size // 4, :size] != single[: size // 4, :size]
        assert np.count_nonzero(top) > 50  # the caption, in the top panel's corner
    assert not np.array_equal(both[: size // 4, :size], both[: size // 4, right:])  # two different captions


@pytest.mark.parametrize("dtype, nodata", [(np.uint16, 1000), (np.uint8, 0), (np.int16, -9999)])
def test_integer_dem_nodata_streams_and_tiles_alike(tmp_path, dtype, nodata):
    """stream.py turned a band holding a nodata texel into raw float32 (1000.0) while bands
    without stayed integers, scaled by 1/65535: one image mixed the two; dask.py scaled all.
    An int16 DEM's nodata matched nothing on either path: OpenImageIO reads int16 as x / 32767."""
    tifffile = pytest.importorskip("tifffile")
    pytest.importorskip("dask")
    from normaltools import height_to_normal_map
    from normaltools.dask import convert_tiled
    from normaltools.height import nodata_to_nan, unit_heights
    from normaltools.stream import stream_height_to_normal_map

    rng = np.random.default_rng(3)
    info = np.iinfo(dtype)
    raw = rng.integers(max(info.min, -2000), min(info.max, 3000), (48, 40)).astype(dtype)
    raw[raw == nodata] = nodata + 1
    raw[20:23, 5:9] = nodata  # in one band of 16 rows only
    geo = [
        (33550, "d", 3, (30.0, 30.0, 0.0)),
        (33922, "d", 6, (0.0, 0.0, 0.0, 440720.0, 3751320.0, 0.0)),
        (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32611)),
        (42113, "s", 0, str(nodata)),
    ]
    path = tmp_path / "dem.tif"
    tifffile.imwrite(path, raw, extratags=[(*tag, False) for tag in geo], photometric="minisblack", metadata=None)

    if dtype != np.int16:
        scaled = nodata_to_nan(raw, nodata)
        assert scaled.dtype == np.float32 and np.count_nonzero(np.isnan(scaled)) == 12
        assert np.array_equal(scaled[~np.isnan(scaled)], unit_heights(raw)[raw != nodata])
    options = {"strength": 4.0, "replace_nonfinite": 0.0, "bits": 16, "backend": "numpy"}
    # as the whole-image reader reads the file (signed integers: (x − min) / (max − min), as arrays)
    read = unit_heights(read_image(path)[:, :, 0])
    expected = height_to_normal_map(np.where(raw == nodata, np.float32(0), read), **options)
    stream_height_to_normal_map(path, tmp_path / "streamed.tif", band_rows=16, **options)
    convert_tiled(path, tmp_path / "tiled.tif", tile=(16, 16), **options)
    for name in ("streamed.tif", "tiled.tif"):
        assert np.array_equal(read_image(tmp_path / name)[:, :, :3], expected), name


@pytest.mark.parametrize(
    "metadata, expect",
    [
        ('{"zarr_format": 3, "node_type": "array"}', "not a readable zarr array (its metadata has no 'data_type')"),
        ("{", "not a readable zarr array (Expecting property name"),
    ],
)
def test_a_broken_zarr_store_says_what_is_wrong(tmp_path, monkeypatch, capsys, metadata, expect):
    pytest.importorskip("zarr")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "g.zarr").mkdir()
    (tmp_path / "g.zarr" / "zarr.json").write_text(metadata)
    refused(tmp_path, capsys, ["height2normal", "g.zarr", "out.zarr"], expect=f"g.zarr: {expect}")


@pytest.mark.parametrize(
    "arguments, status, expect",
    [
        (
            ["height2normal", "h.png", "out.ktx2", "--stream"],
            2,
            "out.ktx2: a GPU texture (.dds, .ktx2) is made from the whole image",
        ),
        (
            ["height2normal", "good.zarr", "out.dds"],
            1,
            "good.zarr: is a zarr store, which only the tiled conversion reads",
        ),
        (
            ["normal2height", "n.png", "out.png", "--bits", "float"],
            2,
            "out.png: this format cannot store float heights",
        ),
        (
            ["height2normal", "h.png", "--strenght", "3"],
            2,
            "error: unrecognized arguments: --strenght 3 (did you mean --strength?) (usage: normaltools height2normal --help)",
        ),
        (
            ["height2normal"],
            2,
            "error: the following arguments are required: IN [OUT] (usage: normaltools height2normal",
        ),
    ],
    ids=["stream-to-ktx2", "zarr-to-dds", "float-heights", "misspelt-option", "missing-argument"],
)
def test_messages_say_what_is_wrong_in_one_line(stores, maps, monkeypatch, capsys, arguments, status, expect):
    assert stores == maps  # one folder: the stores and the maps
    monkeypatch.chdir(stores)
    refused(stores, capsys, arguments, expect=expect, status=status)


def test_a_zarr_store_defaults_to_a_zarr_output(stores, monkeypatch, capsys):
    """height2normal STORE picked STORE_normal.png, which the tiled conversion then refused."""
    monkeypatch.chdir(stores)
    assert main(["height2normal", "good.zarr", "-q"]) == 0, capsys.readouterr().err
    assert (stores / "good_normal.zarr" / "zarr.json").is_file()


def test_local_workers_writing_a_texture_print_nothing_on_stderr(maps, monkeypatch, capfd):
    """--scheduler local:1 writing a .dds printed a distributed heartbeat traceback (exit 0)."""
    pytest.importorskip("distributed")
    monkeypatch.chdir(maps)
    with _alarm(120):
        assert main(["height2normal", "h.png", "out.dds", "--scheduler", "local:1", "-q"]) == 0
    assert capfd.readouterr().err == ""
    import dask

    # the command's client is handed to its computations, never made the process's default
    # scheduler (a default left behind sent later dask computations to a closed cluster)
    assert dask.config.get("scheduler", None) != "dask.distributed"


@pytest.mark.parametrize(
    "arguments",
    [
        ["preview", "n.png", "{long}.png", "--light-orbit", "2", "--size", "16"],
        ["cubemap", "{long}.png", "--layout", "faces", "--size", "8"],
        ["height2normal", "h.png", "{long}.dds", "--mips", "--roughness", "0.3"],
    ],
    ids=["preview-frames", "cube-faces", "roughness-beside"],
)
def test_derived_names_past_255_bytes_are_one_line(maps, monkeypatch, capsys, arguments):
    """OUT_0000.png and OUT_posx.png of a 250-byte OUT ended in an internal error (OUT_roughness.dds
    beside a 250-byte OUT is refused the same way, and nothing is written)."""
    monkeypatch.chdir(maps)
    arguments = [a.format(long="a" * 250) for a in arguments]
    refused(maps, capsys, arguments, expect="File name too long".lower()[1:])


def test_noise_on_stderr_is_gone(tmp_path, monkeypatch, capfd):
    """float64 heights of 1e300 printed NumPy's cast warning before their one line; a GDAL_NODATA
    that is no number printed tifffile's 'parsing GDAL_NODATA tag raised ValueError' twice; a
    bake of meshes scaled by 1e-37 missed every ray and suggested distances of 1e-38."""
    tifffile = pytest.importorskip("tifffile")
    import warnings

    monkeypatch.chdir(tmp_path)
    tifffile.imwrite(tmp_path / "big.tif", np.full((16, 16, 3), 1e300, np.float64), photometric="rgb")
    geo = [
        (33550, "d", 3, (30.0, 30.0, 0.0)),
        (33922, "d", 6, (0.0, 0.0, 0.0, 440720.0, 3751320.0, 0.0)),
        (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32611)),
        (42113, "s", 0, "abc"),
    ]
    rows, cols = np.mgrid[0:16, 0:16]
    tifffile.imwrite(
        tmp_path / "dem.tif",
        (np.sin(rows / 3.0) * np.cos(cols / 4.0)).astype(np.float32),
        extratags=[(*tag, False) for tag in geo],
        photometric="minisblack",
        metadata=None,
    )
    (tmp_path / "tiny.obj").write_text("v 0 0 0\nv 1e-37 0 0\nv 0 1e-37 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        refused(tmp_path, capfd, ["height2normal", "big.tif", "out.png"], expect="big.tif: 256 of 256 heights")
        refused(
            tmp_path,
            capfd,
            ["bake", "tiny.obj", "tiny.obj", "out.png", "--size", "8"],
            expect="tiny.obj: the low mesh is 1e-37 across",
        )
        assert main(["height2normal", "dem.tif", "n.tif", "-q"]) == 0
    assert capfd.readouterr().err == ""


def test_a_streamed_colour_image_warns_too(tmp_path, monkeypatch, capsys):
    """The kind is told from the top rows when the image converts by bands (--stream, or sizes
    the whole-image reader does not hold)."""
    from test_kinds import _albedo

    from normaltools.io import write_image

    monkeypatch.chdir(tmp_path)
    write_image(tmp_path / "albedo.png", _albedo())
    assert main(["height2normal", "albedo.png", "a.png", "--stream", "-q"]) == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if line]
    assert len(lines) == 1 and lines[0].startswith("albedo.png: looks like a colour image"), lines
    refused(
        tmp_path,
        capsys,
        ["height2normal", "albedo.png", "b.png", "--stream", "--strict"],
        expect="albedo.png: looks like a colour image, not a grey height map; refused (strict)",
    )
