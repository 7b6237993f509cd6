"""Encodings: angular error against bits per texel, with encode and decode throughput.

Every encoding (rgb, xy, oct) at every storage (unorm8, unorm16, half): the round trip
``decode(encode(n))`` of uniformly random unit normals on the upper hemisphere (z ≥ 0, what a
tangent-space map holds), as mean, p99 and max angle. Speed: ``encode_normals`` and
``decode_normals`` array → array on OpenCL and on the NumPy reference, interleaved with a copy
of the bytes each call moves (float normals one way, the codes the other); float32 rgb is the
unquantized reference point.
"""

from __future__ import annotations

import numpy as np

from ..vectors import unit_or
from . import harness

NAME = "codec"
TITLE = "encodings: error against bits per texel, encode/decode throughput"
IN_FULL_RUN = True

ENCODINGS = ("rgb", "xy", "oct")
BITS = (8, 16, "half")
CHANNELS = {"rgb": 3, "xy": 2, "oct": 2}
BYTES = {8: 1, 16: 2, "half": 2, "float": 4}
DEFAULT = ("rgb", 8)


def hemisphere(count, seed=0):
    """``count`` uniformly distributed unit vectors with z ≥ 0, float32."""
    vectors = np.random.default_rng(seed).standard_normal((count, 3))
    vectors[:, 2] = np.abs(vectors[:, 2])
    return unit_or(vectors).astype(np.float32)


def label(encoding, bits):
    return f"{encoding} {bits if bits == 'half' else f'{bits}-bit'}"


def run(session) -> harness.Result:
    import normaltools as nt
    from normaltools.vectors import angle_degrees

    result = harness.Result(TITLE)
    queue = session.queue
    backend = "opencl" if queue is not None else "numpy"
    accuracy_normals = hemisphere(session.pick(200_000, 1_000_000))
    errors = {}
    for encoding in ENCODINGS:
        for bits in BITS:
            codes = nt.encode_normals(accuracy_normals, encoding=encoding, bits=bits, backend=backend, queue=queue)
            back = nt.decode_normals(codes, encoding=encoding, backend=backend, queue=queue)
            stats = harness.error_stats(angle_degrees(back, accuracy_normals))
            stats["bits_per_texel"] = CHANNELS[encoding] * 8 * BYTES[bits]
            errors[label(encoding, bits)] = stats
            session.tick()
    result.figures["round_trip_error"] = errors
    result.figures["accuracy_samples"] = len(accuracy_normals)

    count = session.pick(1 << 18, 1 << 21)
    normals = hemisphere(count, seed=1)
    stored = {
        (encoding, bits): nt.encode_normals(normals, encoding=encoding, bits=bits, backend="numpy")
        for encoding in ENCODINGS
        for bits in BITS
    }
    contenders, nbytes = {}, {}
    moved = 0  # the copy floor's bytes, with a device
    if queue is not None:
        floor, moved = harness.copy_floor(queue, count * (12 + 3) // 2)
        contenders["copy floor"] = floor
    for (encoding, bits), codes in stored.items():
        moved_bytes = count * (12 + CHANNELS[encoding] * BYTES[bits])
        for kind in (["opencl"] if queue is not None else []) + ["numpy"]:
            options = {"queue": queue} if kind == "opencl" else {"backend": "numpy"}
            name = f"{label(encoding, bits)} encode {kind}"
            contenders[name] = lambda e=encoding, b=bits, o=options: nt.encode_normals(normals, encoding=e, bits=b, **o)
            nbytes[name] = moved_bytes
            name = f"{label(encoding, bits)} decode {kind}"
            contenders[name] = lambda e=encoding, c=codes, o=options: nt.decode_normals(c, encoding=e, **o)
            nbytes[name] = moved_bytes + count  # and the invalid mask
    seconds = harness.interleaved(contenders, repeats=session.pick(3, 5), step=session.tick)
    result.add_timings(
        seconds,
        work=count / 1e6,
        unit="M normals",
        nbytes={name: value for name, value in nbytes.items() if name.endswith("opencl")},
    )
    if queue is not None:
        result.set_floor("copy floor", moved)
    result.figures["speed_count"] = count

    for direction in ("encode", "decode"):
        points = []
        for encoding in ENCODINGS:
            for bits in BITS:
                name = label(encoding, bits)
                timing = result.timings[f"{name} {direction} {backend}"]
                points.append(
                    {
                        "label": name,
                        "x": timing.per_second,
                        "y": errors[name]["max"],
                        "group": encoding,
                        "default": (encoding, bits) == DEFAULT,
                        "bits": errors[name]["bits_per_texel"],
                    }
                )
        result.charts.append(
            harness.tradeoff_chart(
                f"encodings_{direction}",
                f"Encodings: round-trip error against {direction} throughput ({backend})",
                f"million normals {direction}d per second (median)",
                "max round-trip angle, z ≥ 0 hemisphere (°)",
                points,
            )
        )
    series = []
    for encoding in ENCODINGS:
        unorm = [errors[label(encoding, bits)] for bits in (8, 16)]
        for statistic, style in (("max", "solid"), ("mean", "dashed")):
            series.append(
                {
                    "label": f"{encoding} unorm 8 → 16 bits, {statistic}",
                    "group": encoding,
                    "style": style,
                    "x": [row["bits_per_texel"] for row in unorm],
                    "y": [row[statistic] for row in unorm],
                }
            )
        half = errors[label(encoding, "half")]
        series.append(
            {
                "label": f"{encoding} half, max",
                "group": encoding,
                "style": "markers",
                "x": [half["bits_per_texel"]],
                "y": [half["max"]],
                "labels": [f"{encoding} half"],
            }
        )
    result.charts.append(
        harness.curves_chart(
            "encodings_error_vs_bits",
            "Encodings: round-trip error against bits per texel (unorm max solid, mean dashed; half ★)",
            "bits per texel",
            "angle (°)",
            series,
            x_scale="linear",
            note="16 bits per texel: xy/oct 8-bit; 32: xy/oct 16-bit and half; 24: rgb 8-bit; 48: rgb 16-bit and half",
        )
    )
    oct16, rgb8 = errors["oct 16-bit"], errors["rgb 8-bit"]
    result.headline_ratio("rgb 8-bit max round-trip error", rgb8["max"], "°")
    result.headline_ratio("oct 16-bit (32 bits) max round-trip error", oct16["max"], "°")
    result.headline_ratio("xy 8-bit max over the hemisphere", errors["xy 8-bit"]["max"], "°")
    return result
