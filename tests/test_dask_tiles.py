"""One large image by tiles: read by regions in the workers, written as a tiled TIFF or a zarr store.

Truth: ``height_to_normal_map`` of the whole array; outputs decoded by tifffile, zarr and
OpenImageIO, not by the code that wrote them. The cluster is one LocalCluster of two worker
processes for the module.
"""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

da = pytest.importorskip("dask.array", reason="the [dask] extra (part of [test]) is not installed")
distributed = pytest.importorskip("distributed")
tifffile = pytest.importorskip("tifffile")
zarr = pytest.importorskip("zarr")

from comparison import assert_equal  # noqa: E402

import normaltools as nt  # noqa: E402
from normaltools.dask import convert_tiled  # noqa: E402
from normaltools.errors import ImageFileError, InvalidDataError, UsageError  # noqa: E402
from normaltools.io.tiles import read_tiles  # noqa: E402

BORDERS = ["wrap", "clamp", "mirror", "reflect"]
NUMPY = {"backend": "numpy"}


@pytest.fixture(scope="module")
def client():
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            worker_dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


def _tiled_tiff(path, heights, tile=(32, 48), **options):
    tifffile.imwrite(path, heights, tile=tile, compression="zlib", photometric="minisblack", metadata=None, **options)
    return path


def _folder(tmp_path):
    return sorted(p.name for p in tmp_path.iterdir())


# --- bit identity, threads --------------------------------------------------------------------


@pytest.mark.parametrize("border, bits", [("wrap", 8), ("clamp", 16), ("mirror", 8), ("reflect", 16)])
def test_tiled_tiff_output_is_bit_identical_for_every_tile_shape(tmp_path, rng, border, bits):
    heights = rng.integers(0, 65536, size=(101, 77), dtype=np.uint16)  # odd, non-square
    source = _tiled_tiff(tmp_path / "h.tif", heights)
    expected = nt.height_to_normal_map(heights, border=border, bits=bits, filter="sobel5", **NUMPY)
    # tiles smaller than the file's, non-square both ways, one tile larger than the image
    for tile in ((16, 16), (48, 16), (16, 80), (512, 512)):
        out = tmp_path / f"n{tile[0]}x{tile[1]}.tif"
        assert (
            convert_tiled(source, out, tile=tile, border=border, bits=bits, filter="sobel5", **NUMPY) == expected.shape
        )
        with tifffile.TiffFile(out) as written:
            page = written.pages[0]
            assert (page.tilelength, page.tilewidth) == tile and page.compression == 8  # deflate
            decoded = page.asarray()
        assert decoded.dtype == expected.dtype
        assert_equal(decoded, expected)
    assert_equal(nt.read_image(out), expected)  # OpenImageIO decodes it too


@pytest.mark.parametrize(
    "border, bits, encoding", [("wrap", 8, "rgb"), ("clamp", 16, "oct"), ("mirror", 16, "rgb"), ("reflect", 8, "xy")]
)
def test_zarr_in_chunks_smaller_than_the_halo_and_zarr_out(tmp_path, rng, border, bits, encoding):
    heights = rng.random((26, 17), dtype=np.float32)  # the last column of 16² tiles is 1 wide
    store = tmp_path / "h.zarr"
    zarr.create_array(store=str(store), shape=heights.shape, chunks=(1, 3), dtype=heights.dtype)[:] = heights
    source = read_tiles(store)
    # read in regions of whole store chunks at least a tile wide (1 × 3 chunks would be 156 tasks)
    assert source.parallelism == "tiles" and source.array.chunks == ((26,), (17,))
    expected = nt.height_to_normal_map(heights, border=border, bits=bits, encoding=encoding, filter="sobel5", **NUMPY)
    out = tmp_path / "n.zarr"
    convert_tiled(store, out, tile=(16, 16), border=border, bits=bits, encoding=encoding, filter="sobel5", **NUMPY)
    written = zarr.open_array(str(out), mode="r")
    assert written.chunks == (16, 16, expected.shape[2]) and written.dtype == expected.dtype
    assert_equal(written[:], expected)
    assert _folder(tmp_path) == ["h.zarr", "n.zarr"]  # no temporary left


def test_exr_striped_tiff_and_png_inputs_and_the_parallelism_each_allows(tmp_path, rng, caplog):
    import OpenImageIO as oiio

    heights = rng.random((70, 53), dtype=np.float32)
    tiled_exr = tmp_path / "tiled.exr"
    spec = oiio.ImageSpec(53, 70, 1, "float")
    spec.tile_width, spec.tile_height = 16, 32
    output = oiio.ImageOutput.create(str(tiled_exr))
    assert output.open(str(tiled_exr), spec) and output.write_image(heights) and output.close()
    scanline_exr = nt.write_image(tmp_path / "scan.exr", heights)
    striped = tmp_path / "striped.tif"
    tifffile.imwrite(striped, heights, rowsperstrip=7, photometric="minisblack", metadata=None)
    png16 = nt.write_image(tmp_path / "h.png", (heights * 65535).astype(np.uint16))
    cases = {tiled_exr: "tiles", scanline_exr: "rows", striped: "rows", png16: "none"}
    for path, parallelism in cases.items():
        source = read_tiles(path, tile=20)
        assert source.parallelism == parallelism, path
        if parallelism == "tiles":
            assert source.array.chunks[0][0] == 32 and source.array.chunks[1][0] == 32
        if path == striped:
            assert source.array.chunks[0][0] == 21 and source.array.chunks[1] == (53,)  # whole strips
        if parallelism == "none":
            assert source.array.numblocks == (1, 1)
        out = tmp_path / f"{path.stem}_{path.suffix[1:]}_n.tif"
        caplog.clear()
        with caplog.at_level(logging.INFO, logger="normaltools"):  # a note (info), not a warning
            convert_tiled(path, out, tile=(32, 32), border="wrap", **NUMPY)
        assert ("one worker reads the whole image" in caplog.text) == (parallelism == "none")
        assert_equal(tifffile.imread(out), nt.height_to_normal_map(nt.read_image(path), **NUMPY))


def test_refusals_come_before_any_work(tmp_path, rng):
    source = _tiled_tiff(tmp_path / "h.tif", rng.random((20, 20), dtype=np.float32))
    with pytest.raises(UsageError, match="writes .tif, .tiff or .zarr"):
        convert_tiled(source, tmp_path / "n.png")
    with pytest.raises(UsageError, match="multiple of 16"):
        convert_tiled(source, tmp_path / "n.tif", tile=(24, 32))
    with pytest.raises(UsageError, match="spectral filter is global"):
        convert_tiled(source, tmp_path / "n.tif", filter="spectral")
    with pytest.raises(UsageError, match="cannot store"):
        convert_tiled(source, tmp_path / "n.tif", bits="half")
    (tmp_path / "n.zarr").mkdir()
    with pytest.raises(UsageError, match="exists; add --overwrite"):
        convert_tiled(source, tmp_path / "n.zarr", overwrite=False)
    assert _folder(tmp_path) == ["h.tif", "n.zarr"] and not os.listdir(tmp_path / "n.zarr")


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2-exchange", "rename-aside"])
def test_a_zarr_output_replaces_an_old_one_whole(tmp_path, rng, monkeypatch, exchange):
    from normaltools.io import publish

    if not exchange:  # a system without RENAME_EXCHANGE: the old store is renamed aside, then removed
        real = publish._renameat2
        monkeypatch.setattr(
            publish,
            "_renameat2",
            lambda *a, flags=publish._RENAME_NOREPLACE, **k: (
                False if flags == publish._RENAME_EXCHANGE else real(*a, flags=flags, **k)
            ),
        )
    heights = rng.random((40, 33), dtype=np.float32)
    source = _tiled_tiff(tmp_path / "h.tif", heights, tile=(16, 16))
    old = tmp_path / "n.zarr"
    zarr.create_array(store=str(old), shape=(50, 50), chunks=(5, 5), dtype="u1")[:] = 7  # more chunks than new
    convert_tiled(source, old, tile=(32, 32), **NUMPY)
    written = zarr.open_array(str(old), mode="r")
    assert written.shape == (40, 33, 3) and written.chunks == (32, 32, 3)
    assert_equal(written[:], nt.height_to_normal_map(heights, **NUMPY))
    assert sum(len(files) for _, _, files in os.walk(old / "c")) == 4  # none of the old chunks is left
    assert _folder(tmp_path) == ["h.tif", "n.zarr"]


# --- on the cluster ---------------------------------------------------------------------------


def test_the_read_tasks_carry_a_path_not_pixels(tmp_path, rng):
    import cloudpickle

    heights = rng.integers(0, 65536, size=(256, 256), dtype=np.uint16)
    source = read_tiles(_tiled_tiff(tmp_path / "h.tif", heights, tile=(64, 64)), tile=64)
    graph = dict(source.array.__dask_graph__())
    assert len(graph) == 17  # the 16 tiles read, and the reader they share (a path and a shape)
    assert len(cloudpickle.dumps(graph)) < heights.nbytes / 50  # 128 KiB of pixels, no more than 2.6 KB


def test_the_client_window_reads_each_tile_once(tmp_path, rng, monkeypatch):
    """Rows of tiles are asked for two at a time; the rows of heights their halos need stay in the
    cluster meanwhile (wrap: the first and last rows too), so no tile is read twice."""
    import collections
    import logging

    from normaltools.dask import height_to_normal_map
    from normaltools.io import tiles

    reads = collections.Counter()
    real = tiles._RegionReader.__getitem__
    monkeypatch.setattr(
        tiles._RegionReader, "__getitem__", lambda self, key: reads.update([str(key)]) or real(self, key)
    )
    heights = rng.integers(0, 65536, size=(80, 64), dtype=np.uint16)
    source = read_tiles(_tiled_tiff(tmp_path / "h.tif", heights, tile=(16, 16)), tile=16).array
    normals = height_to_normal_map(source, **NUMPY)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None, silence_logs=logging.ERROR
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        tiles.write_tiled_tiff(tmp_path / "n.tif", normals, tile=(16, 16), client=client, ahead=2, sources=source)
    assert len(reads) == 20 and set(reads.values()) == {1}
    assert_equal(tifffile.imread(tmp_path / "n.tif"), nt.height_to_normal_map(heights, **NUMPY))


@pytest.mark.parametrize("border", ["wrap", "mirror"])
def test_on_worker_processes_both_outputs_are_bit_identical(client, tmp_path, rng, border):
    heights = rng.integers(0, 256, size=(150, 131, 3), dtype=np.uint8)
    source = tmp_path / "h.tif"
    tifffile.imwrite(source, heights, tile=(32, 32), compression="zlib", photometric="rgb", metadata=None)
    expected = nt.height_to_normal_map(heights, border=border, channel="g", alpha=True, **NUMPY)
    convert_tiled(
        source, tmp_path / "n.tif", client=client, tile=(48, 32), border=border, channel="g", alpha=True, **NUMPY
    )
    convert_tiled(
        source, tmp_path / "n.zarr", client=client, tile=(48, 32), border=border, channel="g", alpha=True, **NUMPY
    )
    assert_equal(tifffile.imread(tmp_path / "n.tif"), expected)
    assert_equal(zarr.open_array(str(tmp_path / "n.zarr"), mode="r")[:], expected)


def test_a_tile_that_fails_mid_way_publishes_nothing(client, tmp_path, rng):
    heights = rng.random((100, 90), dtype=np.float32)
    source = _tiled_tiff(tmp_path / "h.tif", heights, tile=(32, 32))
    with tifffile.TiffFile(source) as tiff:
        offset, count = tiff.pages[0].dataoffsets[5], tiff.pages[0].databytecounts[5]
    with open(source, "r+b") as file:  # tile (1, 2) of 4 x 3 no longer inflates
        file.seek(offset)
        file.write(bytes(count))
    before = source.read_bytes()
    for name in ("n.tif", "n.zarr"):
        with pytest.raises(ImageFileError, match=r"h\.tif: could not read rows 32\.\.64, columns 64\.\.90"):
            convert_tiled(source, tmp_path / name, client=client, tile=(32, 32), **NUMPY)
    assert _folder(tmp_path) == ["h.tif"] and source.read_bytes() == before
    # an existing output is left as it was
    old = tmp_path / "n.zarr"
    zarr.create_array(store=str(old), shape=(2, 2), chunks=(2, 2), dtype="u1")[:] = 7
    with pytest.raises(ImageFileError, match="could not read"):
        convert_tiled(source, old, client=client, tile=(32, 32), **NUMPY)
    assert_equal(zarr.open_array(str(old), mode="r")[:], np.full((2, 2), 7, np.uint8))
    assert _folder(tmp_path) == ["h.tif", "n.zarr"]


GEO_TAGS = [
    (33550, "d", 3, (30.0, 30.0, 0.0)),
    (33922, "d", 6, (0.0, 0.0, 0.0, 440720.0, 3751320.0, 0.0)),
    (34735, "H", 16, (1, 1, 0, 3, 1024, 0, 1, 1, 1025, 0, 1, 1, 3072, 0, 1, 32611)),
    (42113, "s", 0, "-9999"),
]


def test_geotiff_tags_are_kept_and_nodata_is_a_nonfinite_height(client, tmp_path, rng):
    heights = rng.random((70, 90), dtype=np.float32) * 500
    heights[10:13, 20:25] = -9999.0
    source = _tiled_tiff(tmp_path / "dem.tif", heights, extratags=[(*tag, False) for tag in GEO_TAGS])
    with pytest.raises(InvalidDataError, match="NaN or infinite"):
        convert_tiled(source, tmp_path / "n.tif", client=client, tile=(32, 32), strength=0.01, **NUMPY)
    assert _folder(tmp_path) == ["dem.tif"]
    convert_tiled(
        source, tmp_path / "n.tif", client=client, tile=(32, 32), strength=0.01, replace_nonfinite=0.0, bits=16, **NUMPY
    )
    expected = nt.height_to_normal_map(
        np.where(heights == -9999.0, 0, heights).astype(np.float32), strength=0.01, bits=16, **NUMPY
    )
    with tifffile.TiffFile(tmp_path / "n.tif") as written:
        assert_equal(written.pages[0].asarray(), expected)
        tags = written.pages[0].tags
        for code, _, _, value in GEO_TAGS:
            kept = tags[code].value
            assert (kept == value) if isinstance(value, str) else tuple(kept) == value, code


def test_cli_converts_one_image_by_tiles_on_the_scheduler(client, tmp_path, rng, capsys):
    from normaltools.cli.main import main

    heights = rng.integers(0, 65536, size=(90, 75), dtype=np.uint16)
    source = _tiled_tiff(tmp_path / "h.tif", heights)
    address = client.scheduler.address
    assert (
        main(
            [
                "height2normal",
                str(source),
                str(tmp_path / "n.tif"),
                "--scheduler",
                address,
                "--bits",
                "16",
                "--filter",
                "scharr",
                "--border",
                "clamp",
            ]
        )
        == 0
    )
    assert "by tiles on 2 workers" in capsys.readouterr().out
    assert_equal(
        tifffile.imread(tmp_path / "n.tif"), nt.height_to_normal_map(heights, bits=16, filter="scharr", border="clamp")
    )
    # a named OUT is kept without --overwrite; a broken input is one line, status 1, no output
    assert main(["height2normal", str(source), str(tmp_path / "n.tif"), "--scheduler", address]) == 2
    assert "exists; add --overwrite" in capsys.readouterr().err
    broken = tmp_path / "broken.tif"
    broken.write_bytes(b"II*\0not a tiff")
    assert main(["height2normal", str(broken), str(tmp_path / "b.zarr"), "--scheduler", address]) == 1
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and f"{broken}: not a readable image" in err
    assert _folder(tmp_path) == ["broken.tif", "h.tif", "n.tif"]
