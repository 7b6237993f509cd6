"""Digests of what every command writes, for refactors that must leave every output bit-identical.

Not a test (its expected values would be the code's own output): run it on the commit before a
change and on the commit after, and compare the two listings. Each case runs one command in this
process (``normaltools.cli.main.main``) in a fresh folder and records its exit status, the SHA-256
of every file it wrote and of what it printed on stdout.

    python tests/output_digests.py > before.txt      # on the old commit
    python tests/output_digests.py > after.txt       # on the new one
    diff before.txt after.txt                        # nothing: bit-identical

What varies between runs of the same code is left out: the date OpenEXR and TIFF headers record
(blanked in the bytes hashed), and in printed lines durations and the checkout's own path.

``--only SUBSTRING`` runs the cases whose name holds it; ``--backend numpy`` runs them all on the
NumPy references as well (by default: the default device's OpenCL kernels).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import os
import re
import shutil
import sys
import tempfile
from pathlib import Path

SAMPLES = Path(__file__).resolve().parent.parent / "samples"

#: (name, argv) with {brick}, {bump}, {sinusoid} for the samples and {n} for a normal map made first.
CASES = [
    *[
        (f"h2n-{f}-{b}", ["height2normal", "{brick}", "o.png", "--filter", f, "--border", b])
        for f in ("forward", "central", "sobel3", "scharr", "prewitt", "sobel5")
        for b in ("wrap", "clamp", "mirror", "reflect")
    ],
    ("h2n-spectral", ["height2normal", "{sinusoid}", "o.png", "--filter", "spectral"]),
    ("h2n-directx-16", ["height2normal", "{bump}", "o.png", "--y", "directx", "--bits", "16", "--strength", "3"]),
    ("h2n-half", ["height2normal", "{bump}", "o.exr", "--bits", "half"]),
    ("h2n-float-xy", ["height2normal", "{bump}", "o.exr", "--bits", "float", "--encoding", "xy"]),
    ("h2n-oct", ["height2normal", "{bump}", "o.png", "--encoding", "oct", "--bits", "16"]),
    ("h2n-invert-max", ["height2normal", "{brick}", "o.png", "--invert-height", "--channel", "max"]),
    ("h2n-stream", ["height2normal", "{brick}", "o.png", "--stream"]),
    ("h2n-tiff", ["height2normal", "{brick}", "o.tif", "--bits", "16"]),
    ("h2n-tiles-zarr", ["height2normal", "{brick}", "o.zarr", "--filter", "sobel5", "--border", "mirror"]),
    ("h2n-tiles-zarr-xy", ["height2normal", "{bump}", "o.zarr", "--encoding", "xy", "--bits", "16"]),
    *[
        (f"h2n-dds-{fmt}", ["height2normal", "{brick}", "o.dds", "--format", fmt, "--mips"])
        for fmt in ("bc5", "bc5s", "bc3n", "bc1", "rgba8", "rg8", "rg16", "rgba16f")
    ],
    ("h2n-dds-bc5-fast-legacy", ["height2normal", "{brick}", "o.dds", "--quality", "fast", "--dds-header", "legacy"]),
    (
        "h2n-dds-bc5-kaiser-clamp",
        ["height2normal", "{bump}", "o.dds", "--mips", "--mip-filter", "kaiser", "--border", "clamp"],
    ),
    ("h2n-ktx2-bc5-roughness", ["height2normal", "{brick}", "o.ktx2", "--mips", "--roughness", "0.3"]),
    ("h2n-dds-roughness", ["height2normal", "{brick}", "o.dds", "--mips", "--roughness", "0.5"]),
    ("h2n-dds-roughness-map", ["height2normal", "{bump}", "o.dds", "--mips", "--roughness-map", "{sinusoid}"]),
    (
        "h2n-ktx2-roughness-map-kaiser",
        [
            "height2normal",
            "{sinusoid}",
            "o.ktx2",
            "--mips",
            "--mip-filter",
            "kaiser",
            "--border",
            "mirror",
            "--roughness-map",
            "{bump}",
        ],
    ),
    *[
        (f"h2n-ktx2-{fmt}", ["height2normal", "{bump}", "o.ktx2", "--format", fmt, "--mips"])
        for fmt in ("bc5", "bc1", "rgba8", "rg16", "rgba16f")
    ],
    ("convert-bc5-mips", ["convert", "{n}", "o.dds", "--mips"]),
    ("convert-ktx2-flip", ["convert", "{n}", "o.ktx2", "--format", "bc5", "--mips", "--flip-y"]),
    *[
        (f"convert-{fmt}-{ext}", ["convert", "{brick}", f"o.{ext}", "--format", fmt, "--mips"])
        for fmt in ("bc4", "bc4s", "r8")
        for ext in ("dds", "ktx2")
    ],
    (
        "convert-bc4-best-legacy",
        ["convert", "{bump}", "o.dds", "--format", "bc4", "--quality", "best", "--dds-header", "legacy"],
    ),
    (
        "convert-bc4-fast-kaiser",
        [
            "convert",
            "{sinusoid}",
            "o.ktx2",
            "--format",
            "bc4",
            "--quality",
            "fast",
            "--mips",
            "--mip-filter",
            "kaiser",
            "--border",
            "mirror",
        ],
    ),
    ("convert-bc4-back", ["convert", "{h_bc4}", "o.png"]),
    ("convert-xy16", ["convert", "{n}", "o.png", "--encoding", "xy", "--bits", "16"]),
    ("convert-renormalize-oct", ["convert", "{n}", "o.exr", "--encoding", "oct", "--bits", "float", "--renormalize"]),
    ("normal2height-wrap", ["normal2height", "{n}", "o.exr"]),
    ("normal2height-reflect", ["normal2height", "{n}", "o.exr", "--border", "reflect", "--strength", "4"]),
    ("normal2height-png16", ["normal2height", "{n}", "o.png", "--filter", "sobel3"]),
    *[
        (f"normal2height-{f}-{b}", ["normal2height", "{n}", "o.exr", "--filter", f, "--border", b])
        for f in ("forward", "central", "sobel3", "scharr", "prewitt", "sobel5", "spectral")
        for b in ("wrap", "reflect")
        if (f, b) != ("forward", "reflect")
    ],
    *[
        (f"blend-{m}", ["blend", "{n}", "{n2}", "o.png", "--method", m, "--tile", "2", "2"])
        for m in ("rnm", "udn", "whiteout", "partial-derivative", "linear")
    ],
    ("curvature", ["curvature", "{n}", "o.png"]),
    ("curvature-scales-float", ["curvature", "{n}", "o.exr", "--scales", "1", "4", "--bits", "float"]),
    ("inspect-text", ["inspect", "{n}"]),
    ("inspect-json", ["inspect", "{n}", "--json"]),
    ("inspect-fix", ["inspect", "{n}", "--fix", "o.png", "--fix-y", "directx"]),
    ("cubemap-cross", ["cubemap", "o.png", "--size", "16"]),
    ("cubemap-dds-max-error", ["cubemap", "o.dds", "--max-error", "1"]),
    ("cubemap-faces-half", ["cubemap", "o.exr", "--size", "8", "--layout", "faces", "--encoding", "half"]),
    ("cubemap-ktx-snorm8", ["cubemap", "o.ktx", "--size", "8", "--encoding", "snorm8", "--filter", "nearest"]),
    ("cubemap-strip-float", ["cubemap", "o.exr", "--size", "8", "--layout", "strip", "--encoding", "float"]),
    ("cubemap-ktx2-half", ["cubemap", "o.ktx2", "--size", "8", "--encoding", "half"]),
    # --storage is --encoding's new name (the old one stays for a release): the same bytes either way
    ("cubemap-faces-half-storage", ["cubemap", "o.exr", "--size", "8", "--layout", "faces", "--storage", "half"]),
    ("cubemap-ktx-snorm8-storage", ["cubemap", "o.ktx", "--size", "8", "--storage", "snorm8", "--filter", "nearest"]),
    ("cubemap-strip-float-storage", ["cubemap", "o.exr", "--size", "8", "--layout", "strip", "--storage", "float"]),
    ("cubemap-ktx2-half-storage", ["cubemap", "o.ktx2", "--size", "8", "--storage", "half"]),
    ("torus-glb", ["torus", "o.glb", "--segments", "24", "12"]),
    ("torus-obj-lengyel", ["torus", "o.obj", "--segments", "20", "10", "--tangents", "lengyel"]),
    ("torus-ply-averaged", ["torus", "o.ply", "--segments", "16", "8", "--normals", "averaged"]),
    ("torus-tolerance", ["torus", "o.glb", "--tolerance", "0.01", "--uv-scale", "4", "1"]),
    (
        "torus-displaced",
        ["torus", "o.glb", "--segments", "32", "16", "--height", "{bump}", "--displace", "0.05", "--bump-out", "b.glb"],
    ),
    *[
        (f"render-{s}", ["render", s, "o.png", "--size", "96", "64"])
        for s in ("wall", "two-planes", "torus", "bump-vs-displaced", "mirrored")
    ],
    (
        "render-torus-shadows-cubemap",
        [
            "render",
            "torus",
            "o.png",
            "--size",
            "64",
            "48",
            "--shadows",
            "--normalize",
            "cubemap",
            "--lighting",
            "tangent",
        ],
    ),
    ("render-torus-lengyel", ["render", "torus", "o.png", "--size", "64", "48", "--tangents", "lengyel"]),
    ("render-mesh", ["render", "{mesh}", "o.png", "--size", "64", "48", "--normal-map", "{n}"]),
    (
        "render-torus-displaced",
        [
            "render",
            "torus",
            "o.png",
            "--size",
            "64",
            "48",
            "--height",
            "{bump}",
            "--displace",
            "0.2",
            "--segments",
            "48",
            "16",
        ],
    ),
    (
        "render-torus-auto-displaced",
        [
            "render",
            "torus",
            "o.png",
            "--size",
            "48",
            "32",
            "--height",
            "{bump}",
            "--displace",
            "0.1",
            "--tangents",
            "mikktspace",
        ],
    ),
    (
        "render-torus-exact-light",
        [
            "render",
            "torus",
            "o.png",
            "--size",
            "64",
            "48",
            "--segments",
            "exact",
            "--light",
            "5",
            "5",
            "5",
            "--directional",
        ],
    ),
    (
        "render-wall-camera",
        [
            "render",
            "wall",
            "o.png",
            "--size",
            "64",
            "48",
            "--eye",
            "0",
            "1",
            "5",
            "--fov",
            "30",
            "--directional",
            "--normal-map",
            "{n}",
        ],
    ),
    ("render-two-planes-light", ["render", "two-planes", "o.png", "--size", "48", "32", "--light", "1", "2", "3"]),
    (
        "render-bump-height",
        [
            "render",
            "bump-vs-displaced",
            "o.png",
            "--size",
            "48",
            "32",
            "--height",
            "{bump}",
            "--displace",
            "0.1",
            "--segments",
            "96",
            "32",
        ],
    ),
    (
        "render-mesh-camera",
        [
            "render",
            "{mesh}",
            "o.png",
            "--size",
            "48",
            "32",
            "--eye",
            "0",
            "3",
            "3",
            "--target",
            "0",
            "0",
            "0",
            "--up",
            "0",
            "0",
            "1",
            "--light",
            "0",
            "5",
            "5",
        ],
    ),
    ("preview", ["preview", "{n}", "o.png", "--size", "64"]),
    ("preview-height", ["preview", "{bump}", "o.png", "--height", "--size", "48", "--y", "opengl"]),
    ("bake", ["bake", "{mesh}", "{mesh_hi}", "o.png", "--size", "64", "--front", "0.1", "--rear", "0.1"]),
    (
        "bake-object-16-height",
        [
            "bake",
            "{mesh}",
            "{mesh_hi}",
            "o.png",
            "--size",
            "48",
            "--space",
            "object",
            "--bits",
            "16",
            "--front",
            "0.1",
            "--rear",
            "0.1",
            "--height-out",
            "h.exr",
            "--tangents",
            "lengyel",
        ],
    ),
    ("bake-torus", ["bake-torus", "o.png", "--height", "{bump}", "--displace", "0.05", "--size", "64"]),
]


#: Containers whose bytes vary from run to run of the same code (a write time in the header,
#: OpenEXR's threaded compression): digested by their pixels, dtype and shape instead.
PIXEL_DIGESTS = (".exr", ".tif")


def _digest(path: Path) -> str:
    if path.suffix in PIXEL_DIGESTS:
        from normaltools import read_image

        pixels = read_image(path)
        return "px:" + hashlib.sha256(f"{pixels.dtype}{pixels.shape}".encode() + pixels.tobytes()).hexdigest()[:16]
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]


def _untimed(printed: str) -> str:
    """What a command printed, its elapsed times ("1.23 s") masked: they vary from run to run."""
    return re.sub(r"\b\d+(\.\d+)? s\b", "T s", printed)


def _inputs(folder: Path) -> dict[str, str]:
    """The samples, plus a normal map, two meshes and a BC4 texture made with the installed code
    once per run."""
    from normaltools.cli.main import main

    names = {
        "brick": str(SAMPLES / "brick.png"),
        "bump": str(SAMPLES / "bump.png"),
        "sinusoid": str(SAMPLES / "sinusoid.png"),
        "n": str(folder / "n.png"),
        "n2": str(folder / "n2.png"),
        "mesh": str(folder / "low.obj"),
        "mesh_hi": str(folder / "high.glb"),
        "h_bc4": str(folder / "h.dds"),
    }
    quiet = ["-q"]
    for argv in (
        ["height2normal", names["brick"], names["n"]],
        ["height2normal", names["bump"], names["n2"]],
        ["torus", names["mesh"], "--segments", "24", "12"],
        ["torus", names["mesh_hi"], "--segments", "96", "48", "--height", names["bump"], "--displace", "0.03"],
    ):
        with contextlib.redirect_stdout(io.StringIO()):
            if main(argv + quiet) != 0:
                raise SystemExit(f"making the inputs failed: {' '.join(argv)}")
    # a BC4 texture (made by the code under test; a commit before BC4 fails the one case using it)
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        main(["convert", names["bump"], names["h_bc4"], "--format", "bc4"] + quiet)
    return names


def run_cases(only: str | None, backend: str | None) -> list[str]:
    from normaltools.cli.main import main

    lines = []
    with tempfile.TemporaryDirectory() as scratch:
        root = Path(scratch)
        names = _inputs(root)
        for name, argv in CASES:
            if only and only not in name:
                continue
            work = root / name
            work.mkdir()
            args = [a.format(**names) for a in argv]
            args = [
                str(work / a)
                if a
                in (
                    "o.png",
                    "o.exr",
                    "o.tif",
                    "o.dds",
                    "o.ktx2",
                    "o.ktx",
                    "o.glb",
                    "o.obj",
                    "o.ply",
                    "b.glb",
                    "h.exr",
                    "o.zarr",
                )
                else a
                for a in args
            ]
            if backend and args[0] not in ("torus", "render", "preview", "bake-torus"):
                args += ["--backend", backend]
            out = io.StringIO()
            with contextlib.redirect_stdout(out):
                status = main(args)
            # the folder's own path varies from run to run: printed paths are made relative to it
            printed = out.getvalue().replace(str(work) + os.sep, "").replace(str(root) + os.sep, "")
            printed = _untimed(printed.replace(str(SAMPLES), "samples"))
            files = sorted(p for p in work.rglob("*") if p.is_file())
            digests = " ".join(f"{p.relative_to(work)}={_digest(p)}" for p in files)
            stdout = hashlib.sha256(printed.encode()).hexdigest()[:16]
            lines.append(f"{name}: exit {status} stdout={stdout} {digests}")
            shutil.rmtree(work)
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", help="run only the cases whose name holds this")
    parser.add_argument("--backend", choices=("opencl", "numpy"), help="add --backend to the commands that take it")
    args = parser.parse_args(argv)
    for line in run_cases(args.only, args.backend):
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
