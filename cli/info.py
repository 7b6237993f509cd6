"""``normaltools info``: the OpenCL platform and device the library uses, and every other one found.

The device in use is the one ``--device`` or ``NORMALTOOLS_DEVICE`` names (``P:D`` indices as
listed below, or a platform's name: ``pocl``, ``intel``), else the one ``PYOPENCL_CTX`` names, else
the first the OpenCL loader finds by itself (Intel's runtime, registered from the [intel] extra,
is used only when named).
"""

from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "info", help="show the OpenCL platform and device, and every device found", description=__doc__
    )
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from normaltools import runtime

    info = runtime.device_info()
    print(f"platform: {info['platform']} ({info['platform_version']})")
    print(f"device: {info['device']} ({info['device_version']}, driver {info['driver_version']})")
    print(f"compute units: {info['compute_units']}")
    print(f"global memory: {info['global_memory_bytes'] / 2**30:.1f} GiB, "
          f"largest allocation: {info['max_allocation_bytes'] / 2**30:.1f} GiB")
    in_use = runtime.default_queue().device
    print("devices (* in use; --device P:D or a platform's name chooses):")
    for p, d, device in runtime.opencl_devices():
        found = runtime.device_info(device=device)
        widths = ", ".join(map(str, found["vector_widths"]))
        print(f"{'*' if device == in_use else ' '} {runtime.device_label(p, d, device)} "
              f"(driver {found['driver_version']}; float vectors: native {found['native_vector_width_float']}, "
              f"kernels try {widths})")
    return 0
