"""``normaltools height2normal``: height maps → tangent-space normal maps.

One input and an optional output name, or a batch (several inputs, or folders) with ``--out-dir``;
a folder contributes the images in it, except names ending in ``_normal`` (earlier outputs).
Outputs default to ``<name>_normal.png`` (8/16 bits) or ``<name>_normal.exr`` (half/float) next to
each input. Every failed file is reported on a line of its own and the rest still convert.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

from normaltools.choices import BACKENDS, BITS, BORDERS, CHANNELS, ENCODINGS, FILTERS, Y_CONVENTIONS
from normaltools.native import one_line

from .options import add_strict_option, positive_int
from .texture_output import add_texture_options, is_texture_path, resolve_texture_args, write_texture_output

SUFFIX = "_normal"


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "height2normal",
        help="convert height maps to tangent-space normal maps",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools height2normal brick.png                 # writes brick_normal.png\n"
        "  normaltools height2normal rock.exr rock_n.png --strength 4 --filter sobel5\n"
        "  normaltools height2normal heights/ --out-dir normals/ --y directx --bits 16\n"
        "  normaltools height2normal brick.png brick.dds --mips          # BC5, full mip chain",
    )
    parser.add_argument(
        "paths",
        nargs="+",
        metavar="IN [OUT]",
        help="input height map(s) or folders; with one input, an optional output name",
    )
    parser.add_argument(
        "--out-dir", metavar="DIR", help="write every output into DIR (batches); a missing DIR is created"
    )
    parser.add_argument(
        "--keep-extension",
        action="store_true",
        help="put the input's extension in default output names (NAME_EXT_normal.*: "
        "good.png and good.jpg become good_png_normal.png and good_jpg_normal.png)",
    )
    parser.add_argument(
        "--strength",
        type=float,
        default=None,
        metavar="S",
        help="height of the full range [0, 1] in texels (default 8)",
    )
    parser.add_argument("--filter", choices=tuple(FILTERS), default="sobel3", help="derivative filter (default sobel3)")
    parser.add_argument(
        "--border",
        choices=tuple(BORDERS),
        default="wrap",
        help="what filters read past the edge (default wrap: tileable)",
    )
    parser.add_argument(
        "--y", choices=tuple(Y_CONVENTIONS), default="opengl", help="green up (opengl, default) or down (directx)"
    )
    parser.add_argument("--bits", choices=tuple(BITS), default=None, help="storage (default 8)")
    parser.add_argument(
        "--encoding",
        choices=tuple(ENCODINGS),
        default=None,
        help="rgb (default), xy (two channels, z rebuilt) or oct (octahedral); "
        "two-channel encodings are written as R, G with B = 0",
    )
    parser.add_argument(
        "--channel",
        choices=tuple(CHANNELS),
        default="luminance",
        help="which channel of a colour image is the height (default luminance)",
    )
    parser.add_argument("--invert-height", action="store_true", help="treat dark as high")
    parser.add_argument(
        "--replace-nonfinite",
        type=float,
        default=None,
        metavar="VALUE",
        help="replace NaN/infinite heights by VALUE instead of failing",
    )
    parser.add_argument(
        "--backend", choices=BACKENDS, default=None, help="compute backend (default auto: OpenCL, else NumPy)"
    )
    parser.add_argument(
        "--max-pixels",
        type=positive_int,
        default=None,
        metavar="N",
        help="refuse inputs of more than N pixels (default: what the memory "
        "available holds, or $NORMALTOOLS_MAX_PIXELS)",
    )
    parser.add_argument(
        "--png-level",
        type=int,
        choices=range(10),
        default=None,
        metavar="0-9",
        help="zlib level of PNG outputs, 0 (stored) to 9 (default 4; 1 encodes ≈ 1.5-1.8× "
        "faster for files 1.4-1.8× as large, 9 the smallest files, slowly; docs/scale.md)",
    )
    parser.add_argument(
        "--stream",
        action="store_true",
        help="convert by bands of rows, never holding the image (automatic, unless "
        "--max-pixels or $NORMALTOOLS_MAX_PIXELS is set, for images above 8192² pixels "
        "or above what memory holds; always for GeoTIFFs, whose georeferencing a TIFF "
        "output keeps and whose nodata counts as non-finite)",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing OUT named on the command line (default outputs, NAME_normal.*, are always replaced)",
    )
    parser.add_argument(
        "--jobs",
        "-j",
        type=positive_int,
        default=None,
        metavar="N",
        help="convert N files at a time (default: the number of cores); reading, "
        "computing and writing of different files overlap, and at most N images "
        "are in memory at once",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="send the files to the workers of a dask.distributed scheduler "
        "(tcp://host:8786; local:N starts N local worker processes; the [dask] "
        "extra; the workers must see the same paths); one image with a .tif or "
        ".zarr OUT goes by tiles: each worker reads, computes and encodes its own",
    )
    parser.add_argument("-q", "--quiet", action="store_true", help="print only errors")
    add_strict_option(parser)
    add_texture_options(parser)  # OUT.dds / OUT.ktx2: --format, --mips, --quality, roughness
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from normaltools import runtime
    from normaltools.codec import check_encoding
    from normaltools.height import HeightOptions
    from normaltools.height_files import converts_by_tiles
    from normaltools.height_filters import is_global_filter
    from normaltools.io import max_image_pixels
    from normaltools.kinds import check_normal_map_output

    typed_encoding, typed_bits = args.encoding, args.bits  # a texture format must agree with these
    args.encoding, args.bits = args.encoding or "rgb", args.bits or "8"
    bits = BITS[args.bits]
    # Usage errors are found once, before the first file, not once per file of a batch:
    # $NORMALTOOLS_BACKEND too (and a missing device for --backend opencl), $NORMALTOOLS_MAX_PIXELS.
    backend = runtime.backend_name(args.backend)
    if args.max_pixels is None:
        max_image_pixels()
    check_encoding(args.encoding, bits)
    if args.stream and is_global_filter(args.filter):
        from normaltools.errors import UsageError

        raise UsageError(
            "--stream: the spectral filter is global (an FFT of the whole image) and "
            "cannot stream; choose a local filter"
        )
    args.height_options = HeightOptions(
        filter=args.filter,
        border=args.border,
        y=args.y,
        channel=args.channel,
        invert_height=args.invert_height,
        replace_nonfinite=args.replace_nonfinite,
        **({} if args.strength is None else {"strength": args.strength}),
    )
    if args.jobs is None:
        args.jobs = runtime.core_count()
    jobs = _plan(args, bits)
    for _, target in jobs:  # a lossy normal map is said (or refused) before anything is read
        check_normal_map_output(target, strict=args.strict)
    resolve_texture_args(
        args,
        jobs[0][1],
        explicit_encoding=typed_encoding,
        explicit_bits=typed_bits,
        inputs=[source for source, _ in jobs],
        batch=len(jobs) > 1,
    )
    explicit = len(args.paths) == 2  # OUT named on the command line, not NAME_normal.*
    tiled = len(jobs) == 1 and converts_by_tiles(*jobs[0], filter=args.filter, distributed=args.scheduler is not None)
    if backend == "opencl" or tiled or len(jobs) > 1 or args.out_dir or args.scheduler:
        runtime.resolve_backend(args.backend)  # a missing device is a usage error, before any file
    elif backend == "auto":  # one file: PoCL starts while its input decodes (or falls back then)
        runtime.prepare_default_queue()
    if tiled:
        return _run_tiled(*jobs[0], args=args, bits=bits, explicit=explicit)
    if args.out_dir and not os.path.isdir(args.out_dir):  # made once the whole run checked out
        os.makedirs(args.out_dir)
        if not args.quiet:
            print(f"created the folder {args.out_dir}")
    if len(jobs) > 1 or args.out_dir or args.scheduler:
        return _run_batch(args, jobs, bits)
    source, target = jobs[0]
    started = time.perf_counter()
    shape = _convert(source, target, args, bits, explicit=explicit)
    if not args.quiet:
        print(
            f"{source} → {target} ({shape[1]}×{shape[0]}, {_describe(args, bits)}, "
            f"{time.perf_counter() - started:.2f} s)"
        )
    return 0


def _run_tiled(source, target, args, bits, *, explicit):
    """One image by tiles, on the workers of --scheduler (or this process's threads)."""
    import os

    from normaltools.height_files import convert_height_file

    started = time.perf_counter()
    client = _cluster(args.scheduler) if args.scheduler is not None else None
    workers = 0  # counted before the client closes
    try:
        shape = convert_height_file(
            source,
            target,
            options=args.height_options,
            encoding=args.encoding,
            bits=bits,
            mode="tiles",
            client=client,
            max_pixels=args.max_pixels,
            backend=args.backend,
            overwrite=args.overwrite or not explicit,
            strict=args.strict,
        ).shape
    finally:
        if client is not None:
            # typed as an asynchronous client's coroutine too; this client is synchronous
            workers = len(client.nthreads())  # pyright: ignore[reportArgumentType]
            client.close()
    if not args.quiet:
        where = (
            f"by tiles on {workers} worker{'s' * (workers != 1)}"
            if client is not None
            else f"by tiles on {os.cpu_count() or 1} threads"
        )
        print(
            f"{source} → {target} ({shape[1]}×{shape[0]}, {_describe(args, bits)}, {where}, "
            f"{time.perf_counter() - started:.2f} s)"
        )
    return 0


def _run_batch(args, jobs, bits) -> int:
    """Convert every file; with --jobs N, N files at a time in threads (read, compute and write of
    different files overlap; at most N images are in memory), with --scheduler on dask workers.
    Per-file errors, the progress bar and the summary are the same whichever runs the files;
    error lines come in the order of the inputs."""
    progress = None
    if sys.stderr.isatty() and not args.quiet and len(jobs) > 1:
        from tqdm import tqdm

        progress = tqdm(total=len(jobs), unit="file", file=sys.stderr, leave=False)
    from normaltools.native import exclusive_stderr

    failures = 0
    started = time.perf_counter()
    with _log_records_uncaptured():
        for message in _results(args, jobs, bits):
            # other threads may be reading files, which captures standard error: print between
            # their captures, not into them
            with exclusive_stderr():
                if message is not None:
                    failures += 1
                    if progress is not None:
                        progress.write(message, file=sys.stderr)
                    else:
                        print(message, file=sys.stderr)
                if progress is not None:
                    progress.update()
    if progress is not None:
        progress.close()
    if not args.quiet or failures:
        done = len(jobs) - failures
        print(
            f"converted {done} of {len(jobs)} files"
            + (f" ({failures} failed)" if failures else "")
            + f" in {time.perf_counter() - started:.1f} s ({_describe(args, bits)})",
            file=sys.stderr if failures else sys.stdout,
        )
    return 1 if failures else 0


def _log_records_uncaptured():
    """For the batch: the library's log records (a warning about replaced heights) go to
    standard error between other threads' captures of it, as ``exclusive_stderr`` lines do."""
    import contextlib

    from normaltools.native import exclusive_stderr

    class Handler(logging.StreamHandler):
        def emit(self, record):
            with exclusive_stderr():
                super().emit(record)

    logger = logging.getLogger("normaltools")
    if logger.handlers:  # the caller configured logging: leave it as it is
        return contextlib.nullcontext()
    handler = Handler(sys.stderr)
    handler.setLevel(logging.WARNING)

    @contextlib.contextmanager
    def installed():
        logger.addHandler(handler)
        try:
            yield
        finally:
            logger.removeHandler(handler)

    return installed()


def _results(args, jobs, bits):
    """Each file's error line (None: converted), in the order of ``jobs``, as soon as known."""
    workers = getattr(args, "jobs", None) or 1
    scheduler = getattr(args, "scheduler", None)
    if scheduler is None and (workers == 1 or len(jobs) == 1):
        for source, target in jobs:
            yield _convert_one(source, target, args, bits)
        return
    import queue as queue_module

    executor: Any  # a distributed Client (submit(pure=), close()) or a ThreadPoolExecutor
    if scheduler is not None:
        executor, release = _cluster(scheduler), None
        workers = max(workers, len(jobs))  # the scheduler spreads them; its workers bound memory
    else:
        from concurrent.futures import ThreadPoolExecutor

        executor = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="height2normal")
        release = executor
    finished = queue_module.Queue()
    futures, reported, submitted = {}, 0, 0
    try:

        def submit():
            nonlocal submitted
            source, target = jobs[submitted]
            future = (
                executor.submit(_convert_one, source, target, args, bits, pure=False)
                if scheduler is not None
                else executor.submit(_convert_one, source, target, args, bits)
            )
            index = submitted
            future.add_done_callback(lambda _, index=index: finished.put(index))
            futures[index] = future
            submitted += 1

        while submitted < min(workers, len(jobs)):
            submit()
        while reported < len(jobs):
            finished.get()  # one more file is done
            if submitted < len(jobs):
                submit()  # a file done, the next one starts: at most `workers` in flight
            while reported in futures and futures[reported].done():
                future = futures.pop(reported)
                yield _outcome(future, jobs[reported][0], args)
                reported += 1
    finally:
        for future in futures.values():
            future.cancel()
        if release is not None:
            release.shutdown(wait=True, cancel_futures=True)
        elif scheduler is not None:
            executor.close()


def _outcome(future, source, args):
    """The error line of a finished conversion (re-raising only with --debug)."""
    error = future.exception()
    if error is None:
        return future.result()
    if getattr(args, "debug", False):
        raise error
    return (
        f"normaltools height2normal: internal error: {source}: {type(error).__name__}: "
        f"{one_line(error)} (rerun with --debug for the traceback)"
    )


def _convert_one(source, target, args, bits):
    """Convert one file of a batch: None, or its error line. One bad file never stops a batch:
    whatever goes wrong with one file becomes its line (--debug: a bug's traceback instead)."""
    from normaltools.errors import NormaltoolsError

    try:
        _convert(source, target, args, bits)
    except NormaltoolsError as error:
        return f"normaltools height2normal: error: {error}"
    except Exception as error:  # a bug met on this file: say so, go on with the others
        if getattr(args, "debug", False):
            raise
        return (
            f"normaltools height2normal: internal error: {source}: {type(error).__name__}: "
            f"{one_line(error)} (rerun with --debug for the traceback)"
        )
    return None


#: Seconds to wait for the scheduler of --scheduler before calling it unreachable.
SCHEDULER_TIMEOUT_S = 10


def _cluster(address):
    """A dask.distributed client of the scheduler at ``address``, or of a cluster of local worker
    processes started here for ``local`` / ``local:N`` (the [dask] extra)."""
    from normaltools import runtime
    from normaltools.errors import UsageError

    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise UsageError("--scheduler needs dask.distributed: pip install 'normaltools[dask]'") from None
    if address == "local" or address.startswith("local:"):
        count = address.partition(":")[2] or str(runtime.core_count())
        if not count.isdigit() or int(count) <= 0:
            raise UsageError(f"--scheduler {address}: give local or local:N with N workers (N > 0)")
        # Worker processes (started by spawning, so no OpenCL state is forked), one thread each
        # (the kernels use every core of the process), on the loopback interface only.
        # Their log lines stay below critical: a task's failure ("Compute Failed" and its
        # traceback, logged as an error by the worker) comes back to this process and is the one
        # line the command prints, and a tile cancelled after another failed is no news.
        cluster = LocalCluster(
            n_workers=int(count),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,  # pyright: ignore[reportArgumentType] (None: no dashboard)
            silence_logs=logging.CRITICAL,
        )
        # Not the process's default scheduler: every computation is handed this client, and a
        # default left set (a close that had not finished) sent the next plain dask.compute of
        # the process to a closed cluster ("no Client active").
        client = Client(cluster, set_as_default=False)
        # closing the client closes its local cluster too
        client.close = lambda close=client.close: (close(), cluster.close())  # pyright: ignore[reportAttributeAccessIssue, reportCallIssue]
        return client
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as error:
        raise UsageError(f"--scheduler {address}: cannot reach the scheduler ({one_line(error)})") from None
    except ValueError as error:  # not an address at all ("missing port number")
        raise UsageError(
            f"--scheduler {address}: not a scheduler address ({one_line(error)}); give "
            "HOST:PORT, tcp://HOST:PORT, local or local:N"
        ) from None


def _plan(args, bits):
    """(input, output) pairs, checked for usage errors before anything is read or written."""
    from normaltools.errors import UsageError
    from normaltools.io import READABLE_EXTENSIONS, is_temporary_name, same_file
    from normaltools.io.tiles import is_zarr_store

    paths = [Path(p) for p in args.paths]
    explicit_output = None
    if args.out_dir is None:
        if len(paths) > 2 or any(p.is_dir() and not is_zarr_store(p) for p in paths):
            raise UsageError("to convert several files or a folder, name the output folder with --out-dir DIR")
        if len(paths) == 2:
            explicit_output = paths.pop()
            if explicit_output.suffix == "":
                raise UsageError(f"{explicit_output}: give the output an extension (.png, .tif, .exr, ...)")
            if (
                (explicit_output.is_file() or is_zarr_store(explicit_output))
                and not args.overwrite
                and not same_file(explicit_output, paths[0])
            ):
                raise UsageError(
                    f"{explicit_output} exists; add --overwrite to replace it (to convert "
                    "both files, use --out-dir DIR)"
                )
    out_dir = Path(args.out_dir) if args.out_dir else None
    if out_dir is not None and os.path.lexists(out_dir) and not out_dir.is_dir():
        raise UsageError(f"--out-dir {out_dir}: not a folder")
    inputs = []
    for path in paths:
        if path.is_dir() and not is_zarr_store(path):
            # Hidden files (and the temporaries of an interrupted write, hidden too) are not inputs.
            found = sorted(
                p
                for p in path.iterdir()
                if p.is_file()
                and not p.name.startswith(".")
                and not is_temporary_name(p.name)
                and p.suffix.lower() in READABLE_EXTENSIONS
                and not p.stem.endswith(SUFFIX)
            )
            if not found:
                raise UsageError(f"{path}: no height maps in this folder ({', '.join(READABLE_EXTENSIONS)})")
            inputs.extend(found)
        else:
            inputs.append(path)
    extension = ".dds" if args.format else (".png" if bits in (8, 16) else ".exr")
    jobs = []
    for source in inputs:
        if explicit_output is not None:
            target = explicit_output
        else:
            own = ".zarr" if is_zarr_store(source) and not args.format else extension  # a store → a store
            target = (out_dir or source.parent) / _default_name(source, own, args.keep_extension)
        jobs.append((source, target))
    _check_distinct(jobs, args.keep_extension)
    sources = [source for source, _ in jobs]
    for _, target in jobs:  # no output may replace any input of the run, not only its own
        for source in sources:
            if same_file(target, source):
                raise UsageError(
                    f"{target}: the output would overwrite the input {source}; choose another name or --out-dir"
                )
    return jobs


def _default_name(source, extension, keep_extension) -> str:
    """NAME_normal.EXT, or NAME_SRCEXT_normal.EXT with --keep-extension."""
    kept = f"_{source.suffix[1:].lower()}" if keep_extension and source.suffix else ""
    return f"{source.stem}{kept}{SUFFIX}{extension}"


def _check_distinct(jobs, keep_extension) -> None:
    """Every input given once, and no two inputs writing one output: each message names both."""
    import os

    from normaltools.errors import UsageError

    seen_sources, seen_targets = {}, {}
    for source, target in jobs:
        key = os.path.realpath(source)
        if key in seen_sources:
            raise UsageError(f"{source} is given twice (also as {seen_sources[key]}); name each input once")
        seen_sources[key] = source
        output = os.path.realpath(target)
        if output in seen_targets:
            other = seen_targets[output]
            advice = (
                "convert them into different --out-dir folders"
                if keep_extension or other.suffix.lower() == source.suffix.lower()
                else "add --keep-extension (NAME_EXT_normal.*) or convert them into different --out-dir folders"
            )
            raise UsageError(f"{other} and {source} would both write {target}; {advice}")
        seen_targets[output] = source


def _convert(source, target, args, bits, *, explicit=False):
    """Convert one file, whole or by bands as the library decides (a batch's files never go by
    tiles); a GPU texture is written from the float normals."""
    from normaltools.height_files import conversion_mode, convert_height_file, file_errors

    mode = conversion_mode(
        source,
        target,
        filter=args.filter,
        stream=getattr(args, "stream", False),
        max_pixels=args.max_pixels,
        tiles=False,
    )
    # A named OUT is replaced only with --overwrite, checked again when publishing (a file that
    # appeared meanwhile is kept); default names (NAME_normal.*) are replaced, as documented.
    overwrite = args.overwrite or not explicit
    if mode == "whole" and is_texture_path(target):
        with file_errors(source):
            return _write_texture(source, target, args, overwrite=overwrite)
    return convert_height_file(
        source,
        target,
        options=args.height_options,
        encoding=args.encoding,
        bits=bits,
        mode=mode,
        max_pixels=args.max_pixels,
        attributes=_writer_settings(args, target),
        overwrite=overwrite,
        strict=getattr(args, "strict", False),
        backend=args.backend,
    ).shape


def _write_texture(source, target, args, *, overwrite):
    """GPU texture: float normals → mips → blocks (cli/texture_output.py)."""
    from normaltools import height_to_normal, read_image
    from normaltools.errors import NormaltoolsError
    from normaltools.io import check_output_path
    from normaltools.kinds import check_kind

    check_output_path(target, inputs=[source], dtype=None)
    image = read_image(source, max_pixels=args.max_pixels)
    check_kind(image, "height", name=source, strict=getattr(args, "strict", False))
    try:
        normals = height_to_normal(image, backend=args.backend, **args.height_options.keywords())
    except NormaltoolsError as error:
        raise type(error)(f"{source}: {error}") from None
    write_texture_output(
        normals, target, args, border=args.border, inputs=[source], backend=args.backend, overwrite=overwrite
    )
    return normals.shape


def _writer_settings(args, target):
    """Writer attributes the options ask for (--png-level), or None."""
    level = getattr(args, "png_level", None)
    if level is None or Path(target).suffix.lower() != ".png":
        return None
    return {"png:compressionLevel": level}


def _describe(args, bits):
    from normaltools.height import DEFAULT_STRENGTH

    strength = DEFAULT_STRENGTH if args.strength is None else args.strength
    storage = f"{bits}-bit" if bits in (8, 16) else bits
    if getattr(args, "format", None):
        return f"{args.format}{', mips' if args.mips else ''}, {args.filter}, {args.border}, {args.y}, strength {strength:g}"
    return f"{args.encoding} {storage}, {args.filter}, {args.border}, {args.y}, strength {strength:g}"
