"""Publication of output files (``normaltools.io.publish``): nothing incomplete is ever published
or reported as written, a file the user named is never replaced without ``--overwrite``, several
outputs of one command are published together or not at all, temporaries never outlive a run.

The full-disk cases write onto a 2 MiB tmpfs mounted for the test (root only: the tests skip,
saying why, where mounting is impossible).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from normaltools import read_image, write_image
from normaltools.cli.main import main
from normaltools.errors import ImageFileError, UsageError
from normaltools.io import publish
from normaltools.io.mesh import read_mesh
from normaltools.io.publish import TEMPORARY_PREFIX, OutputExistsError, Transaction, is_temporary_name

# --- fixtures ---------------------------------------------------------------------------------------


@pytest.fixture(autouse=True)
def quick_cube_error(monkeypatch):
    """``cubemap`` measures the lookup error of what it built, which on NumPy takes seconds; these
    tests are about the files, so the measurement is replaced by a fixed report here
    (tests/test_cubemap.py and tests/test_io_cubemap.py test the real one)."""
    from normaltools import cubemap

    monkeypatch.setattr(
        cubemap,
        "cubemap_error",
        lambda cube, **options: cubemap.CubemapError(max=0.0, p99=0.0, rms=0.0, samples=0, lattice_points=1),
    )


@pytest.fixture
def small_disk(tmp_path):
    """A fresh 2 MiB tmpfs: the full disk of the reproductions."""
    folder = tmp_path / "small"
    folder.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a 2 MiB tmpfs for the full-disk tests needs root")
    mounted = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=2m", "tmpfs", str(folder)], capture_output=True, text=True
    )
    if mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {mounted.stderr.strip()}")
    yield folder
    subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture(scope="module")
def heights(tmp_path_factory):
    """Noise height maps: their normal maps do not compress, so the big ones overflow 2 MiB."""
    folder = tmp_path_factory.mktemp("heights")
    rng = np.random.default_rng(7)
    paths = {}
    for name, shape, dtype in (
        ("big16", (1024, 1024), np.uint16),
        ("small16", (32, 32), np.uint16),
        ("big8", (1536, 1536), np.uint8),
        ("small8", (32, 32), np.uint8),
    ):
        top = np.iinfo(dtype).max
        paths[name] = write_image(folder / f"{name}.png", rng.integers(0, top, shape, endpoint=True).astype(dtype))
    # A noise normal map (8-bit rgb, outside any small disk) for the normal-map commands.
    noise = rng.normal(size=(1024, 1024, 3))
    noise[..., 2] = np.abs(noise[..., 2]) + 0.5
    noise /= np.linalg.norm(noise, axis=-1, keepdims=True)
    paths["normals"] = write_image(folder / "normals.png", np.rint((noise * 0.5 + 0.5) * 255).astype(np.uint8))
    paths["small_normals"] = write_image(
        folder / "small_normals.png", np.rint((noise[:16, :16] * 0.5 + 0.5) * 255).astype(np.uint8)
    )
    # A low and a high torus for the texture-set bake (outside any small disk).
    from normaltools.io.mesh import write_mesh
    from normaltools.torus import tessellate_torus

    paths["low"] = write_mesh(folder / "low.glb", tessellate_torus(1.0, 0.25, segments=(16, 8)))
    paths["high"] = write_mesh(folder / "high.glb", tessellate_torus(1.0, 0.25, segments=(64, 32)))
    return paths


CLI = "import sys; from normaltools.cli.main import main; sys.exit(main(sys.argv[1:]))"
#: Children run from outside the checkout, so that ``-c`` imports the installed package (the
#: source folder, first on the path in the checkout, has no ``cli``).
CHILD_FOLDER = tempfile.gettempdir()


def _run(capfd, argv, *, isolated=False):
    """Exit status, stdout and stderr (file-descriptor level, so C libraries' chatter counts).

    ``isolated`` runs the command in a child process: for JPEG, whose libjpeg error handler
    once ended the process, which would have ended the test run instead of failing one test.
    """
    if isolated:
        capfd.readouterr()
        result = subprocess.run(
            [sys.executable, "-c", CLI, *argv], capture_output=True, text=True, timeout=300, cwd=CHILD_FOLDER
        )
        return result.returncode, result.stdout, result.stderr
    status = main(argv)
    out, err = capfd.readouterr()
    return status, out, err


def _listing(folder):
    return sorted(p.name for p in Path(folder).iterdir())


def _contents(folder):
    """Every file under ``folder`` by its relative path (a zarr store is a folder)."""
    folder = Path(folder)
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


# --- class 1: a write that did not complete is never published nor reported as done -----------------


def _image_case(extension, bits, big, small):
    def command(heights, folder, size):
        return [
            "height2normal",
            str(heights[big if size == "big" else small]),
            str(folder / f"x{extension}"),
            "--bits",
            bits,
            "--backend",
            "numpy",
        ]

    return command


def _cube_case(name, *extra):
    def command(heights, folder, size):
        return ["cubemap", str(folder / name), "--size", "512" if size == "big" else "8", *extra, "--backend", "numpy"]

    return command


def _texture_case(extension, *extra):
    def command(heights, folder, size):
        return [
            "height2normal",
            str(heights["big16" if size == "big" else "small16"]),
            str(folder / f"x{extension}"),
            *extra,
            "--backend",
            "numpy",
        ]

    return command


def _normal_map_case(command, extension, *extra):
    """A command of this session that reads a normal map: big input → big output, or small."""

    def run(heights, folder, size):
        source = str(heights["normals" if size == "big" else "small_normals"])
        return [command, source, *([source] if command == "blend" else []), str(folder / f"o{extension}"), *extra]

    return run


def _render_case(extension):
    def run(heights, folder, size):
        side = "1024" if size == "big" else "16"
        return ["render", "wall", str(folder / f"r{extension}"), "--size", side, side, "-q"]

    return run


def _preview_case(*extra, big="768"):
    """preview of the noise normal map: one picture, or frames of a light orbit (issue 22: onto a
    2 MiB tmpfs it hung)."""

    def run(heights, folder, size):
        source = str(heights["normals" if size == "big" else "small_normals"])
        return ["preview", source, str(folder / "p.png"), "--size", big if size == "big" else "16", *extra, "-q"]

    return run


def _bake_case(heights, folder, size):
    """bake's texture set (float position and height maps among them) and its glTF: 8² fits, 1024² not."""
    side = "1024" if size == "big" else "8"
    out = str(folder / "b.png")
    maps = ["--maps", "normal,ao,position,height,id", "--ao-rays", "4", "--gltf", str(folder / "b.glb")]
    return ["bake", str(heights["low"]), str(heights["high"]), out, "--size", side, *maps, "-q"]


def _mesh_case(name):
    def command(heights, folder, size):
        segments = ["400", "200"] if size == "big" else ["8", "8"]
        return ["torus", str(folder / name), "--segments", *segments, "--backend", "numpy"]

    return command


FULL_DISK_CASES = {
    "png": _image_case(".png", "16", "big16", "small16"),
    "jpeg": _image_case(".jpg", "8", "big8", "small8"),
    "tiff": _image_case(".tif", "16", "big16", "small16"),
    "exr": _image_case(".exr", "half", "big16", "small16"),
    "dds": _cube_case("c.dds"),
    "ktx": _cube_case("c.ktx", "--storage", "unorm16"),
    "faces": _cube_case("c.png", "--layout", "faces", "--storage", "unorm16"),
    "png streamed": _texture_case(".png", "--stream", "--bits", "16"),
    "zarr by tiles": _texture_case(".zarr", "--bits", "16"),
    "tiff by tiles": _texture_case(".tif", "--scheduler", "local:1", "--bits", "16"),
    "tiff streamed": _texture_case(".tif", "--stream", "--bits", "16"),
    "dds texture": _texture_case(".dds", "--format", "rgba16f", "--mips"),
    "ktx2 texture": _texture_case(".ktx2", "--format", "rgba8", "--mips"),
    "ktx2 cube": _cube_case("c.ktx2", "--layout", "ktx2", "--storage", "half"),
    "convert dds": _normal_map_case("convert", ".dds", "--format", "rgba16f", "-q"),
    "blend exr": _normal_map_case("blend", ".exr"),
    "normal2height exr": _normal_map_case("normal2height", ".exr"),
    "curvature exr": _normal_map_case("curvature", ".exr"),
    "render exr": _render_case(".exr"),
    "preview": _preview_case(),
    "preview frames": _preview_case("--light-orbit", "8", big="320"),
    "preview apng": _preview_case("--light-orbit", "8", "--apng", big="320"),
    "glb": _mesh_case("t.glb"),
    "gltf": _mesh_case("t.gltf"),
    "obj": _mesh_case("t.obj"),
    "ply": _mesh_case("t.ply"),
    "bake texture set": _bake_case,
}


def _without_lossy_warning(err):
    """stderr less the warning a JPEG normal map gets (normaltools.kinds), which is no error."""
    return "".join(line for line in err.splitlines(keepends=True) if "JPEG is lossy" not in line)


@pytest.mark.stability
@pytest.mark.parametrize("case", list(FULL_DISK_CASES))
def test_a_full_disk_publishes_nothing_and_keeps_the_old_file(case, small_disk, heights, capfd):
    command = FULL_DISK_CASES[case]
    isolated = case == "jpeg"
    # A good file (six for the faces) where the output goes, then the same output too big to fit.
    status, _, err = _run(capfd, command(heights, small_disk, "small"))
    assert status == 0, err
    good = _contents(small_disk)
    assert good and not any(is_temporary_name(name) for name in good)

    status, out, err = _run(capfd, command(heights, small_disk, "big") + ["--overwrite"], isolated=isolated)
    assert status == 1
    err = _without_lossy_warning(err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "No space left on device" in lines[0], err
    assert TEMPORARY_PREFIX not in lines[0] and "/proc/self/fd" not in lines[0]
    assert "wrote" not in out and "→" not in out
    assert _contents(small_disk) == good  # the old file intact, no temporary left

    for entry in small_disk.iterdir():
        shutil.rmtree(entry) if entry.is_dir() else entry.unlink()
    status, out, err = _run(capfd, command(heights, small_disk, "big"), isolated=isolated)
    err = _without_lossy_warning(err)
    assert status == 1 and len(err.strip().splitlines()) == 1, err
    assert "wrote" not in out and _listing(small_disk) == []


def test_faces_on_a_full_disk_name_the_face_not_the_temporary(small_disk, capfd):
    status, out, err = _run(
        capfd,
        [
            "cubemap",
            str(small_disk / "c.png"),
            "--size",
            "512",
            "--layout",
            "faces",
            "--storage",
            "unorm16",
            "--backend",
            "numpy",
        ],
    )
    assert status == 1 and "wrote" not in out
    assert str(small_disk / "c_") in err and TEMPORARY_PREFIX not in err and "/proc/self" not in err
    assert _listing(small_disk) == []


@pytest.mark.stability
def test_a_batch_on_a_full_disk_counts_only_complete_files(small_disk, heights, tmp_path, capfd):
    batch = tmp_path / "batch"
    batch.mkdir()
    (batch / "a.png").write_bytes(heights["small16"].read_bytes())
    (batch / "b.png").write_bytes(heights["big16"].read_bytes())
    status, out, err = _run(
        capfd, ["height2normal", str(batch), "--out-dir", str(small_disk), "--bits", "16", "--backend", "numpy"]
    )
    assert status == 1
    assert "converted 1 of 2 files (1 failed)" in err and "converted 2 of 2" not in out + err
    assert "b.png" in err or "b_normal.png" in err
    assert _listing(small_disk) == ["a_normal.png"]
    assert read_image(small_disk / "a_normal.png").shape == (32, 32, 3)


def test_torus_with_bump_out_on_a_full_disk_writes_neither(small_disk, heights, capfd):
    out = small_disk / "t.ply"
    command = [
        "torus",
        str(out),
        "--segments",
        "200",
        "100",
        "--backend",
        "numpy",
        "--height",
        str(heights["small8"]),
        "--displace",
        "0.01",
    ]
    status, _, err = _run(capfd, command)  # OUT alone fits ...
    assert status == 0, err
    out.unlink()
    status, stdout, err = _run(capfd, command + ["--bump-out", str(small_disk / "b.glb")])  # ... not with BUMP
    assert status == 1 and len(err.strip().splitlines()) == 1 and "wrote" not in stdout, err
    assert _listing(small_disk) == []


def test_jpeg_on_a_full_disk_raises_instead_of_ending_python(small_disk):
    """libjpeg's default error handler calls exit(): the library must not run it in-process."""
    script = textwrap.dedent(f"""
        import numpy as np, normaltools as nt
        pixels = np.random.default_rng(1).integers(0, 256, (1536, 1536, 3), dtype=np.uint8)
        try:
            nt.write_image({str(small_disk / "lib.jpg")!r}, pixels)
        except nt.ImageFileError as error:
            print("raised:", error)
        finally:
            print("finally ran")
    """)
    result = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120, cwd=CHILD_FOLDER
    )
    assert result.returncode == 0, result.stderr
    assert "raised:" in result.stdout and "finally ran" in result.stdout
    assert _listing(small_disk) == []


# --- class 2: an OUT the user named is never replaced without --overwrite ------------------------------


def _appear_while_computing(monkeypatch, module, name, target):
    """Make ``module.name`` create ``target`` ("precious") before doing its work: the race of a
    file appearing between planning and publication."""
    original = getattr(module, name)

    def racing(*args, **kwargs):
        Path(target).write_bytes(b"precious")
        return original(*args, **kwargs)

    monkeypatch.setattr(module, name, racing)


def _race_height2normal(tmp_path, monkeypatch, heights):
    from normaltools import height

    target = tmp_path / "o.png"
    _appear_while_computing(monkeypatch, height, "height_to_normal_map", target)  # what height_files calls
    return ["height2normal", str(heights["small16"]), str(target), "--backend", "numpy"], [target]


def _race_cubemap(tmp_path, monkeypatch, heights):
    from normaltools import cubemap

    target = tmp_path / "c.ktx"
    _appear_while_computing(monkeypatch, cubemap, "normalization_cubemap", target)
    return ["cubemap", str(target), "--size", "8", "--backend", "numpy"], [target]


def _race_cubemap_faces(tmp_path, monkeypatch, heights):
    from normaltools import cubemap

    target = tmp_path / "c_negz.png"
    _appear_while_computing(monkeypatch, cubemap, "normalization_cubemap", target)
    return ["cubemap", str(tmp_path / "c.png"), "--size", "8", "--layout", "faces", "--backend", "numpy"], [target]


def _race_torus(tmp_path, monkeypatch, heights):
    from normaltools import torus

    target = tmp_path / "t.glb"
    _appear_while_computing(monkeypatch, torus, "tessellate_torus", target)
    return ["torus", str(target), "--segments", "8", "8", "--backend", "numpy"], [target]


def _race_torus_bump(tmp_path, monkeypatch, heights):
    from normaltools import torus

    target = tmp_path / "b.glb"
    _appear_while_computing(monkeypatch, torus, "tessellate_torus", target)
    return [
        "torus",
        str(tmp_path / "t.glb"),
        "--segments",
        "8",
        "8",
        "--backend",
        "numpy",
        "--height",
        str(heights["small8"]),
        "--displace",
        "0.01",
        "--bump-out",
        str(target),
    ], [target]


def _existing(argv_tail):
    def setup(tmp_path, monkeypatch, heights):
        target = tmp_path / argv_tail[1]
        target.write_bytes(b"precious")
        return [argv_tail[0], str(target), *argv_tail[2:]], [target]

    return setup


def _existing_map(tmp_path, monkeypatch, heights):
    """One of bake's further maps (OUT_ao.png) exists: nothing of the texture set is written."""
    target = tmp_path / "b_ao.png"
    target.write_bytes(b"precious")
    argv = ["bake", str(heights["low"]), str(heights["high"]), str(tmp_path / "b.png"), "--size", "8"]
    return [*argv, "--maps", "normal,ao,height", "--gltf", str(tmp_path / "b.glb")], [target]


def _existing_face(tmp_path, monkeypatch, heights):
    target = tmp_path / "c_posy.png"
    target.write_bytes(b"precious")
    return ["cubemap", str(tmp_path / "c.png"), "--size", "8", "--layout", "faces"], [target]


def _appears_when_staged(command):
    """The named OUT appears once the command has computed its output and staged it (the
    latest moment before publication): for the commands whose compute function differs."""

    def setup(tmp_path, monkeypatch, heights):
        from normaltools.io import publish

        (tmp_path / "in").mkdir()
        normal_map = tmp_path / "in" / "n.png"
        assert main(["height2normal", str(heights["small16"]), str(normal_map), "-q"]) == 0
        argv = [part.format(normals=normal_map, heights=heights["small16"], out=tmp_path / "out") for part in command]
        target = Path(next(part for part in argv if part.startswith(str(tmp_path / "out"))))
        original = publish.Transaction.stage

        def stage(self, path, **options):
            staged = original(self, path, **options)
            if Path(path) == target:
                target.write_bytes(b"precious")
            return staged

        monkeypatch.setattr(publish.Transaction, "stage", stage)
        return argv, [target]

    return setup


NAMED_OUTPUT_CASES = {
    # the file appears while the output is being computed (publication must check, not planning)
    "height2normal-race": (_race_height2normal, 1),
    "cubemap-race": (_race_cubemap, 1),
    "cubemap-faces-race": (_race_cubemap_faces, 1),
    "torus-race": (_race_torus, 1),
    "torus-bump-race": (_race_torus_bump, 1),
    "height2normal-stream-race": (_appears_when_staged(["height2normal", "{heights}", "{out}.png", "--stream"]), 1),
    "convert-race": (_appears_when_staged(["convert", "{normals}", "{out}.dds", "-q"]), 1),
    "blend-race": (_appears_when_staged(["blend", "{normals}", "{normals}", "{out}.png"]), 1),
    "normal2height-race": (_appears_when_staged(["normal2height", "{normals}", "{out}.exr"]), 1),
    "curvature-race": (_appears_when_staged(["curvature", "{normals}", "{out}.png"]), 1),
    "inspect-fix-race": (_appears_when_staged(["inspect", "{normals}", "--fix", "{out}.png"]), 1),
    "render-race": (_appears_when_staged(["render", "wall", "{out}.png", "--size", "16", "12"]), 1),
    "preview-race": (_appears_when_staged(["preview", "{normals}", "{out}.png", "--size", "16"]), 1),
    # the file exists before the command starts (cubemap and torus had no --overwrite)
    "cubemap-existing": (_existing(["cubemap", "precious.png", "--size", "8"]), 2),
    "cubemap-existing-face": (_existing_face, 2),
    "torus-existing": (_existing(["torus", "precious.obj", "--segments", "8", "8"]), 2),
    "bake-existing-map": (_existing_map, 2),
}


@pytest.mark.parametrize("case", list(NAMED_OUTPUT_CASES))
def test_a_named_output_is_not_replaced_without_overwrite(case, tmp_path, monkeypatch, heights, capfd):
    setup, expected_status = NAMED_OUTPUT_CASES[case]
    argv, kept = setup(tmp_path, monkeypatch, heights)
    status, out, err = _run(capfd, argv)
    assert status == expected_status, err
    assert len(err.strip().splitlines()) == 1 and "--overwrite" in err, err
    assert "wrote" not in out
    for path in kept:
        assert path.read_bytes() == b"precious"
    # Nothing else of the command was published (the other faces, OUT beside BUMP), no temporary.
    assert sorted(
        p.name for p in tmp_path.iterdir() if p.suffix in (".png", ".ktx", ".glb", ".obj", ".exr", ".dds")
    ) == sorted(p.name for p in kept)
    assert not any(is_temporary_name(p) for p in os.listdir(tmp_path))


@pytest.mark.parametrize("argv_tail", [["cubemap", "c.png", "--size", "8"], ["torus", "t.obj", "--segments", "8", "8"]])
def test_overwrite_replaces_a_named_output(argv_tail, tmp_path, capfd):
    target = tmp_path / argv_tail[1]
    target.write_bytes(b"precious")
    argv = [argv_tail[0], str(target), *argv_tail[2:], "--overwrite"]
    status, _, err = _run(capfd, argv)
    assert status == 0, err
    assert target.read_bytes() != b"precious"
    assert (read_image(target) if target.suffix == ".png" else read_mesh(target).mesh.positions).size


def test_default_output_names_are_replaced(tmp_path, heights, capfd):
    source = tmp_path / "h.png"
    source.write_bytes(heights["small16"].read_bytes())
    (tmp_path / "h_normal.png").write_bytes(b"stale")
    status, _, err = _run(capfd, ["height2normal", str(source), "--backend", "numpy"])
    assert status == 0, err
    assert read_image(tmp_path / "h_normal.png").shape == (32, 32, 3)


@pytest.mark.stability
def test_two_concurrent_runs_to_one_output_one_fails(tmp_path, heights):
    target = tmp_path / "o.png"
    command = [
        sys.executable,
        "-c",
        CLI,
        "height2normal",
        str(heights["big16"]),
        str(target),
        "--bits",
        "16",
        "--backend",
        "numpy",
    ]
    runs = [
        subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=CHILD_FOLDER)
        for _ in range(2)
    ]
    results = [run.communicate(timeout=300) + (run.returncode,) for run in runs]
    statuses = sorted(status for _, _, status in results)
    assert statuses[0] == 0 and statuses[1] != 0, results
    assert read_image(target).shape == (1024, 1024, 3)
    assert _listing(tmp_path) == ["o.png"]


def test_two_transactions_to_one_name_the_second_fails(tmp_path):
    target = tmp_path / "o.bin"
    first, second = Transaction(), Transaction()
    first.stage(target, overwrite=False).write(b"first")
    second.stage(target, overwrite=False).write(b"second")
    first.commit()
    with pytest.raises(OutputExistsError, match="o.bin: a file of this name appeared"):
        second.commit()
    assert target.read_bytes() == b"first" and _listing(tmp_path) == ["o.bin"]


# --- class 3: several outputs are published together or not at all ------------------------------------


@pytest.mark.stability
@pytest.mark.parametrize("first_exists", [False, True], ids=["new-first", "replaced-first"])
def test_a_failed_publication_rolls_back_the_outputs_already_published(tmp_path, first_exists):
    first, second = tmp_path / "a.bin", tmp_path / "b.bin"
    if first_exists:
        first.write_bytes(b"old a")
    second.write_bytes(b"old b")
    transaction = Transaction()
    transaction.stage(first, overwrite=True).write(b"new a")  # published first ...
    transaction.stage(second, overwrite=False).write(b"new b")  # ... then this one is refused
    with pytest.raises(OutputExistsError, match="b.bin"):
        transaction.commit()
    assert second.read_bytes() == b"old b"
    if first_exists:
        assert first.read_bytes() == b"old a"
        assert _listing(tmp_path) == ["a.bin", "b.bin"]
    else:
        assert _listing(tmp_path) == ["b.bin"]


def test_a_failed_verification_publishes_none(tmp_path):
    transaction = Transaction()
    transaction.stage(tmp_path / "a.bin").write(b"complete")
    staged = transaction.stage(tmp_path / "b.bin")
    staged.write(b"x")
    staged.produced += 1  # claims a byte the disk never got
    with pytest.raises(ImageFileError, match=r"b\.bin: writing failed \(only 1 of 2 bytes"):
        transaction.commit()
    assert _listing(tmp_path) == []


# --- class 4: temporaries ------------------------------------------------------------------------------


LONG_NAME_WRITES = {
    "png": lambda folder, name: write_image(folder / (name + ".png"), np.zeros((4, 4, 3), np.uint8)),
    "jpeg": lambda folder, name: write_image(folder / (name + ".jpg"), np.zeros((4, 4, 3), np.uint8)),
    "ktx": lambda folder, name: main(["cubemap", str(folder / (name + ".ktx")), "--size", "4", "--backend", "numpy"]),
    "faces": lambda folder, name: main(
        ["cubemap", str(folder / (name[:-5] + ".png")), "--size", "4", "--layout", "faces", "--backend", "numpy"]
    ),
    "glb": lambda folder, name: main(
        ["torus", str(folder / (name + ".glb")), "--segments", "4", "4", "--backend", "numpy"]
    ),
}


@pytest.mark.parametrize("named_temporaries", [False, True], ids=["o_tmpfile", "named"])
@pytest.mark.parametrize("case", list(LONG_NAME_WRITES))
def test_a_valid_255_byte_name_is_writable(case, named_temporaries, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(publish, "USE_O_TMPFILE", not named_temporaries)
    name = "n" * 251  # + a 4-byte extension = 255 bytes, the longest name ext4 and tmpfs take
    result = LONG_NAME_WRITES[case](tmp_path, name)
    assert result in (0, tmp_path / (name + ".png"), tmp_path / (name + ".jpg")), capsys.readouterr().err
    written = _listing(tmp_path)
    assert len(written) == (6 if case == "faces" else 1)
    assert all(len(n.encode()) == 255 for n in written)


def test_named_temporaries_are_short_hidden_and_recognised(tmp_path, monkeypatch):
    monkeypatch.setattr(publish, "USE_O_TMPFILE", False)
    transaction = Transaction()
    transaction.stage(tmp_path / ("x" * 200 + ".png"))
    (temporary,) = _listing(tmp_path)
    assert temporary.startswith(".") and len(temporary) <= 16 and is_temporary_name(temporary)
    assert not is_temporary_name("x.png") and not is_temporary_name(".hidden.png")
    transaction.abort()
    assert _listing(tmp_path) == []


def test_anonymous_temporaries_have_no_name_until_published(tmp_path):
    if not hasattr(os, "O_TMPFILE"):
        pytest.skip("O_TMPFILE is Linux only")
    transaction = Transaction()
    transaction.stage(tmp_path / "a.bin").write(b"data")
    assert _listing(tmp_path) == []
    transaction.commit()
    assert _listing(tmp_path) == ["a.bin"]


# A child that stages an image through the CLI and stops just before publication, so that the
# parent can signal it while the temporary exists.
SIGNAL_CHILD = textwrap.dedent("""
    import sys, time
    from normaltools.io import publish
    publish.USE_O_TMPFILE = sys.argv[1] == "anonymous"
    commit = publish.Transaction.commit

    def slow_commit(self):
        print("staged", flush=True)
        time.sleep(60)
        commit(self)

    publish.Transaction.commit = slow_commit
    from normaltools.cli.main import main
    sys.exit(main(sys.argv[2:]))
""")


def _signal_mid_write(tmp_path, heights, mode, signum, *, child_code=SIGNAL_CHILD, name="o.png"):
    """Run ``height2normal`` into ``out/NAME`` in a child (``child_code``: stopped once staged,
    with the temporaries named or anonymous as ``mode`` says), signal it, return (status, stderr,
    target)."""
    target = tmp_path / "out" / name
    target.parent.mkdir()
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            child_code,
            mode,
            "height2normal",
            str(heights["small16"]),
            str(target),
            "--backend",
            "numpy",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=CHILD_FOLDER,
    )
    try:
        assert child.stdout.readline() == "staged\n"
        if mode == "named":
            assert any(is_temporary_name(n) for n in os.listdir(target.parent))  # the temporary exists
        child.send_signal(signum)
        _, err = child.communicate(timeout=60)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
    return child.returncode, err, target


@pytest.mark.stability
@pytest.mark.parametrize("mode", ["named", "anonymous"])
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_during_a_write_removes_the_temporary(signum, mode, tmp_path, heights):
    status, err, target = _signal_mid_write(tmp_path, heights, mode, signum)
    assert status == (143 if signum == signal.SIGTERM else 130), err
    assert ("terminated" if signum == signal.SIGTERM else "interrupted") in err
    assert _listing(target.parent) == []


@pytest.mark.stability
def test_sigkill_during_a_write_leaves_nothing_with_anonymous_temporaries(tmp_path, heights):
    if not hasattr(os, "O_TMPFILE"):
        pytest.skip("O_TMPFILE is Linux only")
    status, _, target = _signal_mid_write(tmp_path, heights, "anonymous", signal.SIGKILL)
    assert status == -signal.SIGKILL
    assert _listing(target.parent) == []


def test_folder_scans_skip_hidden_files_and_temporaries(tmp_path, heights, capfd):
    """What SIGKILL leaves where O_TMPFILE is unavailable, and the old temporaries' names."""
    folder = tmp_path / "k"
    folder.mkdir()
    data = heights["small16"].read_bytes()
    for name in (
        "good.png",
        ".big_n.png.thkkqmav.tmp.png",
        ".hidden.png",
        TEMPORARY_PREFIX + "1a2b3c4d",
        TEMPORARY_PREFIX + "5e6f7a8b.png",
    ):
        (folder / name).write_bytes(data[: len(data) // 2] if name != "good.png" else data)
    out = tmp_path / "k2"
    out.mkdir()
    status, stdout, err = _run(capfd, ["height2normal", str(folder), "--out-dir", str(out), "--backend", "numpy"])
    assert status == 0, err
    assert "converted 1 of 1 files" in stdout
    assert _listing(out) == ["good_normal.png"]


def test_atomic_output_publishes_what_a_library_wrote_by_name(tmp_path):
    from normaltools.io import atomic_output

    target = tmp_path / "a.txt"
    with atomic_output(target) as temporary:
        Path(temporary).write_text("complete")
    assert target.read_text() == "complete"
    with pytest.raises(RuntimeError), atomic_output(target) as temporary:
        Path(temporary).write_text("partial")
        raise RuntimeError("the writer failed")
    assert target.read_text() == "complete" and _listing(tmp_path) == ["a.txt"]
    with pytest.raises(UsageError, match="exists; add --overwrite"):
        with atomic_output(target, overwrite=False):
            pass


# A child that writes a zarr store through the CLI and stops with the store's chunks in its hidden
# folder, just before publication.
ZARR_SIGNAL_CHILD = textwrap.dedent("""
    import sys, time
    from normaltools.io import publish
    fsync_tree = publish._fsync_tree

    def slow_fsync_tree(folder):
        print("staged", flush=True)
        time.sleep(60)
        fsync_tree(folder)

    publish._fsync_tree = slow_fsync_tree
    from normaltools.cli.main import main
    sys.exit(main(sys.argv[2:]))  # argv[1], the temporaries' mode: a store is a hidden folder either way
""")


@pytest.mark.stability
def test_a_signal_during_a_zarr_write_removes_its_hidden_folder(tmp_path, heights):
    # "named": the hidden folder of chunks is there when the signal comes
    status, err, target = _signal_mid_write(
        tmp_path, heights, "named", signal.SIGTERM, child_code=ZARR_SIGNAL_CHILD, name="o.zarr"
    )
    assert status == 143 and "terminated" in err, err
    assert _listing(target.parent) == []


# --- the system calls of a publication ----------------------------------------------------------------


def _observe_publication(monkeypatch):
    """Record, in order, every name a publication gives (link, rename, replace, renameat2: the
    destination's base name) and every fsync (of a folder or not, and its inode)."""
    import stat

    events = []
    real = {name: getattr(os, name) for name in ("fsync", "link", "rename", "replace")}

    def fsync(fd):
        info = os.fstat(fd)
        events.append(("fsync", stat.S_ISDIR(info.st_mode), info.st_ino))
        return real["fsync"](fd)

    def naming(name):
        def call(source, destination, *args, **kwargs):
            result = real[name](source, destination, *args, **kwargs)
            events.append(("name", os.path.basename(os.fsdecode(destination))))
            return result

        return call

    monkeypatch.setattr(os, "fsync", fsync)
    for name in ("link", "rename", "replace"):
        monkeypatch.setattr(os, name, naming(name))
    renameat2 = publish._renameat2

    def observed_renameat2(source, target, folder_fd, *args, **kwargs):
        done = renameat2(source, target, folder_fd, *args, **kwargs)
        if done:
            events.append(("name", os.path.basename(os.fsdecode(target))))
        return done

    monkeypatch.setattr(publish, "_renameat2", observed_renameat2)
    return events


def _folder_synced_after_naming(events, target: Path) -> bool:
    named = [i for i, event in enumerate(events) if event == ("name", target.name)]
    assert named, f"{target.name} was never given its name: {events}"
    folder = os.stat(target.parent).st_ino
    return ("fsync", True, folder) in events[named[-1] + 1 :]


@pytest.mark.parametrize("overwrite", [False, True], ids=["new name (link)", "over a file (replace)"])
def test_the_folder_is_fsynced_after_the_file_takes_its_name(tmp_path, monkeypatch, overwrite):
    target = tmp_path / "out.png"
    if overwrite:
        target.write_bytes(b"old")
    events = _observe_publication(monkeypatch)
    write_image(target, np.zeros((4, 5, 3), np.uint8), overwrite=overwrite)
    assert any(event[0] == "fsync" and not event[1] for event in events), "the file itself was not fsynced"
    assert _folder_synced_after_naming(events, target)
    assert read_image(target).shape == (4, 5, 3)


def test_a_transaction_fsyncs_each_folder_after_the_last_name(tmp_path, monkeypatch):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    targets = [tmp_path / "a" / "one.png", tmp_path / "a" / "two.png", tmp_path / "b" / "three.png"]
    events = _observe_publication(monkeypatch)
    with publish.publication() as transaction:
        for target in targets:
            write_image(target, np.zeros((2, 2), np.uint8), overwrite=False, transaction=transaction)
    last_name = max(i for i, event in enumerate(events) if event[0] == "name")
    for folder in (tmp_path / "a", tmp_path / "b"):
        assert ("fsync", True, os.stat(folder).st_ino) in events[last_name + 1 :], folder
    for target in targets:
        assert _folder_synced_after_naming(events, target)


@pytest.mark.parametrize("overwrite", [False, True])
def test_a_staged_folder_is_fsynced_inside_and_its_parent_after_its_name(tmp_path, monkeypatch, overwrite):
    target = tmp_path / "store.zarr"
    if overwrite:
        target.mkdir()
        (target / "old").write_bytes(b"old")
    events = _observe_publication(monkeypatch)
    with publish.staged_folder(target, overwrite=overwrite) as staged:
        (staged / "chunk").write_bytes(b"data")
    assert (target / "chunk").read_bytes() == b"data" and not (target / "old").exists()
    named = max(i for i, event in enumerate(events) if event == ("name", target.name))
    fsynced_before = [event for event in events[:named] if event[0] == "fsync"]
    assert any(not is_folder for _, is_folder, _ in fsynced_before)  # the chunk, before the rename
    assert any(is_folder for _, is_folder, _ in fsynced_before)  # the store's own folder
    assert _folder_synced_after_naming(events, target)


def _staged_folder_then_wait(target, ready):
    """A child that opens a staged folder beside ``target``, says so, and waits to be killed."""
    with publish.staged_folder(target) as staged:
        (staged / "chunk").write_bytes(b"half")
        ready.set()
        time.sleep(600)


def _start_holder(target):
    import multiprocessing

    context = multiprocessing.get_context("fork")
    ready = context.Event()
    child = context.Process(target=_staged_folder_then_wait, args=(target, ready))
    child.start()
    assert ready.wait(60), "the child did not open its staged folder"
    return child


def _hidden(folder):
    return sorted(path.name for path in folder.iterdir() if publish.is_temporary_name(path.name))


def test_a_folder_left_by_a_killed_writer_is_removed_by_the_next_one(tmp_path):
    """SIGKILL cannot be caught: the staged folder stays, unheld; the next staged_folder in that
    folder removes it (once older than ORPHAN_AGE), while a live writer's folder is kept."""
    killed = _start_holder(tmp_path / "a.zarr")
    os.kill(killed.pid, signal.SIGKILL)
    killed.join(30)
    [orphan] = _hidden(tmp_path)
    alive = _start_holder(tmp_path / "b.zarr")
    try:
        [live] = [name for name in _hidden(tmp_path) if name != orphan]
        past = time.time() - publish.ORPHAN_AGE - 5
        for name in (orphan, live):
            os.utime(tmp_path / name, (past, past))
        with publish.staged_folder(tmp_path / "c.zarr") as staged:
            (staged / "chunk").write_bytes(b"whole")
            assert set(_hidden(tmp_path)) == {live, staged.name}  # the killed writer's is gone
        assert (tmp_path / live / "chunk").read_bytes() == b"half"
        assert (tmp_path / "c.zarr" / "chunk").read_bytes() == b"whole"
    finally:
        alive.kill()
        alive.join(30)


def test_a_young_unheld_folder_is_kept(tmp_path):
    """Between a writer's mkdir and its lock the folder is unheld: one younger than ORPHAN_AGE stays."""
    (tmp_path / (publish.TEMPORARY_PREFIX + "0badc0de")).mkdir()
    folder_fd = os.open(tmp_path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        assert publish.remove_orphaned_folders(folder_fd) == []
        assert publish.remove_orphaned_folders(folder_fd, age=0) == [publish.TEMPORARY_PREFIX + "0badc0de"]
    finally:
        os.close(folder_fd)
    assert _hidden(tmp_path) == []
