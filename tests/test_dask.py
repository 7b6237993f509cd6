"""Dask: chunked height fields bit-identical to the single array, and batches on a local cluster."""

from __future__ import annotations

import numpy as np
import pytest

da = pytest.importorskip("dask.array", reason="the [dask] extra (part of [test]) is not installed")

from comparison import assert_equal  # noqa: E402

import normaltools as nt  # noqa: E402
import normaltools.dask as ndask  # noqa: E402
from normaltools.errors import UsageError  # noqa: E402
from normaltools.height_filters import LOCAL_FILTERS  # noqa: E402

FILTERS = list(LOCAL_FILTERS)
BORDERS = ["wrap", "clamp", "mirror", "reflect"]
# one chunk; even chunks; chunks of 1 and 3 (smaller than sobel5's halo of 2); uneven ones
CHUNKINGS = [(23, 19), (6, 5), (1, 3), ((10, 1, 12), (2, 17))]


@pytest.mark.parametrize("border", BORDERS)
@pytest.mark.parametrize("filter", FILTERS)
def test_every_local_filter_and_border_is_bit_identical_in_every_chunking(queue, rng, filter, border):
    heights = rng.random((23, 19), dtype=np.float32)
    expected = nt.height_to_normal_map(heights, filter=filter, border=border, alpha=True, queue=queue)
    for chunks in CHUNKINGS:
        result = ndask.height_to_normal_map(
            da.from_array(heights, chunks=chunks), filter=filter, border=border, alpha=True, queue=queue
        )
        assert result.shape == expected.shape and result.dtype == expected.dtype
        assert_equal(result.compute(scheduler="threads"), expected)


@pytest.mark.parametrize("border", BORDERS)
def test_float_normals_and_other_encodings_match_on_both_backends(backend, rng, border):
    heights = rng.integers(0, 65536, size=(33, 29), dtype=np.uint16)
    for chunks in ((7, 5), (2, 29)):
        x = da.from_array(heights, chunks=chunks)
        assert_equal(
            ndask.height_to_normal(x, border=border, filter="sobel5", **backend.options).compute(),
            nt.height_to_normal(heights, border=border, filter="sobel5", **backend.options),
        )
        assert_equal(
            ndask.height_to_normal_map(x, border=border, encoding="oct", bits=16, **backend.options).compute(),
            nt.height_to_normal_map(heights, border=border, encoding="oct", bits=16, **backend.options),
        )


def test_colour_chunks_smaller_than_the_halo_and_tiny_arrays(queue, rng):
    rgb = rng.integers(0, 256, size=(20, 17, 3), dtype=np.uint8)
    x = da.from_array(rgb, chunks=(3, 4, 1))
    for channel in ("luminance", "g"):
        assert_equal(
            ndask.height_to_normal_map(x, channel=channel, queue=queue).compute(),
            nt.height_to_normal_map(rgb, channel=channel, queue=queue),
        )
    for shape in ((1, 1), (2, 7), (4, 3)):  # smaller than 2R + 1 on an axis: one chunk
        tiny = rng.random(shape, dtype=np.float32)
        for border in BORDERS:
            assert_equal(
                ndask.height_to_normal_map(tiny, filter="sobel5", border=border, queue=queue).compute(),
                nt.height_to_normal_map(tiny, filter="sobel5", border=border, queue=queue),
            )


def test_spectral_is_refused_with_a_clear_message(rng):
    with pytest.raises(UsageError, match="spectral filter is global"):
        ndask.height_to_normal(da.zeros((8, 8), chunks=4), filter="spectral")


def test_nonfinite_heights_fail_at_compute_or_are_replaced(queue):
    heights = np.zeros((20, 20), np.float32)
    heights[13, 2] = np.nan
    x = da.from_array(heights, chunks=5)
    from normaltools.errors import InvalidDataError

    with pytest.raises(InvalidDataError, match="NaN or infinite"):
        ndask.height_to_normal_map(x, queue=queue).compute()
    assert_equal(
        ndask.height_to_normal_map(x, replace_nonfinite=0.0, queue=queue).compute(),
        nt.height_to_normal_map(np.zeros((20, 20), np.float32), queue=queue),
    )


def test_a_batch_on_a_local_cluster_gathers_results_and_errors(tmp_path, rng, capsys):
    distributed = pytest.importorskip("distributed")
    from normaltools import read_image, write_image
    from normaltools.cli.main import main

    good = [
        write_image(tmp_path / f"h{i}.png", rng.integers(0, 65536, size=(24, 31), dtype=np.uint16)) for i in range(3)
    ]
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    out = tmp_path / "out"
    out.mkdir()
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        worker_dashboard_address=None,
    ) as cluster:
        status = main(
            [
                "height2normal",
                *map(str, good),
                str(broken),
                "--out-dir",
                str(out),
                "--scheduler",
                cluster.scheduler_address,
            ]
        )
    err = capsys.readouterr().err
    assert status == 1
    assert f"{broken}: not a readable image" in err and "converted 3 of 4 files (1 failed)" in err
    for path in good:
        assert_equal(read_image(out / f"{path.stem}_normal.png"), nt.height_to_normal_map(read_image(path)))
    assert sorted(p.name for p in out.iterdir()) == ["h0_normal.png", "h1_normal.png", "h2_normal.png"]


def test_an_unreachable_scheduler_is_a_usage_error(tmp_path, rng, capsys, monkeypatch):
    pytest.importorskip("distributed")
    from normaltools import write_image
    from normaltools.cli import height2normal
    from normaltools.cli.main import main

    monkeypatch.setattr(height2normal, "SCHEDULER_TIMEOUT_S", 1)

    path = write_image(tmp_path / "h.png", np.zeros((4, 4), np.uint8))
    status = main(["height2normal", str(path), "--out-dir", str(tmp_path), "--scheduler", "tcp://127.0.0.1:9"])
    assert status == 2 and "cannot reach the scheduler" in capsys.readouterr().err


@pytest.mark.parametrize("address", ["junk", "tcp://"])
def test_a_scheduler_address_that_is_no_address_is_a_usage_error(tmp_path, capsys, address):
    pytest.importorskip("distributed")
    from normaltools import write_image
    from normaltools.cli.main import main

    path = write_image(tmp_path / "h.png", np.zeros((4, 4), np.uint8))
    (tmp_path / "out").mkdir()
    status = main(["height2normal", str(path), "--out-dir", str(tmp_path / "out"), "--scheduler", address])
    err = capsys.readouterr().err.strip()
    assert status == 2 and err.startswith(f"normaltools height2normal: error: --scheduler {address}: ")
    assert "\n" not in err and not list((tmp_path / "out").iterdir())


def test_scheduler_local_starts_its_own_cluster(tmp_path, rng, capsys):
    pytest.importorskip("distributed")
    from normaltools import read_image, write_image
    from normaltools.cli.main import main

    paths = [write_image(tmp_path / f"h{i}.png", rng.integers(0, 256, size=(9, 13), dtype=np.uint8)) for i in range(2)]
    out = tmp_path / "out"
    out.mkdir()
    assert main(["height2normal", *map(str, paths), "--out-dir", str(out), "--scheduler", "local:1"]) == 0
    assert "converted 2 of 2 files" in capsys.readouterr().out
    for path in paths:
        assert_equal(read_image(out / f"{path.stem}_normal.png"), nt.height_to_normal_map(read_image(path)))
    assert main(["height2normal", *map(str, paths), "--out-dir", str(out), "--scheduler", "local:x"]) == 2
