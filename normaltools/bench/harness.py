"""The measuring half of the benchmark suite: timing, floors, machine facts, the JSON document.

Timing is interleaved: every contender of a group runs once per round, round after round, so a
burst of load on a shared machine slows them alike, and the spread over the rounds (min, median,
90th percentile) is kept, not only the best. The headline figures are ratios within one run;
absolute times are reported beside them but are not the claim.

A workload's *floor* is what it compares against on the same device in the same process: for
memory-bound work an OpenCL kernel (``kernels/copy.cl``) that moves as many bytes as the workload
must move, timed in the same rounds; a contender's floor ratio is its time over the time that
copy would take for the contender's own bytes (read + write), at the copy's measured bandwidth.

The document written by ``write_document`` has this shape (``check_document`` enforces it)::

    {"schema": "normaltools-bench/1", "created": ISO time, "quick": bool, "seconds": float,
     "machine": {"cpu", "cores", "platform", "python", "versions": {...}, "opencl": {...} | null},
     "workloads": {NAME: {
        "title": str, "seconds": float,
        "timings": {CONTENDER: {"min_s", "median_s", "p90_s", "repeats", "work", "unit",
                                "per_second", "bytes", "floor_ratio"}},
        "floor": {"name", "bandwidth_gb_s", "timing"} | null,
        "skipped": {PEER: reason}, "figures": {...}, "charts": [CHART, ...],
        "headline": [{"what", "value", "unit"}]}}}

A CHART is ``{"name", "kind": "tradeoff" | "curves", "title", "x_label", "y_label", ...}`` (see
``normaltools.bench.charts``); its data lives in it, so a chart can be redrawn from the JSON alone.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import platform
import sys
import time
from importlib import metadata

import numpy as np

from ..json_values import json_ready

SCHEMA = "normaltools-bench/1"

#: Packages whose versions the machine record names (absent ones are recorded as absent).
VERSIONED = (
    "normaltools",
    "numpy",
    "scipy",
    "pyopencl",
    "pocl-binary-distribution",
    "intel-opencl-rt",
    "scikit-image",
    "opencv-contrib-python-headless",
    "matplotlib",
    "OpenImageIO",
)

#: Relative change below which ``compare`` calls two medians the same.
SAME_WITHIN = 0.05


# --- timing ---------------------------------------------------------------------------------------


@dataclasses.dataclass
class Timing:
    """Wall-clock seconds of every repeat of one contender, and the work one call does."""

    seconds: list
    work: float = 1.0  #: units of work per call (megapixels, million lookups, ...)
    unit: str = "call"  #: what ``work`` counts
    bytes: float | None = None  #: bytes a call must read + write (memory-bound work only)
    floor_ratio: float | None = None  #: time over a copy of ``bytes`` at the floor's bandwidth

    @property
    def min(self) -> float:
        return float(np.min(self.seconds))

    @property
    def median(self) -> float:
        return float(np.median(self.seconds))

    @property
    def p90(self) -> float:
        return float(np.percentile(self.seconds, 90))

    @property
    def per_second(self) -> float:
        """Work per second at the median time."""
        return self.work / self.median

    def to_json(self) -> dict:
        return {
            "min_s": self.min,
            "median_s": self.median,
            "p90_s": self.p90,
            "repeats": len(self.seconds),
            "work": self.work,
            "unit": self.unit,
            "per_second": self.per_second,
            "bytes": self.bytes,
            "floor_ratio": self.floor_ratio,
        }


def interleaved(contenders, *, repeats, warmup=1, step=None) -> dict:
    """Time each callable of ``contenders`` (name → callable) round-robin ``repeats`` times.

    Each callable must return only when its work is done (drain the OpenCL queue inside it).
    ``warmup`` untimed rounds come first (kernel builds, first touch of memory); ``step`` is
    called after every timed call (a progress bar's update). Returns name → list of seconds.
    """
    for _ in range(warmup):
        for run in contenders.values():
            run()
    seconds = {name: [] for name in contenders}
    for _ in range(repeats):
        for name, run in contenders.items():
            start = time.perf_counter()
            run()
            seconds[name].append(time.perf_counter() - start)
            if step is not None:
                step()
    return seconds


# --- the floor ------------------------------------------------------------------------------------


def program_variants(device) -> list[tuple[str, tuple[str, ...]]]:
    """The programs the benchmarks build beyond the library's: ``kernels/copy.cl`` at each
    vector width tried on ``device`` (``copy_floor``)."""
    from normaltools import runtime

    return [("copy", options) for options in runtime.vector_width_variants(device).values()]


def copy_floor(queue, nbytes):
    """A callable running ``kernels/copy.cl`` over ``nbytes`` read and ``nbytes`` written.

    ``nbytes`` is rounded up to whole vectors (64 bytes, or 32 where the device takes 8-lane
    vectors: ``runtime.choose_vector_width``). Returns ``(run, moved)`` where ``moved`` is the
    bytes one run reads plus writes.
    """
    import pyopencl as cl

    from normaltools import runtime

    width, options = runtime.choose_vector_width(queue.context, "copy")
    vector_bytes = 4 * width
    vectors = max(1, -(-int(nbytes) // vector_bytes))
    flags = cl.mem_flags
    source = cl.Buffer(queue.context, flags.READ_ONLY, vectors * vector_bytes)
    target = cl.Buffer(queue.context, flags.WRITE_ONLY, vectors * vector_bytes)
    # NumPy's scalars have the buffer protocol (pyopencl's pattern); their stubs do not say so
    cl.enqueue_fill_buffer(queue, source, np.float32(0.5), 0, vectors * vector_bytes)  # pyright: ignore[reportArgumentType]
    kernel = runtime.get_kernel(queue.context, "copy", "copy_words", options)

    def run():
        kernel(queue, (vectors,), None, source, target, np.int32(vectors))
        queue.finish()

    return run, 2 * vectors * vector_bytes


# --- machine --------------------------------------------------------------------------------------


def cpu_model() -> str:
    """The CPU's model name (from /proc/cpuinfo on Linux), else what ``platform`` knows."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as info:
            for line in info:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def package_version(name: str):
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def machine_info(queue=None) -> dict:
    """CPU model, cores, OS, Python, package versions and the OpenCL platform and device."""
    opencl = None
    if queue is not None:
        from normaltools import runtime

        opencl = runtime.device_info(queue)
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "versions": {name: package_version(name) for name in VERSIONED},
        "opencl": opencl,
    }


# --- the document ---------------------------------------------------------------------------------


def new_document(*, quick: bool, machine: dict) -> dict:
    return {
        "schema": SCHEMA,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "quick": bool(quick),
        "seconds": 0.0,
        "machine": machine,
        "workloads": {},
    }


_WORKLOAD_KEYS = {
    "title": str,
    "seconds": (int, float),
    "timings": dict,
    "floor": (dict, type(None)),
    "skipped": dict,
    "figures": dict,
    "charts": list,
    "headline": list,
}
_TIMING_KEYS = ("min_s", "median_s", "p90_s", "repeats", "work", "unit", "per_second", "bytes", "floor_ratio")
_CHART_KEYS = ("name", "kind", "title", "x_label", "y_label")


class DocumentError(ValueError):
    """A benchmark JSON that does not follow the schema."""


def check_document(document) -> dict:
    """Raise ``DocumentError`` naming the first key that breaks the schema; return ``document``."""

    def need(mapping, key, kind, where):
        if not isinstance(mapping, dict) or key not in mapping:
            raise DocumentError(f"{where}: missing {key!r}")
        if not isinstance(mapping[key], kind):
            raise DocumentError(f"{where}.{key}: expected {kind}, got {type(mapping[key]).__name__}")
        return mapping[key]

    if need(document, "schema", str, "document") != SCHEMA:
        raise DocumentError(f"document: schema is {document['schema']!r}, not {SCHEMA!r}")
    for key, kind in (
        ("created", str),
        ("quick", bool),
        ("seconds", (int, float)),
        ("machine", dict),
        ("workloads", dict),
    ):
        need(document, key, kind, "document")
    for key in ("cpu", "cores", "versions", "opencl"):
        if key not in document["machine"]:
            raise DocumentError(f"machine: missing {key!r}")
    for name, workload in document["workloads"].items():
        where = f"workloads.{name}"
        for key, kind in _WORKLOAD_KEYS.items():
            need(workload, key, kind, where)
        for contender, timing in workload["timings"].items():
            for key in _TIMING_KEYS:
                if key not in timing:
                    raise DocumentError(f"{where}.timings.{contender}: missing {key!r}")
            if not (timing["median_s"] > 0 and timing["repeats"] >= 1):
                raise DocumentError(f"{where}.timings.{contender}: no positive time")
        for index, chart in enumerate(workload["charts"]):
            for key in _CHART_KEYS:
                need(chart, key, str, f"{where}.charts[{index}]")
            if chart["kind"] not in ("tradeoff", "curves"):
                raise DocumentError(f"{where}.charts[{index}]: unknown kind {chart['kind']!r}")
    return document


def document_text(document) -> str:
    return json.dumps(json_ready(document), indent=1, ensure_ascii=False, allow_nan=False) + "\n"


def write_document(path, document):
    """Write ``document`` as JSON atomically (through ``normaltools.io``)."""
    from normaltools.io import atomic_output

    text = document_text(document)
    with atomic_output(path) as temporary:
        temporary.write_text(text, encoding="utf-8")
    return path


def read_document(text: str) -> dict:
    try:
        document = json.loads(text)
    except json.JSONDecodeError as error:
        raise DocumentError(f"not JSON ({error})") from None
    return check_document(document)


# --- comparing two runs ---------------------------------------------------------------------------


def compare(old, new) -> list:
    """Rows ``(workload, contender, old median s, new median s, speed-up)`` for every contender
    timed in both documents; speed-up > 1 means the new run is faster."""
    rows = []
    for name, workload in new["workloads"].items():
        before = old["workloads"].get(name)
        if before is None:
            continue
        for contender, timing in workload["timings"].items():
            previous = before["timings"].get(contender)
            if previous is None:
                continue
            rows.append(
                (name, contender, previous["median_s"], timing["median_s"], previous["median_s"] / timing["median_s"])
            )
    return rows


def verdict(speedup: float) -> str:
    if abs(speedup - 1) < SAME_WITHIN:
        return "same"
    return f"{speedup:.2f}× faster" if speedup > 1 else f"{1 / speedup:.2f}× slower"


# --- a workload's result --------------------------------------------------------------------------


@dataclasses.dataclass
class Result:
    """What one workload hands back: timings, its floor, skipped peers, figures and charts."""

    title: str
    timings: dict = dataclasses.field(default_factory=dict)  #: contender → Timing
    floor: dict | None = None
    skipped: dict = dataclasses.field(default_factory=dict)  #: peer → why it was not run
    figures: dict = dataclasses.field(default_factory=dict)  #: tables of accuracy, free form
    charts: list = dataclasses.field(default_factory=list)
    headline: list = dataclasses.field(default_factory=list)

    def add_timings(self, seconds, *, work: float | dict[str, float] = 1.0, unit="call", nbytes=None):
        """Record ``interleaved``'s output; ``work`` and ``nbytes`` may be per-contender dicts."""
        for name, samples in seconds.items():
            self.timings[name] = Timing(
                samples,
                work=work.get(name, 1.0) if isinstance(work, dict) else work,
                unit=unit,
                bytes=nbytes.get(name) if isinstance(nbytes, dict) else nbytes,
            )

    def set_floor(self, name, moved):
        """Make contender ``name`` (a ``copy_floor`` run moving ``moved`` bytes) the floor and give
        every contender with ``bytes`` its floor ratio."""
        timing = self.timings[name]
        bandwidth = moved / timing.median
        timing.bytes = moved
        self.floor = {"name": name, "bandwidth_gb_s": bandwidth / 1e9, "timing": timing.to_json()}
        for other in self.timings.values():
            if other.bytes:
                other.floor_ratio = other.median / (other.bytes / bandwidth)

    def headline_ratio(self, what, value, unit="×"):
        self.headline.append({"what": what, "value": float(value), "unit": unit})

    def to_json(self, seconds) -> dict:
        return {
            "title": self.title,
            "seconds": float(seconds),
            "timings": {name: timing.to_json() for name, timing in self.timings.items()},
            "floor": self.floor,
            "skipped": self.skipped,
            "figures": self.figures,
            "charts": self.charts,
            "headline": self.headline,
        }


def pareto_front(xs, ys, *, higher_x_is_better=True) -> list:
    """Indices of the points no other point beats on both axes, in increasing x.

    Lower y (error) is better; x is throughput (higher better) or a cost (lower better). A point
    is dominated when another is at least as good on both axes and better on one.
    """
    xs = np.asarray(xs, dtype=np.float64)
    ys = np.asarray(ys, dtype=np.float64)
    gain = xs if higher_x_is_better else -xs
    front = []
    for i in range(len(xs)):
        better_or_equal = (gain >= gain[i]) & (ys <= ys[i])
        strictly = (gain > gain[i]) | (ys < ys[i])
        if not np.any(better_or_equal & strictly):
            front.append(i)
    return sorted(front, key=lambda i: xs[i])


def tradeoff_chart(
    name, title, x_label, y_label, points, *, higher_x_is_better=True, reference=None, y_floor=None, note=None
) -> dict:
    """A chart of error (y) against throughput or cost (x) with its Pareto front.

    ``points``: dicts with ``label``, ``x``, ``y``, optional ``group`` (one colour each) and
    ``default`` (marked) and ``on_front`` (False: drawn, but not a candidate for the front, e.g. a
    closed form no real input has). ``reference``: ``{"label", "x"}`` drawn as a vertical line. ``y_floor``:
    errors below it (exact results) are drawn at it and say so.
    """
    points = [dict(point) for point in points if point["x"] is not None and point["y"] is not None]
    candidates = [i for i, point in enumerate(points) if point.get("on_front", True)]
    front = [
        candidates[i]
        for i in pareto_front(
            [points[i]["x"] for i in candidates],
            [points[i]["y"] for i in candidates],
            higher_x_is_better=higher_x_is_better,
        )
    ]
    return {
        "name": name,
        "kind": "tradeoff",
        "title": title,
        "x_label": x_label,
        "y_label": y_label,
        "higher_x_is_better": higher_x_is_better,
        "points": points,
        "pareto": [points[i]["label"] for i in front],
        "reference": reference,
        "y_floor": y_floor,
        "note": note,
    }


def curves_chart(name, title, x_label, y_label, series, *, x_scale="log", y_scale="log", note=None) -> dict:
    """Lines of y against x: ``series`` dicts with ``label``, ``x``, ``y``, ``style`` (``"solid"``:
    markers on a solid line, e.g. measured; ``"dashed"``: a dashed line, e.g. theory; ``"markers"``:
    markers only, e.g. chosen points) and optional ``group`` (series of one group share a colour)."""
    return {
        "name": name,
        "kind": "curves",
        "title": title,
        "x_label": x_label,
        "y_label": y_label,
        "series": series,
        "x_scale": x_scale,
        "y_scale": y_scale,
        "note": note,
    }


def error_stats(angles) -> dict:
    """mean, p99 and max of an array of angles in degrees."""
    angles = np.asarray(angles, dtype=np.float64).ravel()
    return {"mean": float(angles.mean()), "p99": float(np.percentile(angles, 99)), "max": float(angles.max())}
