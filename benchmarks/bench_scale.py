"""Throughput and scale (issue 13): a thin caller of ``normaltools bench --only scale`` (and
``end_to_end``).

    python benchmarks/bench_scale.py --library            # 4096² float32 → RGBA8: kernel, call, call with out=
    python benchmarks/bench_scale.py --batch              # 6 × 2048² 16-bit PNG: --jobs 1, --jobs 2, xargs -P2
    python benchmarks/bench_scale.py --png                # PNG writers on grainy, smooth, brick maps: time, size
    python benchmarks/bench_scale.py --end-to-end         # 4096² 16-bit PNG → 8-bit PNG vs oiiotool in.png -o out.png
    python benchmarks/bench_scale.py --stream 32768       # SIZE² 16-bit TIFF and PNG, streamed: time, peak memory

Each flag is a part of the ``scale`` workload (``--set scale.parts=library,batch,png``;
``--stream SIZE`` is ``--set scale.stream=SIZE``), ``--end-to-end`` the ``end_to_end`` workload;
no flag: ``--library``. ``--size``, ``--repeat``, ``--png-level`` (the stream's, default 1) and
``--folder`` (the stream's inputs, kept) become ``--set scale.size=...``, ``scale.repeat``,
``scale.stream_png_level``, ``scale.folder`` (and ``end_to_end.size``, ``end_to_end.repeat``);
``--quick`` is the suite's (smaller sizes; the stream's first three runs). Other arguments
(``--out``, ``--compare``, ``--no-charts``, ``--backend``) are the command's. The measuring lives
in ``normaltools/bench/scale.py`` and ``end_to_end.py``.
"""

import argparse
import sys

from normaltools.cli.main import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for part in ("library", "batch", "png"):
        parser.add_argument(f"--{part}", action="store_true")
    parser.add_argument("--end-to-end", action="store_true")
    parser.add_argument("--stream", type=int, metavar="SIZE")
    parser.add_argument("--png-level", type=int)
    parser.add_argument("--folder")
    parser.add_argument("--size", type=int)
    parser.add_argument("--repeat", type=int)
    args, rest = parser.parse_known_args()
    parts = [part for part in ("library", "batch", "png") if getattr(args, part)]
    if not (parts or args.stream or args.end_to_end):
        parts = ["library"]
    settings, only = [], []
    if parts or args.stream:
        only.append("scale")
        settings.append(f"scale.parts={','.join(parts + ['stream'] * bool(args.stream))}")
        for key, value in (
            ("stream", args.stream),
            ("stream_png_level", args.png_level),
            ("folder", args.folder),
            ("size", args.size),
            ("repeat", args.repeat),
        ):
            if value is not None:
                settings.append(f"scale.{key}={value}")
    if args.end_to_end:
        only.append("end_to_end")
        for key, value in (("size", args.size), ("repeat", args.repeat)):
            if value is not None:
                settings.append(f"end_to_end.{key}={value}")
    sys.exit(main(["bench", "--only", *only, *(item for setting in settings for item in ("--set", setting)), *rest]))
