"""Parallel batches (--jobs): the same outputs, errors, order and summary as one file at a time."""

from __future__ import annotations

import numpy as np
import pytest
from comparison import assert_equal

from normaltools import height_to_normal_map, read_image, write_image
from normaltools.cli.main import main


@pytest.fixture
def folder(tmp_path, rng):
    source = tmp_path / "in"
    source.mkdir()
    for i in range(5):
        write_image(source / f"h{i}.png", rng.integers(0, 65536, size=(30 + i, 41), dtype=np.uint16))
    (source / "h2b.png").write_bytes(b"\x89PNG\r\n\x1a\nbroken")  # fails in the middle of the batch
    (source / "h4b.png").write_bytes(b"")  # and near the end
    return source


@pytest.mark.parametrize("jobs", ["1", "2", "3", "16"])
def test_jobs_give_the_same_files_errors_order_and_summary(folder, tmp_path, capsys, jobs):
    out = tmp_path / f"out{jobs}"
    out.mkdir()
    status = main(["height2normal", str(folder), "--out-dir", str(out), "--jobs", jobs])
    captured = capsys.readouterr()
    assert status == 1
    errors = [line for line in captured.err.splitlines() if line.startswith("normaltools height2normal: error")]
    assert len(errors) == 2 and "h2b.png" in errors[0] and "h4b.png" in errors[1]  # the order of the inputs
    assert "converted 5 of 7 files (2 failed)" in captured.err
    assert sorted(p.name for p in out.iterdir()) == [f"h{i}_normal.png" for i in range(5)]
    for i in range(5):
        assert_equal(read_image(out / f"h{i}_normal.png"), height_to_normal_map(read_image(folder / f"h{i}.png")))


def test_jobs_must_be_positive(folder, tmp_path, capsys):
    assert main(["height2normal", str(folder), "--out-dir", str(tmp_path), "--jobs", "0"]) == 2
    assert "positive whole number" in capsys.readouterr().err


def test_a_bug_in_one_file_is_that_file_s_line_with_jobs(folder, tmp_path, capsys, monkeypatch):
    from normaltools import height_files

    real = height_files.convert_height_file

    def convert(source, target, **options):
        if source.name == "h1.png":
            raise ZeroDivisionError("a bug")
        return real(source, target, **options)

    monkeypatch.setattr(height_files, "convert_height_file", convert)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["height2normal", str(folder), "--out-dir", str(out), "--jobs", "2"]) == 1
    err = capsys.readouterr().err
    assert "internal error: " in err and "h1.png: ZeroDivisionError: a bug" in err
    assert "converted 4 of 7 files (3 failed)" in err


def test_png_level_reaches_the_writer(tmp_path, rng):
    heights = rng.random((64, 64)).astype(np.float32)
    path = write_image(tmp_path / "h.tif", heights)
    sizes = {}
    for level in ("0", "9"):
        out = tmp_path / f"n{level}.png"
        assert main(["height2normal", str(path), str(out), "--png-level", level, "-q"]) == 0
        assert_equal(read_image(out), height_to_normal_map(heights))
        sizes[level] = out.stat().st_size
    assert sizes["0"] > 64 * 64 * 3 > sizes["9"]  # level 0 stores, 9 compresses
