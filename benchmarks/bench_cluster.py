"""One large image by tiles on a LocalCluster (issue 13): 1 and 2 worker processes, and the per-tile
costs that say how it scales past them.

    python benchmarks/bench_cluster.py                  # 8192² 16-bit tiled TIFF → 8-bit tiled TIFF
    python benchmarks/bench_cluster.py --size 16384 --repeat 1 --backend opencl

Runs, round-robin in one run (the machine is shared: read the ratios), best of ``--repeat``:
``convert_tiled`` on a LocalCluster of 1 worker process and of 2 (one thread each, loopback), and
the one-machine streaming conversion (``stream_height_to_normal_map``) of the same file as the
baseline. Then the costs of one tile, measured alone in this process on a sample of tiles: read
(open the file, read the region), compute (the kernel on the tile and its halo), encode (deflate,
as the workers do), fetch (a worker's encoded tile to the client over loopback), write (the
client's tifffile write of encoded bytes) and schedule (the scheduler thread's CPU time per tile
over a 4 × 4-tile conversion: the client's submissions, the scheduler's transitions and the
comms, all on the event loop of the client process in a LocalCluster). Read, compute and encode run in the workers, in parallel; fetch and
write are the client's, serial: with W worker threads the conversion takes at least
``tiles × max((read + compute + encode) / W, fetch + write, schedule)``, so it stops scaling near
``W = (read + compute + encode) / (fetch + write)`` (or the scheduler's ratio, if smaller), which
the last lines print.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_scale import _relief, interleaved_best  # noqa: E402


#: Worker processes of one thread on the loopback interface, without dashboards or INFO logs.
CLUSTER = dict(threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None,
               worker_dashboard_address=None, silence_logs=logging.ERROR)


def _write_input(path, size, tile):
    """A SIZE² uint16 relief as a deflate tiled TIFF, written a row of tiles at a time."""
    import tifffile

    rng = np.random.default_rng(13)

    def tiles():
        for r in range(0, size, tile):
            band = _relief(min(tile, size - r), size, rng, seed_row=r)
            for c in range(0, size, tile):
                yield band[:, c:c + tile]

    tifffile.imwrite(path, tiles(), shape=(size, size), dtype=np.uint16, tile=(tile, tile), compression="zlib",
                     photometric="minisblack", metadata=None)


def _per_tile(source, tile, backend, sample):
    """Milliseconds per tile of each step, the median over ``sample`` tiles along the diagonal."""
    import tifffile
    from distributed import Client, LocalCluster

    from normaltools.dask import convert_tiled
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
        block = array.blocks[i, j].compute(scheduler="synchronous")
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
            tifffile.imwrite(file, data=(encoded[k % len(encoded)] for k in range(count)),
                             shape=(tile * 8, tile * 8, 3), dtype=np.uint8, tile=(tile, tile), compression="zlib",
                             photometric="rgb", metadata=None)
            file.flush()
            os.fsync(file.fileno())
        costs["write"] = [(time.perf_counter() - started) / count]
    with LocalCluster(n_workers=1, **CLUSTER) as cluster, Client(cluster) as client:
        futures = client.scatter(encoded * 4)
        client.gather(futures[:2])  # connections open
        started = time.perf_counter()
        for future in futures:
            future.result()
        costs["fetch"] = [(time.perf_counter() - started) / len(futures)]
        del futures
        # the scheduler's share: its event loop's CPU time over a conversion of 4 × 4 tiles
        with tempfile.TemporaryDirectory() as folder:
            small = Path(folder) / "small.tif"
            _write_input(small, 4 * tile, tile)
            convert_tiled(small, Path(folder) / "warm.tif", client=client, tile=tile, backend=backend)
            before = client.run_on_scheduler(time.thread_time)
            convert_tiled(small, Path(folder) / "n.tif", client=client, tile=tile, backend=backend)
            costs["schedule"] = [(client.run_on_scheduler(time.thread_time) - before) / 16]
    from normaltools.dask import height_to_normal_map

    tasks = len(height_to_normal_map(read_tiles(source, tile=tile).array, backend=backend).__dask_graph__()) + \
        rows * cols  # and one encode per tile
    print(f"  {tasks / (rows * cols):.1f} tasks per tile")
    bytes_per_tile = np.mean([len(d) for d in encoded])
    return {name: float(np.median(values)) * 1e3 for name, values in costs.items()}, bytes_per_tile


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=8192)
    parser.add_argument("--tile", type=int, default=512)
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--backend", choices=("numpy", "opencl"), default="numpy",
                        help="the workers' backend (default numpy: one core per worker, so the per-tile "
                        "costs add up as the scaling argument says; PoCL spreads one kernel over every core)")
    parser.add_argument("--sample", type=int, default=12, help="tiles timed alone (default 12)")
    args = parser.parse_args()

    from distributed import Client, LocalCluster

    from normaltools.dask import convert_tiled
    from normaltools.stream import stream_height_to_normal_map

    with tempfile.TemporaryDirectory(dir=os.environ.get("TMPDIR")) as folder:
        folder = Path(folder)
        source = folder / "height.tif"
        _write_input(source, args.size, args.tile)
        tiles = (-(-args.size // args.tile)) ** 2
        print(f"{args.size}² uint16 tiled TIFF ({args.tile}² tiles, {tiles} of them, "
              f"{source.stat().st_size / 2**20:.0f} MiB) → 8-bit RGB tiled TIFF, backend {args.backend}; "
              f"load {os.getloadavg()[0]:.2f}")
        clusters = {n: LocalCluster(n_workers=n, **CLUSTER) for n in (1, 2)}
        clients = {n: Client(cluster) for n, cluster in clusters.items()}
        try:
            warm = folder / "warm.tif"  # the workers import normaltools once, before timing
            _write_input(warm, 2 * args.tile, args.tile)
            for client in clients.values():
                convert_tiled(warm, folder / "warm_n.tif", client=client, tile=args.tile, backend=args.backend)

            def on(n):
                return lambda: convert_tiled(source, folder / f"n{n}.tif", client=clients[n], tile=args.tile,
                                             backend=args.backend)

            contenders = {
                "stream, 1 process": lambda: stream_height_to_normal_map(source, folder / "s.tif",
                                                                         backend=args.backend),
                "tiles, 1 worker": on(1),
                "tiles, 2 workers": on(2),
            }
            best = interleaved_best(contenders, args.repeat)
        finally:
            for n in clients:
                clients[n].close()
                clusters[n].close()
        for name, ms in best.items():
            print(f"  {name:<20} {ms / 1e3:7.2f} s  {ms / tiles:6.1f} ms/tile  "
                  f"×{best['tiles, 1 worker'] / ms:.2f} of 1 worker")
        costs, encoded_bytes = _per_tile(source, args.tile, args.backend, args.sample)
        parallel = costs["read"] + costs["compute"] + costs["encode"]
        serial = costs["fetch"] + costs["write"]
        print("per tile, alone in this process (ms): " + ", ".join(f"{k} {v:.2f}" for k, v in costs.items())
              + f"; {encoded_bytes / 1024:.0f} KiB encoded")
        print(f"  workers' share (read + compute + encode) {parallel:.1f} ms, client's serial share (fetch + "
              f"write) {serial:.2f} ms: the client bounds the conversion from ≈ {parallel / serial:.0f} worker "
              f"threads on, at ≈ {tiles * serial / 1e3:.1f} s for this image; the scheduler's "
              f"{costs['schedule']:.2f} ms per tile (its own thread or machine) from ≈ "
              f"{parallel / costs['schedule']:.0f} on")
        print(f"  load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
