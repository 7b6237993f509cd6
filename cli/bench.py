"""``normaltools bench``: speed against accuracy for every capability, measured on this machine.

Runs the benchmark suite (``normaltools.bench``), prints each workload as a table, and writes
DIR/bench.json (every figure, with the machine it ran on) and the charts as PNG and SVG (error on
one axis, throughput on the other, the Pareto front drawn, the default marked). Ratios measured
in one interleaved run are the claim; absolute times depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import sys
from contextlib import contextmanager
from pathlib import Path

from normaltools.choices import BACKENDS, BENCH_WORKLOADS

WORKLOAD_NAMES = BENCH_WORKLOADS
DEFAULT_OUT = "normaltools-bench"
DOCUMENT_NAME = "bench.json"


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "bench",
        help="measure speed against accuracy; write JSON and charts",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools bench --quick                    # about a minute; ./normaltools-bench/\n"
        "  normaltools bench --out docs/images          # the full run: regenerates the docs' charts\n"
        "  normaltools bench --only height cubemap --compare old/bench.json\n"
        "  normaltools bench --only end_to_end          # the CLI against oiiotool (not in the full run)",
    )
    parser.add_argument("--quick", action="store_true", help="smaller sizes and fewer repeats (about a minute)")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=WORKLOAD_NAMES,
        metavar="NAME",
        help=f"run only these workloads ({', '.join(WORKLOAD_NAMES)})",
    )
    parser.add_argument(
        "--out",
        metavar="DIR",
        default=DEFAULT_OUT,
        help=f"folder for {DOCUMENT_NAME} and the charts, replaced on each run (default ./{DEFAULT_OUT})",
    )
    parser.add_argument("--compare", metavar="OLD.json", help="print what got faster or slower than OLD.json")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="NAME.KEY=VALUE",
        help="a workload's own setting, e.g. height.size=4096 or end_to_end.memory_size=0 "
        "(each workload module's docstring lists its keys)",
    )
    parser.add_argument("--no-charts", dest="charts", action="store_false", help="write the JSON only")
    parser.add_argument(
        "--backend",
        choices=BACKENDS,
        default="auto",
        help="numpy: time the NumPy paths only (default auto: OpenCL when a device exists)",
    )
    parser.set_defaults(run=run)
    return parser


def _progress_factory():
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    @contextmanager
    def progress(name, title):
        bar = tqdm(desc=name, unit="step", file=sys.stderr, leave=False)
        try:
            yield bar.update
        finally:
            bar.close()

    return progress


def _number(value, digits=3):
    if value is None:
        return ""
    return f"{value:.{digits}g}"


def print_workload(name, workload, out=None):
    out = out or sys.stdout
    print(f"\n## {name}: {workload['title']} ({workload['seconds']:.1f} s)", file=out)
    timings = workload["timings"]
    if timings:
        width = max(len(contender) for contender in timings)
        print(
            f"  {'contender':{width}s} {'median ms':>10s} {'min–p90 ms':>17s} {'per second':>14s} {'× floor':>8s}",
            file=out,
        )
        for contender, timing in timings.items():
            spread = f"{timing['min_s'] * 1e3:.3g}–{timing['p90_s'] * 1e3:.3g}"
            rate = f"{timing['per_second']:.4g} {timing['unit']}"
            print(
                f"  {contender:{width}s} {timing['median_s'] * 1e3:10.3g} {spread:>17s} {rate:>14s} "
                f"{_number(timing['floor_ratio']):>8s}",
                file=out,
            )
    for line in workload["headline"]:
        print(f"  → {line['what']}: {line['value']:.3g}{line['unit']}", file=out)
    for peer, why in workload["skipped"].items():
        print(f"  skipped {peer}: {why}", file=out)


def print_comparison(old, new, out=None):
    out = out or sys.stdout
    from normaltools.bench import harness

    rows = harness.compare(old, new)
    print(f"\n## compared with the run of {old['created']} ({old['machine'].get('cpu')})", file=out)
    if old["machine"].get("cpu") != new["machine"].get("cpu"):
        print("  (another CPU: ratios compare machines, not code)", file=out)
    if not rows:
        print("  no contender was timed in both runs", file=out)
        return rows
    width = max(len(f"{workload}: {contender}") for workload, contender, *_ in rows)
    for workload, contender, before, after, speedup in rows:
        print(
            f"  {workload + ': ' + contender:{width}s} {before * 1e3:10.3g} ms → {after * 1e3:10.3g} ms  "
            f"{harness.verdict(speedup)}",
            file=out,
        )
    return rows


def parse_settings(settings) -> dict:
    """``["height.size=4096", ...]`` → ``{"height": {"size": 4096}}`` (numbers where they parse)."""
    from normaltools.errors import UsageError

    options = {}
    for setting in settings:
        key, equals, value = setting.partition("=")
        name, dot, option = key.partition(".")
        if not (equals and dot and option) or name not in WORKLOAD_NAMES:
            raise UsageError(f"--set {setting}: expected NAME.KEY=VALUE with NAME one of {', '.join(WORKLOAD_NAMES)}")
        for convert in (int, float, str):
            try:
                options.setdefault(name, {})[option] = convert(value)
                break
            except ValueError:
                continue
    return options


def run(args) -> int:
    from normaltools import runtime
    from normaltools.bench import charts, harness, run_suite
    from normaltools.errors import NormaltoolsError, OpenCLUnavailableError, UsageError
    from normaltools.io import check_output_path

    options = parse_settings(args.set)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: --out must be a folder")
    old = None
    if args.compare:
        try:
            old = harness.read_document(Path(args.compare).read_text(encoding="utf-8"))
        except OSError as error:
            raise UsageError(f"{args.compare}: cannot read ({error.strerror or error})") from None
        except harness.DocumentError as error:
            raise UsageError(f"{args.compare}: not a normaltools bench document ({error})") from None
    if args.charts:
        try:
            charts.pyplot()
        except charts.MatplotlibMissing as error:
            raise NormaltoolsError(f"{error} — or run with --no-charts") from None
    queue = None
    if args.backend != "numpy":
        try:
            queue = runtime.default_queue()
        except OpenCLUnavailableError:
            if args.backend == "opencl":
                raise
            print("no OpenCL device: timing the NumPy paths only", file=sys.stderr)
    out.mkdir(parents=True, exist_ok=True)
    target = check_output_path(out / DOCUMENT_NAME)
    try:
        document = run_suite(args.only, quick=args.quick, queue=queue, progress=_progress_factory(), options=options)
    except (TypeError, ValueError) as error:
        if not options:
            raise
        # a workload reads its settings as it runs: a value of the wrong kind fails there
        settings = " ".join(args.set)
        raise UsageError(
            f"--set {settings}: a value does not suit its workload ({type(error).__name__}: {error}); "
            "each workload module's docstring lists its keys and what they take"
        ) from error
    machine = document["machine"]
    opencl = machine["opencl"]
    print(
        f"# normaltools bench{' --quick' if args.quick else ''}: {machine['cpu']}, {machine['cores']} cores; "
        + (f"OpenCL {opencl['platform_version']}, {opencl['device'].strip()}" if opencl else "no OpenCL")
    )
    for name, workload in document["workloads"].items():
        print_workload(name, workload)
    if old is not None:
        print_comparison(old, document)
    harness.write_document(target, document)
    written = charts.write_charts(document, out) if args.charts else []
    print(
        f"\nwrote {target}"
        + (f" and {len(written)} chart files in {out}" if written else "")
        + f" ({document['seconds']:.0f} s)"
    )
    return 0
