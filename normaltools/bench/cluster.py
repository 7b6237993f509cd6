"""One large image by tiles on a LocalCluster (issue 13): 1 and 2 worker processes against the
one-machine streaming conversion, and the per-tile costs that say how it scales past them.

Not part of the default run (it writes a large tiled TIFF and starts worker processes): name it,
``normaltools bench --only cluster``. Needs the ``[dask]`` extra (``distributed``). Options
(``Session.options``): ``size`` (default 8192, 1024 with --quick), ``tile`` (512, 256 with
--quick), ``repeat`` (2, 1 with --quick), ``backend`` (``numpy``, the default: one core per
worker, so the per-tile costs add up as the scaling argument says; ``opencl``: PoCL spreads one
kernel over every core) and ``sample`` (tiles timed alone, 12; 4 with --quick).

Timed round-robin: ``convert_tiled`` on a LocalCluster of 1 worker process and of 2 (one thread
each, loopback), and ``stream_height_to_normal_map`` of the same file as the baseline. Then the
costs of one tile (``figures["per_tile_ms"]``), measured alone in this process on a sample of
tiles: read (open the file, read the region), compute (the kernel on the tile and its halo),
encode (deflate, as the workers do), fetch (a worker's encoded tile to the client over
loopback), write (the client's tifffile write of encoded bytes) and schedule (the scheduler
thread's CPU time per tile over a 4 × 4-tile conversion: the client's submissions, the
scheduler's transitions and the comms, all on the event loop of the client process in a
LocalCluster). Read, compute and encode run in the workers, in parallel; fetch and write are the
client's, serial: with W worker threads the conversion takes at least
``tiles × max((read + compute + encode) / W, fetch + write, schedule)``, so it stops scaling
near ``W = (read + compute + encode) / (fetch + write)`` (or the scheduler's ratio, if smaller):
the headline's two "worker threads" figures.
"""

from __future__ import annotations

import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import harness
from .scale import relief

NAME = "cluster"
TITLE = "one image by tiles on a LocalCluster: 1 and 2 workers against streaming; per-tile costs"
IN_FULL_RUN = False

#: Worker processes of one thread on the loopback interface, without dashboards or INFO logs.
CLUSTER: dict[str, Any] = dict(
    threads_per_worker=1,
    processes=True,
    host="127.0.0.1",
    dashboard_address=None,
    worker_dashboard_address=None,
    silence_logs=logging.ERROR,
)


def write_input(path, size, tile):
    """A SIZE² uint16 relief as a deflate tiled TIFF, written a row of tiles at a time."""
    import tifffile

    rng = np.random.default_rng(13)

    def tiles():
        for r in range(0, size, tile):
            band = relief(min(tile, size - r), size, rng, seed_row=r)
            for c in range(0, size, tile):
                yield band[:, c : c + tile]

    tifffile.imwrite(
        path,
        tiles(),
        shape=(size, size),
        dtype=np.uint16,
        tile=(tile, tile),
        compression="zlib",
        photometric="minisblack",
        metadata=None,
    )


def per_tile(source, tile, backend, sample):
    """``(milliseconds per tile of each step, tasks per tile, encoded bytes per tile)``: the
    median over ``sample`` tiles spread over the image."""
    import tifffile
    from distributed import Client, LocalCluster

    from normaltools import dask as nt_dask
    from normaltools.height import filter_radius, height_band_to_normal_map
    from normaltools.io.tiles import encode_tile, read_tiles

    array = read_tiles(source, tile=tile).array
    rows, cols = array.numblocks
    picks = [(i % rows, (3 * i) % cols) for i in range(sample)]
    radius = filter_radius("sobel3")
    costs = {"read": [], "compute": [], "encode": [], "write": []}
    encoded = []
    for i, j in picks:
        started = time.perf_counter()
        # pyright finds no Array.blocks in dask (a property there, reported unknown)
        block = array.blocks[i, j].compute(scheduler="synchronous")  # pyright: ignore[reportAttributeAccessIssue]
        costs["read"].append(time.perf_counter() - started)
        padded = np.pad(block, radius, mode="wrap")  # a halo of the tile's size, not its neighbours'
        started = time.perf_counter()
        normals = height_band_to_normal_map(padded, halo=radius, border="clamp", backend=backend)[:, radius:-radius]
        costs["compute"].append(time.perf_counter() - started)
        started = time.perf_counter()
        data, _ = encode_tile(normals, tile, tile, False)
        costs["encode"].append(time.perf_counter() - started)
        encoded.append(data)
    with tempfile.TemporaryDirectory() as folder:  # the client's write: pre-encoded bytes, many tiles
        count = 64
        started = time.perf_counter()
        with open(Path(folder) / "w.tif", "wb") as file:
            tifffile.imwrite(
                file,
                data=(encoded[k % len(encoded)] for k in range(count)),
                shape=(tile * 8, tile * 8, 3),
                dtype=np.uint8,
                tile=(tile, tile),
                compression="zlib",
                photometric="rgb",
                metadata=None,
            )
            file.flush()
            os.fsync(file.fileno())
        costs["write"] = [(time.perf_counter() - started) / count]
    # distributed types Client's calls as maybe an asynchronous client's coroutines; this one is
    # synchronous (the four ignores below)
    with LocalCluster(n_workers=1, **CLUSTER) as cluster, Client(cluster) as client:
        futures = client.scatter(encoded * 4)
        client.gather(futures[:2])  # connections open  # pyright: ignore[reportIndexIssue]
        started = time.perf_counter()
        for future in futures:  # pyright: ignore[reportGeneralTypeIssues]
            future.result()
        costs["fetch"] = [(time.perf_counter() - started) / len(futures)]  # pyright: ignore[reportArgumentType]
        del futures
        # the scheduler's share: its event loop's CPU time over a conversion of 4 × 4 tiles
        with tempfile.TemporaryDirectory() as folder:
            small = Path(folder) / "small.tif"
            write_input(small, 4 * tile, tile)
            nt_dask.convert_tiled(small, Path(folder) / "warm.tif", client=client, tile=tile, backend=backend)
            before = client.run_on_scheduler(time.thread_time)
            nt_dask.convert_tiled(small, Path(folder) / "n.tif", client=client, tile=tile, backend=backend)
            costs["schedule"] = [(client.run_on_scheduler(time.thread_time) - before) / 16]  # pyright: ignore[reportOperatorIssue]
    graph = nt_dask.height_to_normal_map(read_tiles(source, tile=tile).array, backend=backend).__dask_graph__()
    tasks = (len(graph) + rows * cols) / (rows * cols)  # and one encode per tile
    return (
        {name: float(np.median(values)) * 1e3 for name, values in costs.items()},
        tasks,
        float(np.mean([len(d) for d in encoded])),
    )


def run(session) -> harness.Result:
    result = harness.Result(TITLE)
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        result.skipped["LocalCluster"] = "distributed is not installed (pip install 'normaltools[dask]')"
        return result
    from normaltools.dask import convert_tiled
    from normaltools.stream import stream_height_to_normal_map

    size = int(session.options.get("size", session.pick(1024, 8192)))
    tile = int(session.options.get("tile", session.pick(256, 512)))
    repeats = int(session.options.get("repeat", session.pick(1, 2)))
    backend = str(session.options.get("backend", "numpy"))
    sample = int(session.options.get("sample", session.pick(4, 12)))
    tiles = (-(-size // tile)) ** 2
    result.figures.update(
        {"size": size, "tile": tile, "tiles": tiles, "backend": backend, "load_average_before": os.getloadavg()[0]}
    )
    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
        folder = Path(folder)
        source = folder / "height.tif"
        write_input(source, size, tile)
        result.figures["input_bytes"] = source.stat().st_size
        clusters = {n: LocalCluster(n_workers=n, **CLUSTER) for n in (1, 2)}
        clients = {n: Client(cluster) for n, cluster in clusters.items()}
        try:
            warm = folder / "warm.tif"  # the workers import normaltools once, before timing
            write_input(warm, 2 * tile, tile)
            for client in clients.values():
                convert_tiled(warm, folder / "warm_n.tif", client=client, tile=tile, backend=backend)

            def on(n):
                return lambda: convert_tiled(
                    source, folder / f"n{n}.tif", client=clients[n], tile=tile, backend=backend
                )

            contenders = {
                "stream, 1 process": lambda: stream_height_to_normal_map(source, folder / "s.tif", backend=backend),
                "tiles, 1 worker": on(1),
                "tiles, 2 workers": on(2),
            }
            result.add_timings(
                harness.interleaved(contenders, repeats=repeats, warmup=0, step=session.tick), work=tiles, unit="tiles"
            )
        finally:
            for n in clients:
                clients[n].close()
                clusters[n].close()
        one = result.timings["tiles, 1 worker"].median
        result.headline_ratio("tiles: 2 workers' speed-up over 1", one / result.timings["tiles, 2 workers"].median)
        result.headline_ratio("tiles, 1 worker / stream, 1 process", one / result.timings["stream, 1 process"].median)
        costs, tasks, encoded = per_tile(source, tile, backend, sample)
        session.tick()
    parallel = costs["read"] + costs["compute"] + costs["encode"]
    serial = costs["fetch"] + costs["write"]
    result.figures.update(
        {
            "per_tile_ms": costs,
            "tasks_per_tile": tasks,
            "encoded_bytes_per_tile": encoded,
            "workers_share_ms": parallel,
            "client_serial_share_ms": serial,
            "client_bound_s": tiles * serial / 1e3,
            "load_average_after": os.getloadavg()[0],
        }
    )
    result.headline_ratio("worker threads from which the client's fetch + write bound it", parallel / serial, "")
    result.headline_ratio("worker threads from which the scheduler bounds it", parallel / costs["schedule"], "")
    return result
