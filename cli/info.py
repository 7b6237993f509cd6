"""``normaltools info``: the OpenCL platform and device the library uses, and every other one found.

The device in use is the one ``--device`` or ``NORMALTOOLS_DEVICE`` names (``P:D`` indices as
listed below, or a platform's name: ``pocl``, ``intel``), else the one ``PYOPENCL_CTX`` names, else
the first whose compiler builds programs here, PoCL before Intel's CPU runtime (which is used by
default only where PoCL's compiler builds nothing, as on CPUs newer than its LLVM 14).
"""

from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "info", help="show the OpenCL platform and device, and every device found", description=__doc__
    )
    parser.add_argument(
        "--probe",
        action="store_true",
        help="prove every kernel variant on the device in use now (each in a child process, "
        "kept in the verdict cache), then list the verdicts",
    )
    parser.add_argument(
        "--verdicts",
        action="store_true",
        help="list every kernel variant's verdict, not only the counts and the failures",
    )
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from normaltools import runtime

    info = runtime.device_info()
    print(f"platform: {info['platform']} ({info['platform_version']})")
    print(f"device: {info['device']} ({info['device_version']}, driver {info['driver_version']})")
    print(f"compute units: {info['compute_units']}")
    print(
        f"global memory: {info['global_memory_bytes'] / 2**30:.1f} GiB, "
        f"largest allocation: {info['max_allocation_bytes'] / 2**30:.1f} GiB"
    )
    in_use = runtime.default_queue().device
    print("devices (* in use; --device P:D or a platform's name chooses):")
    for p, d, device in runtime.opencl_devices():
        found = runtime.device_info(device=device)
        widths = ", ".join(map(str, found["vector_widths"]))
        canary = runtime.compiler_works(device)
        print(
            f"{'*' if device == in_use else ' '} {runtime.device_label(p, d, device)} "
            f"(driver {found['driver_version']}; float vectors: native {found['native_vector_width_float']}, "
            f"kernels try {widths})" + ("" if canary.ok else f"; builds nothing here: {canary.reason}")
        )
    _report_verdicts(runtime, in_use, probe=args.probe, every=args.verdicts or args.probe)
    return 0


def _report_verdicts(runtime, device, *, probe: bool, every: bool) -> None:
    """Each kernel variant the library can build on ``device`` and its kept verdict (proven,
    failed and why, or not tried yet); ``probe`` proves the untried ones first."""
    import sys
    import time

    variants = runtime.program_variants(device)
    if probe:
        from tqdm import tqdm

        started = time.perf_counter()
        runtime.prove_variants(
            device,
            tqdm(
                variants, desc="proving kernel variants", unit="variant", disable=not sys.stderr.isatty(), leave=False
            ),
        )
        print(f"proved {len(variants)} kernel variants in {time.perf_counter() - started:.1f} s")
    counts = {"proven": 0, "failed": 0, "not tried yet": 0}
    lines = []
    for name, options in variants:
        verdict = runtime.cached_verdict(device, name, options)
        state = "not tried yet" if verdict is None else "proven" if verdict.ok else "failed"
        counts[state] += 1
        label = f"kernels/{name}.cl {' '.join(options) or '(no options)'}"
        if state == "failed":
            assert verdict is not None
            lines.append(f"  FAILED  {label}: {verdict.reason}")
        elif every:
            lines.append(f"  {state:<13} {label}" + (f" ({verdict.seconds:.2f} s)" if verdict else ""))
    print(
        f"kernel variants on this device: {counts['proven']} proven, {counts['failed']} failed, "
        f"{counts['not tried yet']} not tried yet (verdicts in {runtime.cache_dir() / 'kernel-verdicts'}; "
        "--probe proves them all)"
    )
    for line in lines:
        print(line)
