"""``normaltools info``: the OpenCL platform and device the library uses."""

from __future__ import annotations


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "info", help="show the OpenCL platform and device", description=__doc__
    )
    parser.set_defaults(run=run)
    return parser


def run(args) -> int:
    from normaltools import runtime

    info = runtime.device_info()
    print(f"platform: {info['platform']} ({info['platform_version']})")
    print(f"device: {info['device']} ({info['device_version']})")
    print(f"compute units: {info['compute_units']}")
    print(f"global memory: {info['global_memory_bytes'] / 2**30:.1f} GiB, "
          f"largest allocation: {info['max_allocation_bytes'] / 2**30:.1f} GiB")
    return 0
