"""The benchmark suite: speed against accuracy for every capability, one JSON and its charts.

``normaltools bench`` runs it (``cli/bench.py``); ``benchmarks/*.py`` are thin callers. The suite
is one harness (``harness``: interleaved timing, floors, machine facts, the JSON document and
``--compare``), one module per workload (``WORKLOADS`` below), and one module that draws the
charts (``charts``, matplotlib, the optional ``[bench]`` extra). A workload module has::

    NAME = "height"                      # what --only names
    TITLE = "Height → normal ..."        # a line for the table
    IN_FULL_RUN = True                   # False: only when named with --only
    def run(session) -> harness.Result   # measure, then return timings, figures and charts

``docs/benchmarks.md`` says how to add one.
"""

from __future__ import annotations

import contextlib
import dataclasses
import importlib
import json
import time

from ..choices import BENCH_WORKLOADS
from . import harness

#: Workload modules of this package, in the order the suite runs them (named in ``choices``).
WORKLOADS = BENCH_WORKLOADS


def workload_module(name: str):
    if name not in WORKLOADS:
        raise KeyError(name)
    return importlib.import_module(f".{name}", __name__)


@dataclasses.dataclass
class Session:
    """What a workload gets: the mode, the OpenCL queue (None without a device) and a progress
    callback to call after each unit of work."""

    quick: bool
    queue: object = None
    step: object = None
    options: dict = dataclasses.field(default_factory=dict)  #: workload-specific overrides

    def pick(self, quick, full):
        """``quick`` in a --quick run, else ``full``."""
        return quick if self.quick else full

    def tick(self, count=1):
        if self.step is not None:
            self.step(count)


def default_names():
    return [name for name in WORKLOADS if workload_module(name).IN_FULL_RUN]


def run_suite(names=None, *, quick=False, queue=None, progress=None, options=None) -> dict:
    """Run the workloads ``names`` (default: every one in the full run) and return the document.

    ``progress(name, title)`` is a context manager yielding a step callback (a progress bar), or
    None. ``options`` maps a workload name to its overrides (``Session.options``).
    """
    names = list(default_names() if names is None else names)
    document = harness.new_document(quick=quick, machine=harness.machine_info(queue))
    started = time.perf_counter()
    for name in names:
        module = workload_module(name)
        context = progress(name, module.TITLE) if progress else contextlib.nullcontext(None)
        with context as step:
            session = Session(quick=quick, queue=queue, step=step, options=(options or {}).get(name, {}))
            begun = time.perf_counter()
            result = module.run(session)
            document["workloads"][name] = result.to_json(time.perf_counter() - begun)
    document["seconds"] = time.perf_counter() - started
    # Through its JSON text: what is returned is exactly what is written (plain numbers, no NaN).
    return harness.check_document(json.loads(harness.document_text(document)))
