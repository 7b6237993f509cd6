"""The command line: through ``main([...])``, and once through the installed script."""

from __future__ import annotations

import hashlib
import math
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest
from comparison import assert_angles_below, assert_close, assert_equal

from normaltools import decode_normals, height_to_normal_map, read_image, write_image
from normaltools.cli.main import main
from normaltools.height_filters import HEIGHT_FILTERS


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


@pytest.mark.parametrize(
    "arguments,name,dtype,channels",
    [
        (["--bits", "16"], "bump_normal.png", np.uint16, 3),
        (["--bits", "half"], "bump_normal.exr", np.float16, 3),
        (["--bits", "float", "--y", "directx"], "bump_normal.exr", np.float32, 3),
        (["--encoding", "oct", "--bits", "16"], "bump_normal.png", np.uint16, 3),
    ],
)
def test_storage_choices(height_png, arguments, name, dtype, channels):
    assert main(["height2normal", str(height_png), *arguments, "-q"]) == 0
    written = read_image(height_png.with_name(name))
    assert written.dtype == dtype and written.shape[2] == channels


def test_every_option_reaches_the_library(height_png, tmp_path):
    out = tmp_path / "n.tif"
    arguments = [
        "--strength",
        "3.5",
        "--filter",
        "scharr",
        "--border",
        "mirror",
        "--y",
        "directx",
        "--invert-height",
        "--backend",
        "numpy",
        "--encoding",
        "xy",
    ]
    assert main(["height2normal", str(height_png), str(out), *arguments]) == 0
    written = read_image(out)
    expected = height_to_normal_map(
        read_image(height_png),
        strength=3.5,
        filter="scharr",
        border="mirror",
        y="directx",
        invert_height=True,
        encoding="xy",
        backend="numpy",
    )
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


@pytest.mark.parametrize(
    "arguments,message",
    [
        (["--strength", "nan"], "strength must be finite"),
        (["{tmp}/out.png", "--bits", "half"], "cannot store half"),
        (["{input}"], "overwrite the input"),
        (["{tmp}/extra.png", "{tmp}/more.png"], "--out-dir"),
        (["--out-dir", "{input}"], "not a folder"),
        (["--out-dir", "{tmp}/nowhere", "--bits", "half", "--format", "bc5"], "--bits"),
        (["{tmp}/out"], "give the output an extension"),
    ],
)
def test_usage_errors_exit_2_and_write_nothing(tmp_path, height_png, capsys, arguments, message):
    arguments = [a.format(tmp=tmp_path, input=height_png) for a in arguments]
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["height2normal", str(height_png), *arguments]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_missing_out_dir_is_created_and_said(tmp_path, height_png, capsys):
    # It had to exist (a usage error), while a missing folder in an OUT path failed otherwise.
    out_dir = tmp_path / "made" / "normals"
    assert main(["height2normal", str(height_png), "--out-dir", str(out_dir)]) == 0
    assert f"created the folder {out_dir}" in capsys.readouterr().out
    assert sorted(p.name for p in out_dir.iterdir()) == ["bump_normal.png"]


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


def test_shared_options_mean_the_same_in_every_command():
    """--backend, --overwrite and -q/--quiet: the same choices, defaults and actions wherever they are."""
    from normaltools.choices import BACKENDS
    from normaltools.cli.main import build_parser

    subparsers = next(a for a in build_parser()._actions if a.dest == "command")
    seen = {"--backend": 0, "--overwrite": 0, "--quiet": 0}
    for name, parser in subparsers.choices.items():
        if name == "bench":  # its --backend picks the paths to time (default both), not one to compute with
            continue
        actions = {option: action for action in parser._actions for option in action.option_strings}
        if "--backend" in actions:
            backend = actions["--backend"]
            assert (tuple(backend.choices), backend.default, backend.dest) == (BACKENDS, None, "backend"), name
        for option, short in (("--overwrite", None), ("--quiet", "-q")):
            if option in actions:
                action = actions[option]
                assert action.nargs == 0 and action.const is True and action.default is False, name
                assert short is None or actions[short] is action, name
        seen.update({option: seen[option] + 1 for option in seen if option in actions})
    assert min(seen.values()) >= 10, seen  # the check saw the commands that share them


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
    helped = subprocess.run(
        [sys.executable, "-m", "normaltools", "--help"], capture_output=True, text=True, cwd=tmp_path
    )
    assert helped.returncode == 0 and "height2normal" in helped.stdout


# --- every option's effect on what is written, against closed forms ----------------------------------
#
# The heights are float32 sinusoids, periodic on the image (wrap is exact everywhere):
# h = A sin(w c) + B sin(v r). A filter of unit ramp gain differentiates sin(w c) to
# g(w) cos(w c), with g the filter's response (below), and smooths nothing that is constant
# across it, so n = normalize(−s ∂h/∂col, ±s ∂h/∂row, 1) is known in closed form. What the
# command wrote is decoded here, by this file's own decoders, and compared with that truth.

WIDTH, HEIGHT, A, B = 32, 24, 0.8, 0.5
W, V = 2 * np.pi / WIDTH, 2 * np.pi / HEIGHT

RESPONSE = {  # filter -> (derivative of sin(k x) at x) / cos(k x), except forward (shifted)
    "central": lambda k: np.sin(k),
    "sobel3": lambda k: np.sin(k),
    "scharr": lambda k: np.sin(k),
    "prewitt": lambda k: np.sin(k),
    "sobel5": lambda k: np.sin(k) / 2 + np.sin(2 * k) / 4,
    "spectral": lambda k: k,
}


def sinusoid_heights(a=A, b=B):
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    return (a * np.sin(W * cols) + b * np.sin(V * rows)).astype(np.float32)


def expected_normals(*, strength=8.0, filter="sobel3", y="opengl", invert=False, a=A, b=B):
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    if filter == "forward":
        d_col = a * (np.sin(W * (cols + 1)) - np.sin(W * cols))
        d_row = b * (np.sin(V * (rows + 1)) - np.sin(V * rows))
    else:
        d_col = a * RESPONSE[filter](W) * np.cos(W * cols)
        d_row = b * RESPONSE[filter](V) * np.cos(V * rows)
    s = -strength if invert else strength
    n = np.stack([-s * d_col, (s if y == "opengl" else -s) * d_row, np.ones_like(d_col)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def decode_written(stored, encoding):
    """Independent decoders: unorm / 255 or / 65535, floats as stored; c → 2c − 1."""
    stored = np.asarray(stored)
    c = stored.astype(np.float64)
    if stored.dtype.kind == "u":
        c /= np.iinfo(stored.dtype).max
    v = 2 * c - 1
    if encoding == "rgb":
        n = v[..., :3]
    elif encoding == "xy":
        x, y_ = v[..., 0], v[..., 1]
        n = np.stack([x, y_, np.sqrt(np.maximum(0, 1 - x * x - y_ * y_))], axis=-1)
    else:  # octahedral (Cigolle et al. 2014)
        x, y_ = v[..., 0], v[..., 1]
        z = 1 - np.abs(x) - np.abs(y_)
        sign = lambda t: np.where(t >= 0, 1.0, -1.0)  # noqa: E731
        fx, fy = (1 - np.abs(y_)) * sign(x), (1 - np.abs(x)) * sign(y_)
        n = np.stack([np.where(z < 0, fx, x), np.where(z < 0, fy, y_), z], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


#: Angle bound (degrees) per storage: rounding of each component (rgb); xy and oct at these slopes.
STORAGE_BOUND = {"8": 0.45, "16": 0.003, "half": 0.08, "float": 1e-4}


@pytest.fixture
def sinusoid_tif(tmp_path):
    return write_image(tmp_path / "wave.tif", sinusoid_heights())


def _angles(a, b):
    from normaltools.vectors import angle_degrees

    return angle_degrees(a, b)


@pytest.mark.parametrize(
    "arguments,truth,encoding,bits",
    [
        ([], {}, "rgb", "8"),
        (["--strength", "2.5", "--bits", "16"], {"strength": 2.5}, "rgb", "16"),
        (["--strength=-3", "--bits", "16"], {"strength": -3.0}, "rgb", "16"),
        *[
            (["--filter", name, "--bits", "16"], {"filter": name}, "rgb", "16")
            for name in HEIGHT_FILTERS
            if name != "sobel3"
        ],  # sobel3: the default, the first case
        (["--y", "directx", "--bits", "16"], {"y": "directx"}, "rgb", "16"),
        (["--invert-height", "--bits", "16"], {"invert": True}, "rgb", "16"),
        (["--bits", "half"], {}, "rgb", "half"),
        (["--bits", "float"], {}, "rgb", "float"),
        (["--encoding", "xy", "--bits", "16"], {}, "xy", "16"),
        (["--encoding", "oct", "--bits", "16"], {}, "oct", "16"),
        (["--encoding", "oct", "--bits", "8"], {}, "oct", "8"),
        (["--encoding", "oct", "--bits", "float"], {}, "oct", "float"),
        (["--encoding", "xy", "--bits", "half"], {}, "xy", "half"),
        (["--backend", "numpy", "--bits", "16"], {}, "rgb", "16"),
        (["--backend", "opencl", "--bits", "16", "--filter", "sobel5"], {"filter": "sobel5"}, "rgb", "16"),
        (
            [
                "--strength",
                "1",
                "--filter",
                "prewitt",
                "--y",
                "directx",
                "--invert-height",
                "--encoding",
                "oct",
                "--bits",
                "float",
            ],
            {"strength": 1.0, "filter": "prewitt", "y": "directx", "invert": True},
            "oct",
            "float",
        ),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) else None,
)
def test_each_option_changes_the_output_as_documented(sinusoid_tif, tmp_path, arguments, truth, encoding, bits):
    if "--backend" in arguments and "opencl" in arguments and os.environ.get("NORMALTOOLS_TEST_NO_OPENCL") == "1":
        pytest.skip("NORMALTOOLS_TEST_NO_OPENCL=1: OpenCL tests not run")
    out = tmp_path / ("n.png" if bits in ("8", "16") else "n.exr")
    assert main(["height2normal", str(sinusoid_tif), str(out), "-q", *arguments]) == 0
    written = read_image(out)
    assert written.dtype == {"8": np.uint8, "16": np.uint16, "half": np.float16, "float": np.float32}[bits]
    assert written.shape == (HEIGHT, WIDTH, 3)
    if encoding != "rgb":
        assert (written[..., 2] == 0).all()  # two channels in R, G; B = 0
    angles = _angles(decode_written(written, encoding), expected_normals(**truth))
    assert angles.max() < STORAGE_BOUND[bits] * (2 if encoding != "rgb" else 1), angles.max()


@pytest.mark.parametrize(
    "border,slope_at_column_0",
    # sobel5 on the ramp h = k·c at column 0: (2/8)(h[1] − h[−1]) + (1/8)(h[2] − h[−2]) with
    # h[−1], h[−2] = clamp (0, 0), mirror (k, 2k), reflect (0, k), wrap (31k, 30k)
    [("clamp", 0.5), ("mirror", 0.0), ("reflect", 3 / 8), ("wrap", (2 * (1 - 31) + (2 - 30)) / 8)],
)
def test_border_option_decides_the_edge_texels(tmp_path, border, slope_at_column_0):
    k = 1 / 64
    ramp = np.broadcast_to((np.arange(WIDTH) * k).astype(np.float32), (HEIGHT, WIDTH)).copy()
    source = write_image(tmp_path / "ramp.tif", ramp)
    out = tmp_path / "n.exr"
    assert (
        main(
            [
                "height2normal",
                str(source),
                str(out),
                "-q",
                "--filter",
                "sobel5",
                "--border",
                border,
                "--strength",
                "4",
                "--bits",
                "float",
            ]
        )
        == 0
    )
    n = decode_written(read_image(out), "rgb")

    def normal(slope):
        v = np.array([-4 * slope, 0.0, 1.0])
        return v / np.linalg.norm(v)

    assert _angles(n[:, 0], np.broadcast_to(normal(slope_at_column_0 * k), (HEIGHT, 3))).max() < 1e-4
    assert _angles(n[:, 2:-2], np.broadcast_to(normal(k), (HEIGHT, WIDTH - 4, 3))).max() < 1e-4


@pytest.mark.parametrize(
    "channel,a,b",
    # R holds sin(w c) only, G sin(v r) only, B 0.25, alpha 0.5 sin(w c) + 0.5 sin(v r)
    [
        ("r", 1.0, 0.0),
        ("g", 0.0, 1.0),
        ("b", 0.0, 0.0),
        ("a", 0.5, 0.5),
        ("luminance", 0.2126, 0.7152),
        ("average", 1 / 3, 1 / 3),
    ],
)
def test_channel_option_picks_the_height(tmp_path, channel, a, b):
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    image = np.stack(
        [
            np.sin(W * cols),
            np.sin(V * rows),
            np.full(cols.shape, 0.25),
            0.5 * np.sin(W * cols) + 0.5 * np.sin(V * rows),
        ],
        axis=-1,
    ).astype(np.float32)
    source = write_image(tmp_path / "rgba.tif", image)
    out = tmp_path / "n.exr"
    assert (
        main(["height2normal", str(source), str(out), "-q", "--channel", channel, "--bits", "float", "--strength", "2"])
        == 0
    )
    expected = expected_normals(strength=2.0, a=a, b=b)
    assert _angles(decode_written(read_image(out), "rgb"), expected).max() < 1e-3


def test_channel_max_takes_the_largest(tmp_path):
    rows, cols = np.mgrid[0:HEIGHT, 0:WIDTH].astype(np.float64)
    image = np.stack([2 + 0.3 * np.sin(W * cols), 0.2 * np.sin(V * rows), np.zeros(cols.shape)], axis=-1)
    source = write_image(tmp_path / "rgb.tif", image.astype(np.float32))
    out = tmp_path / "n.exr"
    assert main(["height2normal", str(source), str(out), "-q", "--channel", "max", "--bits", "float"]) == 0
    assert _angles(decode_written(read_image(out), "rgb"), expected_normals(a=0.3, b=0.0)).max() < 1e-3


@pytest.mark.parametrize("value", [0.0, 0.25, -1.5])
def test_replace_nonfinite_uses_the_value(tmp_path, value):
    """A NaN in a flat field of zeros becomes a spike of ``value``: central differences put
    slope ∓value/2 beside it (closed form), so the written normals show the value used."""
    heights = np.zeros((HEIGHT, WIDTH), np.float32)
    heights[10, 12] = np.nan
    source = write_image(tmp_path / "hole.tif", heights)
    out = tmp_path / "n.exr"
    assert (
        main(
            [
                "height2normal",
                str(source),
                str(out),
                "-q",
                "--replace-nonfinite",
                str(value),
                "--filter",
                "central",
                "--strength",
                "1",
                "--bits",
                "float",
            ]
        )
        == 0
    )
    n = decode_written(read_image(out), "rgb")
    expected = np.zeros((HEIGHT, WIDTH, 3))
    expected[..., 2] = 1
    # n.x = −∂h/∂col: left of the spike +value/2 uphill → −value/2; right of it +value/2
    for (r, c), (nx, ny) in {
        (10, 11): (-value / 2, 0),
        (10, 13): (value / 2, 0),
        (9, 12): (0, value / 2),
        (11, 12): (0, -value / 2),
    }.items():
        v = np.array([nx, ny, 1.0])
        expected[r, c] = v / np.linalg.norm(v)
    assert _angles(n, expected).max() < 1e-4


def test_version(capsys):
    from normaltools import __version__

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"normaltools {__version__}"
    assert __version__ == "0.1.0"


def test_quiet_prints_nothing_and_keep_extension_names_outputs(tmp_path, capsys):
    first = write_image(tmp_path / "good.png", (sinusoid_heights() * 100 + 128).astype(np.uint8))
    second = write_image(tmp_path / "good.jpg", (sinusoid_heights() * 100 + 128).astype(np.uint8))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    assert main(["height2normal", str(first), str(second), "--out-dir", str(out_dir), "--keep-extension", "-q"]) == 0
    assert capsys.readouterr() == ("", "")
    assert sorted(p.name for p in out_dir.iterdir()) == ["good_jpg_normal.png", "good_png_normal.png"]
    assert_equal(read_image(out_dir / "good_png_normal.png"), height_to_normal_map(read_image(first)))


@pytest.mark.parametrize(
    "inputs,expected",
    [
        (["good.png", "good.jpg"], ["good.png and", "good.jpg would both write", "--keep-extension"]),
        (["good.png", "good.png"], ["good.png is given twice", "name each input once"]),
        (["folder"], ["good.jpg and", "good.png would both write", "--keep-extension"]),
        (["good.png", "sub/good.png"], ["good.png and", "sub/good.png would both write", "different --out-dir"]),
    ],
    ids=["png-and-jpg", "twice", "folder", "two-folders"],
)
def test_colliding_outputs_name_both_inputs(tmp_path, capsys, inputs, expected):
    folder = tmp_path / "folder"
    (folder / "sub").mkdir(parents=True)
    for name in ("good.png", "good.jpg", "sub/good.png"):
        write_image(folder / name, np.zeros((4, 4), np.uint8))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    paths = [str(folder) if name == "folder" else str(folder / name) for name in inputs]
    assert main(["height2normal", *paths, "--out-dir", str(out_dir)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and all(part in err for part in expected), err
    assert list(out_dir.iterdir()) == []


def test_a_bad_backend_in_the_environment_is_reported_once(tmp_path, capsys, monkeypatch):
    first = write_image(tmp_path / "a.png", np.zeros((4, 4), np.uint8))
    second = write_image(tmp_path / "b.png", np.zeros((4, 4), np.uint8))
    monkeypatch.setenv("NORMALTOOLS_BACKEND", "bogus")
    assert main(["height2normal", str(first), str(second), "--out-dir", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "NORMALTOOLS_BACKEND" in err and "bogus" in err
    assert not (tmp_path / "a_normal.png").exists()


@pytest.mark.stability
@pytest.mark.parametrize(
    "arguments,match,status",
    [
        (["--replace-nonfinite", "1e39"], "beyond float32", 2),
        (["--replace-nonfinite=-3.5e38"], "beyond float32", 2),
        (["--strength", "1e39"], None, 0),  # a finite strength on a finite field: the reference decides
    ],
    ids=["replace-1e39", "replace--3.5e38", "strength-1e39-flat"],
)
def test_numbers_beyond_float32_give_one_clean_line(tmp_path, capfd, arguments, match, status):
    source = write_image(tmp_path / "flat.tif", np.zeros((4, 4), np.float32))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning (float32 overflow) becomes a failure here
        code = main(["height2normal", str(source), str(tmp_path / "n.png"), "-q", *arguments])
    err = capfd.readouterr().err
    assert code == status, err
    assert "Warning" not in err
    if match is not None:
        assert err.count("\n") == 1 and match in err


@pytest.mark.stability
@pytest.mark.parametrize("extra", [[], ["--replace-nonfinite", "0"]], ids=["plain", "replace"])
def test_a_float64_tiff_beyond_float32_is_not_called_non_finite(tmp_path, capsys, extra):
    import OpenImageIO as oiio

    path = str(tmp_path / "big.tif")
    output = oiio.ImageOutput.create(path)
    assert output.open(path, oiio.ImageSpec(8, 8, 1, "double"))
    output.write_image(np.full((8, 8, 1), 1e300))
    output.close()
    assert main(["height2normal", path, *extra]) == 1
    err = capsys.readouterr().err
    assert "64 of 64 heights are beyond float32" in err and "NaN" not in err
    assert not (tmp_path / "big_normal.png").exists()


def test_progress_bar_on_a_terminal_only(tmp_path, height_png):
    """tqdm draws on stderr when it is a TTY (a pty here), and never into a pipe."""
    import fcntl
    import pty
    import struct
    import termios

    script = shutil.which("normaltools", path=str(Path(sys.executable).parent))
    assert script is not None
    second = write_image(tmp_path / "second.png", np.zeros((8, 8), np.uint8))
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    command = [script, "height2normal", str(height_png), str(second), "--out-dir", str(out_dir), "--overwrite"]
    primary, secondary = pty.openpty()
    # A terminal has a size (a fresh pty is 0 × 0, where tqdm draws nothing): 24 rows, 80 columns.
    fcntl.ioctl(secondary, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
    try:
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=secondary)
        os.close(secondary)
        secondary = None
        drawn = b""
        while True:
            try:
                chunk = os.read(primary, 65536)
            except OSError:  # EIO: the child closed the terminal
                break
            if not chunk:
                break
            drawn += chunk
        returncode = process.wait(timeout=120)
    finally:
        if secondary is not None:
            os.close(secondary)
        os.close(primary)
    assert returncode == 0
    assert b"0/2" in drawn and b"file/s" in drawn  # tqdm: "  0%|...| 0/2 [00:00<?, ?file/s]"
    piped = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert piped.returncode == 0 and "file/s" not in piped.stderr and "0/2" not in piped.stderr


# --- cubemap: each option's effect, against the closed forms of docs/conventions.md ---------------------

#: docs/conventions.md's face table, written here again: direction through (sc, tc) of each face.
CUBE_FACES = [
    lambda sc, tc: (np.ones_like(sc), -tc, -sc),
    lambda sc, tc: (-np.ones_like(sc), -tc, sc),
    lambda sc, tc: (sc, np.ones_like(sc), tc),
    lambda sc, tc: (sc, -np.ones_like(sc), -tc),
    lambda sc, tc: (sc, -tc, np.ones_like(sc)),
    lambda sc, tc: (-sc, -tc, -np.ones_like(sc)),
]


def cube_units(size):
    centre = 2 * (np.arange(size) + 0.5) / size - 1
    tc, sc = np.meshgrid(centre, centre, indexing="ij")
    d = np.stack([np.stack(CUBE_FACES[f](sc, tc), axis=-1) for f in range(6)])
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _reported_max(printed):
    return float(printed.split("lookup error: max ")[1].split("°")[0])


@pytest.mark.parametrize(  # NumPy measures the reported error slowly (10^6 lookups): one case
    "backend,storage", [("numpy", "unorm8"), ("opencl", "unorm8"), ("opencl", "unorm16"), ("opencl", "float")]
)
def test_cubemap_size_storage_and_backend_give_the_closed_form_texels(tmp_path, capsys, backend, storage):
    if backend == "opencl" and os.environ.get("NORMALTOOLS_TEST_NO_OPENCL") == "1":
        pytest.skip("NORMALTOOLS_TEST_NO_OPENCL=1: OpenCL tests not run")
    from normaltools.io.cubemap import read_ktx_cubemap

    out = tmp_path / "c.ktx"
    assert main(["cubemap", str(out), "--size", "6", "--storage", storage, "--backend", backend]) == 0
    cube = read_ktx_cubemap(out)
    assert cube.shape == (6, 6, 6, 3)
    exact = cube_units(6) / 2 + 0.5
    if storage == "float":
        assert cube.dtype == np.float32
        assert_close(cube, exact, atol=1e-6)
    else:
        dtype = np.uint8 if storage == "unorm8" else np.uint16
        assert cube.dtype == dtype
        scaled = exact * np.iinfo(dtype).max
        clear = np.abs(scaled - np.floor(scaled) - 0.5) > 1e-3
        assert_equal(cube[clear], np.rint(scaled[clear]).astype(dtype))
    assert "6 faces of 6x6" in capsys.readouterr().out


def test_cubemap_encoding_is_a_deprecated_alias_of_storage(tmp_path, capsys):
    """--encoding (the old name, kept for one release) writes the same bytes as --storage and says
    once, on standard error, that it is deprecated; the two names together are refused."""
    new, old = tmp_path / "new.ktx", tmp_path / "old.ktx"
    assert main(["cubemap", str(new), "--size", "4", "--storage", "half", "--backend", "numpy"]) == 0
    assert "deprecated" not in capsys.readouterr().err
    assert (
        main(["cubemap", str(old), "--size", "4", "--encoding", "snorm8", "--encoding", "half", "--backend", "numpy"])
        == 0
    )
    printed = capsys.readouterr()
    assert old.read_bytes() == new.read_bytes()
    assert printed.err.count("--encoding is deprecated") == 1 and "use --storage" in printed.err
    assert ", half, " in printed.out
    assert main(["cubemap", str(tmp_path / "both.ktx"), "--storage", "half", "--encoding", "half"]) == 2
    assert "not allowed with" in capsys.readouterr().err


def test_cubemap_library_keeps_encoding_as_a_deprecated_keyword():
    from normaltools import cubemap

    with pytest.warns(DeprecationWarning, match=r"normalization_cubemap\(encoding=...\) is deprecated"):
        old = cubemap.normalization_cubemap(3, encoding="snorm8", backend="numpy")
    assert_equal(old, cubemap.normalization_cubemap(3, storage="snorm8", backend="numpy"))
    with pytest.raises(TypeError, match="unexpected keyword argument 'encodng'"):
        cubemap.normalization_cubemap(3, encodng="snorm8", backend="numpy")
    with pytest.warns(DeprecationWarning, match=r"choose_cubemap\(encodings=...\)"):
        choice = cubemap.choose_cubemap(20.0, filter="nearest", encodings=["float"], samples=2000, backend="numpy")
    assert choice.storage == "float"
    with pytest.warns(DeprecationWarning, match="CubemapChoice.encoding"):
        assert choice.encoding == "float"


def _cube_corner_error(size):
    """Seamless bilinear at a cube corner: half the misplacement of the neighbour's texel."""
    from normaltools.vectors import angle_degrees

    h = 1 / size
    return angle_degrees(np.array([-1 + h, -1, 1 - h]), np.array([-1 + h, -1 - h, 1])) / 2


@pytest.mark.parametrize(
    "arguments,closed_form,words",
    [
        # nearest: at the face centre the texel corner is sqrt(2)/N off the texel centre
        (["--filter", "nearest"], lambda n: math.degrees(math.atan(math.sqrt(2) / n)), "nearest"),
        # clamped bilinear: at an edge midpoint the result is the edge texel, half a texel in
        (["--no-seamless"], lambda n: 45 - math.degrees(math.atan(1 - 1 / n)), "clamped bilinear"),
        (["--filter", "bilinear"], _cube_corner_error, "seamless bilinear"),
    ],
    ids=["nearest", "no-seamless", "seamless"],
)
def test_cubemap_filter_and_seamless_change_the_reported_error(tmp_path, capsys, arguments, closed_form, words):
    assert main(["cubemap", str(tmp_path / "c.ktx"), "--size", "16", "--storage", "float", *arguments]) == 0
    printed = capsys.readouterr().out
    assert words in printed
    assert _reported_max(printed) == pytest.approx(closed_form(16), rel=0.05)


def test_cubemap_size_defaults_to_storage_the_container_holds(tmp_path, capsys):
    """EXR holds no 8-bit texels: with --size the default is half there, as --max-error picks."""
    out = tmp_path / "cube.exr"
    assert main(["cubemap", str(out), "--size", "16"]) == 0
    assert "half" in capsys.readouterr().out
    strip = read_image(out)
    assert strip.dtype == np.float16 and strip.size == 6 * 16 * 16 * 3
    assert main(["cubemap", str(tmp_path / "cube.png"), "--size", "4"]) == 0  # PNG: unorm8, as before
    assert "unorm8" in capsys.readouterr().out


def test_cubemap_layout_option_arranges_the_faces(tmp_path):
    from normaltools.io.cubemap import face_paths

    out = tmp_path / "c.png"
    assert main(["cubemap", str(out), "--size", "4", "--layout", "faces"]) == 0
    units = (cube_units(4) / 2 + 0.5) * 255
    for face, path in enumerate(face_paths(out)):
        texels = read_image(path)
        clear = np.abs(units[face] - np.floor(units[face]) - 0.5) > 1e-3
        assert_equal(texels[..., :3][clear], np.rint(units[face][clear]).astype(np.uint8))


def test_cubemap_max_error_and_max_size(tmp_path, capsys):
    from normaltools.io.cubemap import read_ktx_cubemap

    assert (
        main(["cubemap", str(tmp_path / "a.ktx"), "--max-error", "4", "--filter", "nearest", "--encoding", "float"])
        == 0
    )
    printed = capsys.readouterr().out
    size = read_ktx_cubemap(tmp_path / "a.ktx").shape[1]
    # nearest: max = atan(sqrt(2)/N) <= 4° first at N = ceil(sqrt(2)/tan 4°) = 21
    assert size == math.ceil(math.sqrt(2) / math.tan(math.radians(4))) and _reported_max(printed) <= 4
    assert (
        main(
            [
                "cubemap",
                str(tmp_path / "b.ktx"),
                "--max-error",
                "4",
                "--filter",
                "nearest",
                "--encoding",
                "float",
                "--max-size",
                str(size - 1),
            ]
        )
        == 2
    )
    assert f"no face size up to {size - 1}" in capsys.readouterr().err


# --- torus: each option's effect, against the closed-form torus -------------------------------------


def _torus_distance(positions, major, minor):
    p = np.asarray(positions, np.float64)
    return np.abs(np.hypot(np.hypot(p[:, 0], p[:, 1]) - major, p[:, 2]) - minor)


def _torus_frame(s, t):
    """(normal, tangent) of the torus at (s, t) in turns: N = (cos s cos t, sin s cos t, sin t), T = P_s/|P_s|."""
    s, t = 2 * np.pi * np.asarray(s, np.float64), 2 * np.pi * np.asarray(t, np.float64)
    normal = np.stack([np.cos(s) * np.cos(t), np.sin(s) * np.cos(t), np.sin(t)], axis=-1)
    tangent = np.stack([-np.sin(s), np.cos(s), np.zeros_like(s)], axis=-1)
    return normal, tangent


def _run_torus(tmp_path, *arguments, name="t.glb"):
    from normaltools.io.mesh import read_mesh

    out = tmp_path / name
    status = main(["torus", str(out), *arguments])
    assert status == 0
    return read_mesh(out)


def test_torus_radii_segments_uv_and_backend(tmp_path, capsys, backend):
    mesh = _run_torus(
        tmp_path,
        "--major",
        "2",
        "--minor",
        "0.5",
        "--segments",
        "12",
        "6",
        "--uv-scale",
        "-3",
        "2",
        "--backend",
        backend.name,  # the command's OpenCL runs on the default device: the only one this test keeps
        "-q",
    ).mesh
    assert capsys.readouterr().out == ""  # -q
    assert mesh.vertex_count == 13 * 7 and mesh.triangle_count == 2 * 12 * 6
    assert _torus_distance(mesh.positions, 2.0, 0.5).max() < 1e-6
    u, v = mesh.uv[:, 0].astype(np.float64), mesh.uv[:, 1].astype(np.float64)
    assert u.min() == -3 and u.max() == 0 and v.min() == 0 and v.max() == 2
    normal, tangent = _torus_frame(u / -3, v / 2)
    assert_close(mesh.normals, normal, atol=1e-6)
    assert_close(mesh.tangents[:, :3], -tangent, atol=1e-6)  # T points along +u: mirrored by a < 0
    assert (mesh.tangents[:, 3] == -1).all()  # w = sign(a·b)


def test_torus_tolerance_gives_the_closed_form_segments(tmp_path, capsys):
    mesh = _run_torus(tmp_path, "--tolerance", "0.002").mesh
    printed = capsys.readouterr().out
    # n = ceil(π / acos(1 − (ε/2)/r)), r = M + N around the ring and N around the tube
    n_s = math.ceil(math.pi / math.acos(1 - 0.001 / 1.25))
    n_t = math.ceil(math.pi / math.acos(1 - 0.001 / 0.25))
    assert f"segments {n_s} × {n_t}" in printed and mesh.vertex_count == (n_s + 1) * (n_t + 1)
    reported = float(printed.split("max distance to the torus ")[1].split()[0])
    assert 0.8 * 0.002 < reported <= 0.002 and "(tolerance 0.002)" in printed


@pytest.mark.parametrize("channel,fraction", [("r", 1.0), ("g", 0.0), ("luminance", 0.2126), ("average", 1 / 3)])
def test_torus_height_displace_and_channel(tmp_path, capsys, channel, fraction):
    """A constant map displaces every vertex by K·h along the normal: the displaced surface is
    the torus of minor radius N + K·h, whatever prefiltering does to a constant."""
    image = np.zeros((16, 32, 3), np.uint8)
    image[..., 0] = 255
    height = write_image(tmp_path / "red.png", image)
    mesh = _run_torus(
        tmp_path, "--segments", "16", "8", "--height", str(height), "--displace", "0.1", "--channel", channel, "-q"
    ).mesh
    assert _torus_distance(mesh.positions, 1.0, 0.25 + 0.1 * fraction).max() < 2e-6
    normal, _ = _torus_frame(mesh.uv[:, 0], mesh.uv[:, 1])
    assert_close(mesh.normals, normal, atol=2e-6)  # --normals exact: the closed form


def test_torus_no_prefilter_samples_what_prefiltering_blurs(tmp_path):
    """A 64 × 32 texel checkerboard on a 16 × 8 grid with uv scale 0.625: vertices sit on texel
    centres 2.5 texels apart. Prefiltered to that spacing (the default) the checkerboard
    averages out to 1/2; sampled raw, the cubic B-spline at a texel centre weighs (1, 4, 1)/6
    per axis, so the ±1/2 checkerboard keeps (1/3)² of its amplitude: 1/2 ± 1/18."""
    rows, cols = np.mgrid[0:32, 0:64]
    height = write_image(tmp_path / "checker.png", (((rows + cols) % 2) * 255).astype(np.uint8))
    deviation = {}
    for flag in ([], ["--no-prefilter"]):
        mesh = _run_torus(
            tmp_path,
            "--segments",
            "16",
            "8",
            "--uv-scale",
            "0.625",
            "0.625",
            "--height",
            str(height),
            "--displace",
            "0.1",
            "-q",
            *flag,
            name=f"t{len(flag)}.glb",
        ).mesh
        displacement = np.hypot(np.hypot(mesh.positions[:, 0], mesh.positions[:, 1]) - 1.0, mesh.positions[:, 2]) - 0.25
        deviation[bool(flag)] = float(np.abs(displacement / 0.1 - 0.5).max())
    assert deviation[False] < 0.01
    assert deviation[True] == pytest.approx(1 / 18, rel=1e-3)


def test_torus_averaged_normals_are_the_face_averages(tmp_path):
    rows, cols = np.mgrid[0:32, 0:64]
    bumps = 127.5 + 127.5 * np.sin(2 * np.pi * cols / 64) * np.sin(2 * np.pi * rows / 32)
    height = write_image(tmp_path / "h.png", bumps.astype(np.uint8))
    common = ["--segments", "48", "24", "--height", str(height), "--displace", "0.03", "-q"]
    exact = _run_torus(tmp_path, *common, name="e.glb").mesh
    averaged = _run_torus(tmp_path, *common, "--normals", "averaged", name="a.glb").mesh
    assert_equal(averaged.positions, exact.positions)
    # area-weighted face normals summed around each vertex, computed here (interior vertices:
    # seam duplicates share their triangles with the vertex they duplicate)
    p = averaged.positions.astype(np.float64)
    corners = p[averaged.indices]
    face = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    total = np.zeros_like(p)
    np.add.at(total, averaged.indices.ravel(), np.repeat(face, 3, axis=0))
    s, t = averaged.uv[:, 0], averaged.uv[:, 1]
    interior = (s > 0) & (s < 1) & (t > 0) & (t < 1)
    expected = total[interior] / np.linalg.norm(total[interior], axis=1, keepdims=True)
    assert_angles_below(averaged.normals[interior], expected, 1e-3)
    from normaltools.vectors import angle_degrees

    assert angle_degrees(exact.normals[interior], expected).max() > 0.05  # the option changes them


def test_torus_normal_map_bump_out_and_lengyel_tangents(tmp_path, capsys):
    flat = write_image(tmp_path / "flat.png", np.full((8, 8), 200, np.uint8))
    texture = write_image(tmp_path / "nm.png", np.full((8, 8, 3), (128, 128, 255), np.uint8))
    bump = tmp_path / "bump.glb"
    result = _run_torus(
        tmp_path,
        "--segments",
        "64",
        "32",
        "--height",
        str(flat),
        "--displace",
        "0.05",
        "--normal-map",
        str(texture),
        "--bump-out",
        str(bump),
        "--tangents",
        "lengyel",
    )
    printed = capsys.readouterr().out
    assert "Lengyel tangents" in printed and str(bump) in printed
    assert result.normal_texture == texture.read_bytes() and result.normal_texture_mime == "image/png"
    from normaltools.io.mesh import read_mesh

    twin = read_mesh(bump)
    assert _torus_distance(twin.mesh.positions, 1.0, 0.25).max() < 1e-6  # undisplaced
    assert twin.normal_texture_mime == "image/png"
    twin_png = tmp_path / "twin.png"
    twin_png.write_bytes(twin.normal_texture)
    assert (read_image(twin_png)[..., :3] == (128, 128, 255)).all()  # a constant height: flat
    # Lengyel's tangents on the displaced mesh approach the analytic T (first order in 1/n)
    mesh = result.mesh
    _, tangent = _torus_frame(mesh.uv[:, 0], mesh.uv[:, 1])
    from normaltools.vectors import angle_degrees

    angles = angle_degrees(mesh.tangents[:, :3], tangent)
    assert 1e-4 < angles.max() < 6


def test_the_license_is_an_spdx_string():
    """setuptools >= 77 warns on `project.license` as a table at every install; the SPDX string
    form needs setuptools >= 77 to build."""
    import tomllib

    project = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())
    assert project["project"]["license"] == "MIT"
    requires = [r.replace(" ", "") for r in project["build-system"]["requires"]]
    assert "setuptools>=77" in requires


def test_torus_peak_memory_stays_within_three_meshes(tmp_path):
    """``torus`` once peaked at ≈ 320 B per vertex (float64 tessellation temporaries, the writers'
    copies) for a 72 B-per-vertex mesh; the budget is 3 × the mesh + 100 MB above the process's
    own baseline (both measured with wait4 in fresh processes)."""
    import os

    child = "import sys; from normaltools.cli.main import main; sys.exit(main(sys.argv[1:]))"

    def peak(segments):
        run = subprocess.Popen(
            [
                sys.executable,
                "-c",
                child,
                "torus",
                str(tmp_path / "t.ply"),
                "--overwrite",
                "--segments",
                *map(str, segments),
                "--backend",
                "numpy",
                "-q",
            ],
            cwd=tmp_path,
        )  # outside the checkout: the installed package
        _, status, usage = os.wait4(run.pid, 0)
        assert os.waitstatus_to_exitcode(status) == 0
        return usage.ru_maxrss * 1024

    ns, nt = 2000, 1000
    mesh_bytes = (ns + 1) * (nt + 1) * (12 + 12 + 16 + 8) + 2 * ns * nt * 3 * 4
    extra = peak((ns, nt)) - peak((8, 8))
    assert extra <= 3 * mesh_bytes + 100e6, f"{extra / 1e6:.0f} MB above baseline for a {mesh_bytes / 1e6:.0f} MB mesh"


@pytest.mark.parametrize("fov", ["0", "180", "-5", "nan", "wide"])
def test_render_refuses_a_field_of_view_outside_0_to_180(tmp_path, capsys, fov):
    # `--fov 0` used to render with the default (0 was read as "not given").
    out = tmp_path / "w.png"
    assert main(["render", "wall", str(out), "--fov", fov]) == 2
    assert "between 0 and 180 degrees" in capsys.readouterr().err
    assert not out.exists()


def test_help_texts_show_a_percent_sign_once(capsys):
    assert main(["bake", "--help"]) == 0
    text = capsys.readouterr().out
    assert "2% of LOW's bounding-box diagonal" in text and "%%" not in text


def test_a_texture_option_for_an_image_output_is_one_grammatical_line(tmp_path, height_png, capsys):
    out = tmp_path / "n.png"
    assert main(["convert", str(height_png), str(out), "--format", "bc5"]) == 2
    assert f"{out}: --format applies to .dds and .ktx2 outputs only" in capsys.readouterr().err
    assert not out.exists()


def test_a_misspelt_option_gets_the_commands_usage_and_the_nearest_option(height_png, capsys):
    assert main(["height2normal", str(height_png), "--strenght", "4"]) == 2
    err = capsys.readouterr().err
    assert "usage: normaltools height2normal" in err
    assert "unrecognized arguments: --strenght 4 (did you mean --strength?)" in err
    assert main(["render", "wall", "--fovv=30"]) == 2
    assert "(did you mean --fov?)" in capsys.readouterr().err


def test_an_output_name_too_long_for_the_file_system_is_one_line(tmp_path, height_png, capsys):
    out = tmp_path / ("n" * 252 + ".png")  # 256 bytes: one past the usual limit of a name
    assert main(["height2normal", str(height_png), str(out)]) == 1
    err = capsys.readouterr().err.strip()
    assert err == f"normaltools height2normal: error: {out}: file name too long"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bump.png"]
