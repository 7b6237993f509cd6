"""The command line: through ``main([...])``, and once through the installed script."""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from normaltools import decode_normals, height_to_normal_map, read_image, write_image
from normaltools.cli.main import main

from comparison import assert_equal


@pytest.fixture
def height_png(tmp_path, rng):
    rows, cols = np.mgrid[0:40, 0:56]
    bump = np.exp(-((rows - 20) ** 2 + (cols - 28) ** 2) / 60.0)
    return write_image(tmp_path / "bump.png", np.rint(bump * 65535).astype(np.uint16))


def _digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_converts_with_default_name_and_options(height_png, capsys):
    before = _digest(height_png)
    assert main(["height2normal", str(height_png)]) == 0
    out = height_png.with_name("bump_normal.png")
    written = read_image(out)
    assert written.dtype == np.uint8 and written.shape == (40, 56, 3)
    assert_equal(written, height_to_normal_map(read_image(height_png)))
    assert _digest(height_png) == before  # the input is untouched
    assert "bump_normal.png" in capsys.readouterr().out


@pytest.mark.parametrize("arguments,name,dtype,channels", [
    (["--bits", "16"], "bump_normal.png", np.uint16, 3),
    (["--bits", "half"], "bump_normal.exr", np.float16, 3),
    (["--bits", "float", "--y", "directx"], "bump_normal.exr", np.float32, 3),
    (["--encoding", "oct", "--bits", "16"], "bump_normal.png", np.uint16, 3),
])
def test_storage_choices(height_png, arguments, name, dtype, channels):
    assert main(["height2normal", str(height_png), *arguments, "-q"]) == 0
    written = read_image(height_png.with_name(name))
    assert written.dtype == dtype and written.shape[2] == channels


def test_every_option_reaches_the_library(height_png, tmp_path):
    out = tmp_path / "n.tif"
    arguments = ["--strength", "3.5", "--filter", "scharr", "--border", "mirror", "--y", "directx",
                 "--invert-height", "--backend", "numpy", "--encoding", "xy"]
    assert main(["height2normal", str(height_png), str(out), *arguments]) == 0
    written = read_image(out)
    expected = height_to_normal_map(read_image(height_png), strength=3.5, filter="scharr", border="mirror",
                                    y="directx", invert_height=True, encoding="xy", backend="numpy")
    assert_equal(written[:, :, :2], expected)
    assert (written[:, :, 2] == 0).all()  # two-channel encodings: B = 0
    decoded = decode_normals(written[:, :, :2], encoding="xy")
    assert decoded.dtype == np.float32


def test_batch_reports_failures_and_converts_the_rest(tmp_path, height_png, capsys):
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    missing = tmp_path / "missing.png"
    status = main(["height2normal", str(height_png), str(broken), str(missing), "--out-dir", str(out_dir)])
    assert status == 1
    err = capsys.readouterr().err
    assert f"{broken}: not a readable image" in err
    assert f"{missing}: file not found" in err
    assert "converted 1 of 3 files (2 failed)" in err
    assert sorted(p.name for p in out_dir.iterdir()) == ["bump_normal.png"]


def test_folder_input_skips_earlier_outputs(tmp_path, height_png):
    assert main(["height2normal", str(height_png), "-q"]) == 0  # leaves bump_normal.png beside it
    write_image(tmp_path / "second.tif", np.zeros((5, 6), np.float32))
    out_dir = tmp_path / "normals"
    out_dir.mkdir()
    assert main(["height2normal", str(tmp_path), "--out-dir", str(out_dir), "-q"]) == 0
    assert sorted(p.name for p in out_dir.iterdir()) == ["bump_normal.png", "second_normal.png"]


@pytest.mark.parametrize("arguments,message", [
    (["--strength", "nan"], "strength must be finite"),
    (["{tmp}/out.png", "--bits", "half"], "cannot store half"),
    (["{input}"], "overwrite the input"),
    (["{tmp}/extra.png", "{tmp}/more.png"], "--out-dir"),
    (["--out-dir", "{tmp}/nowhere"], "no such folder"),
    (["{tmp}/out"], "give the output an extension"),
])
def test_usage_errors_exit_2_and_write_nothing(tmp_path, height_png, capsys, arguments, message):
    arguments = [a.format(tmp=tmp_path, input=height_png) for a in arguments]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["height2normal", str(height_png), *arguments]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_an_existing_output_needs_overwrite(tmp_path, height_png, capsys):
    other = write_image(tmp_path / "other.png", np.zeros((4, 4), np.uint8))
    before = _digest(other)
    assert main(["height2normal", str(height_png), str(other)]) == 2  # other.png: a second input?
    assert "--overwrite" in capsys.readouterr().err and _digest(other) == before
    assert main(["height2normal", str(height_png), str(other), "--overwrite", "-q"]) == 0
    assert read_image(other).shape == (40, 56, 3)


def test_a_batch_never_writes_over_another_input(tmp_path, height_png, capsys):
    earlier = write_image(tmp_path / "bump_normal.png", np.zeros((4, 4), np.uint16))  # an input too
    before = _digest(earlier)
    status = main(["height2normal", str(earlier), str(height_png), "--out-dir", str(tmp_path)])
    assert status == 2
    assert "would overwrite the input" in capsys.readouterr().err
    assert _digest(earlier) == before


def test_batch_usage_errors_are_reported_once_with_status_2(tmp_path, height_png, capsys):
    write_image(tmp_path / "second.png", np.zeros((4, 4), np.uint8))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    assert main(["height2normal", str(tmp_path), "--out-dir", str(out_dir), "--strength", "nan"]) == 2
    err = capsys.readouterr().err
    assert err.count("strength must be finite") == 1 and len(err.strip().splitlines()) == 1
    assert list(out_dir.iterdir()) == []


def test_unwritable_output_is_a_failure_not_an_internal_error(height_png, capsys):
    assert main(["height2normal", str(height_png), "/proc/normaltools-test.png"]) == 1
    err = capsys.readouterr().err
    assert "cannot write" in err and "internal error" not in err


def test_argparse_errors_exit_2(height_png, capsys):
    assert main(["height2normal", str(height_png), "--filter", "gaussian"]) == 2
    assert main(["height2normal"]) == 2
    assert main([]) == 2
    assert main(["frobnicate"]) == 2


def test_failures_exit_1_with_one_line(tmp_path, capsys):
    nan_field = np.zeros((8, 8), np.float32)
    nan_field[2:4, 3] = np.nan
    source = write_image(tmp_path / "holes.exr", nan_field)
    assert main(["height2normal", str(source)]) == 1
    err = capsys.readouterr().err
    assert f"{source}: 2 of 64 heights are NaN or infinite" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "holes_normal.png").exists()
    assert main(["height2normal", str(source), "--replace-nonfinite", "0", "-q"]) == 0
    rgb = write_image(tmp_path / "rgb.png", np.zeros((4, 4, 3), np.uint8))
    assert main(["height2normal", str(rgb), "--channel", "a"]) == 1
    assert "no alpha channel" in capsys.readouterr().err
    assert main(["height2normal", str(rgb), str(tmp_path / "no" / "such" / "dir.png")]) == 1
    assert "does not exist" in capsys.readouterr().err


def test_truncated_input_writes_nothing(tmp_path, height_png):
    cut = tmp_path / "cut.png"
    cut.write_bytes(height_png.read_bytes()[:200])
    assert main(["height2normal", str(cut)]) == 1
    assert not (tmp_path / "cut_normal.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bump.png", "cut.png"]


def test_debug_shows_the_exception(tmp_path):
    from normaltools.errors import ImageFileError

    with pytest.raises(ImageFileError):
        main(["height2normal", str(tmp_path / "missing.png"), "--debug"])


def test_info(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    assert "platform:" in out and "compute units:" in out


def test_installed_script_and_module(height_png, tmp_path):
    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    assert script is not None, "the console script is not installed beside this Python"
    out = tmp_path / "script.png"
    done = subprocess.run([script, "height2normal", str(height_png), str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert_equal(read_image(out), height_to_normal_map(read_image(height_png)))
    bad = subprocess.run([script, "height2normal", str(tmp_path / "missing.png")], capture_output=True, text=True)
    assert bad.returncode == 1 and "file not found" in bad.stderr and "Traceback" not in bad.stderr
    # from a folder outside the checkout, so that ``-m`` finds the installed package
    helped = subprocess.run([sys.executable, "-m", "normaltools", "--help"], capture_output=True, text=True,
                            cwd=tmp_path)
    assert helped.returncode == 0 and "height2normal" in helped.stdout


def test_torus_peak_memory_stays_within_three_meshes(tmp_path):
    """``torus`` once peaked at ≈ 320 B per vertex (float64 tessellation temporaries, the writers'
    copies) for a 72 B-per-vertex mesh; the budget is 3 × the mesh + 100 MB above the process's
    own baseline (both measured with wait4 in fresh processes)."""
    import os

    child = "import sys; from normaltools.cli.main import main; sys.exit(main(sys.argv[1:]))"

    def peak(segments):
        run = subprocess.Popen([sys.executable, "-c", child, "torus", str(tmp_path / "t.ply"), "--overwrite",
                                "--segments", *map(str, segments), "--backend", "numpy", "-q"])
        _, status, usage = os.wait4(run.pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        return usage.ru_maxrss * 1024

    ns, nt = 2000, 1000
    mesh_bytes = (ns + 1) * (nt + 1) * (12 + 12 + 16 + 8) + 2 * ns * nt * 3 * 4
    extra = peak((ns, nt)) - peak((8, 8))
    assert extra <= 3 * mesh_bytes + 100e6, f"{extra / 1e6:.0f} MB above baseline for a {mesh_bytes / 1e6:.0f} MB mesh"
