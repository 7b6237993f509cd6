"""A seeded mutation fuzzer for every reader of the package: images (PNG, TIFF, EXR, JPEG, TGA,
HDR, PGM, DDS), KTX cube maps and meshes (GLB, glTF, OBJ, PLY).

Valid files of each format are made, then mutated (bytes flipped, inserted or deleted, the file
truncated, header fields overwritten with edge values; in the text formats numbers replaced by
``nan``, ``inf``, ``-1``, ``0`` or huge values; in glTF's JSON, fields replaced, retyped or
deleted) and read back. A reader may only

- return a valid result: an image array with positive sizes in one of the documented dtypes; a
  cube of finite texels; a mesh of finite float32 arrays, int32 indices within the vertices and
  attributes as long as the positions; or
- raise one of the package's errors (``NormaltoolsError``) whose message names the file.

Anything else (another exception type, a NaN in a mesh, an unnamed error) is a finding.
``tests/test_fuzz.py`` runs a quick bounded round of it; for a longer run::

    python tests/fuzz_readers.py --count 5000 --seed 7

which prints the findings (one line each) and a count per format and outcome, and exits 1 if
there was a finding.
"""

from __future__ import annotations

import argparse
import collections
import json
import random
import re
import struct
import sys
import tempfile
import warnings
from pathlib import Path

import numpy as np

from normaltools.errors import NormaltoolsError

#: Image dtypes read_image may return.
IMAGE_DTYPES = {np.dtype(d) for d in ("uint8", "uint16", "float16", "float32")}
#: Readers get this pixel bound, so a mutated header cannot ask for gigabytes.
MAX_PIXELS = 1 << 20

_EDGE_INTEGERS = (0, 1, 2, 3, 0x7F, 0xFF, 0x7FFF, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF)
_EDGE_TOKENS = ("nan", "inf", "-inf", "-1", "0", "1e39", "-1e39", "4294967296", "99999999999", "1.5", "")
_EDGE_JSON = (
    -1,
    0,
    1,
    3,
    2**31,
    2**32 + 4,
    10**30,
    1.5,
    True,
    None,
    "x",
    [],
    {},
    "../../etc/passwd",
    "/etc/passwd",
    "data:application/octet-stream;base64,AAAA",
)


def seed_files(folder: Path) -> list[Path]:
    """Valid files of every readable format, small enough to fuzz quickly."""
    from normaltools.io import cubemap as cube_files
    from normaltools.io import mesh as mesh_files
    from normaltools.io import write_image
    from normaltools.torus import tessellate_torus

    rng = np.random.default_rng(0)
    paths = []

    def image(name, pixels):
        paths.append(write_image(folder / name, pixels))

    image("grey8.png", rng.integers(0, 256, (9, 7, 1), dtype=np.uint8))
    image("rgba16.png", rng.integers(0, 65536, (5, 6, 4), dtype=np.uint16))
    image("rgb8.jpg", rng.integers(0, 256, (16, 16, 3), dtype=np.uint8))
    image("grey16.tif", rng.integers(0, 65536, (7, 5, 1), dtype=np.uint16))
    image("float.tif", rng.random((4, 6, 3), dtype=np.float32))
    image("half.exr", rng.random((6, 5, 3)).astype(np.float16))
    image("float.exr", rng.random((5, 4, 1), dtype=np.float32))
    image("rgb.tga", rng.integers(0, 256, (4, 5, 3), dtype=np.uint8))
    image("rgb.hdr", rng.random((5, 4, 3), dtype=np.float32))
    image("grey16.pgm", rng.integers(0, 65536, (4, 6, 1), dtype=np.uint16))
    dds = folder / "rgba.dds"  # uncompressed RGBA8, legacy header (as tests/test_io.py makes it)
    header = struct.pack("<4s7I44x", b"DDS ", 124, 0x100F, 2, 4, 16, 0, 1)
    pixel_format = struct.pack("<2I4s5I", 32, 0x41, b"\0\0\0\0", 32, 0xFF, 0xFF00, 0xFF0000, 0xFF000000)
    dds.write_bytes(header + pixel_format + struct.pack("<5I", 0x1000, 0, 0, 0, 0) + bytes(range(32)))
    paths.append(dds)
    for dtype in (np.uint8, np.float16, np.float32):
        cube = (
            rng.random((6, 3, 3, 3)).astype(dtype)
            if dtype != np.uint8
            else rng.integers(0, 256, (6, 3, 3, 3), dtype=np.uint8)
        )
        path = folder / f"cube_{np.dtype(dtype).name}.ktx"
        path.write_bytes(cube_files.ktx_cubemap_bytes(cube))
        paths.append(path)
    torus = tessellate_torus(1.0, 0.3, segments=(4, 3), backend="numpy")
    texture = rng.integers(0, 256, (4, 4, 3), dtype=np.uint8)
    for name in ("t.glb", "t.gltf"):
        paths.append(mesh_files.write_mesh(folder / name, torus, normal_texture=texture))
    paths.append(mesh_files.write_mesh(folder / "t.obj", torus))
    paths.append(mesh_files.write_mesh(folder / "t.ply", torus))
    return paths


def mutate(data: bytes, extension: str, rng: random.Random) -> bytes:
    """One mutant of ``data``; the kind of mutation is chosen at random, per format."""
    if extension == ".gltf" or (extension == ".glb" and rng.random() < 0.5):
        mutated = _mutate_gltf(data, rng)
        if mutated is not None:
            return mutated
    if extension == ".obj" and rng.random() < 0.6:
        return _mutate_tokens(data, rng)
    kind = rng.choice(("flip", "flip", "truncate", "insert", "delete", "field"))
    buffer = bytearray(data)
    if kind == "flip" and buffer:
        for _ in range(rng.randint(1, 8)):
            buffer[rng.randrange(len(buffer))] ^= 1 << rng.randrange(8)
    elif kind == "truncate":
        del buffer[rng.randrange(len(buffer) + 1) :]
    elif kind == "insert":
        at = rng.randrange(len(buffer) + 1)
        buffer[at:at] = bytes(rng.randrange(256) for _ in range(rng.randint(1, 16)))
    elif kind == "delete" and buffer:
        at = rng.randrange(len(buffer))
        del buffer[at : at + rng.randint(1, 16)]
    elif len(buffer) >= 4:  # a 32-bit header field, either byte order, set to an edge value
        at = rng.randrange(0, min(len(buffer), 128) - 3)
        buffer[at : at + 4] = struct.pack(rng.choice("<>") + "I", rng.choice(_EDGE_INTEGERS))
    return bytes(buffer)


def _mutate_tokens(data: bytes, rng: random.Random) -> bytes:
    text = data.decode("utf-8", "replace")
    numbers = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text))
    if not numbers:
        return data
    for _ in range(rng.randint(1, 3)):
        match = rng.choice(numbers)
        text = text[: match.start()] + rng.choice(_EDGE_TOKENS) + text[match.end() :]
        numbers = list(re.finditer(r"-?\d+(\.\d+)?(e-?\d+)?", text))
        if not numbers:
            break
    return text.encode("utf-8")


def _mutate_gltf(data: bytes, rng: random.Random) -> bytes | None:
    """A structural JSON mutation: a field set to an edge value, or deleted."""
    binary = data[:4] == b"glTF"
    if binary:
        (json_length,) = struct.unpack_from("<I", data, 12)
        document, rest = json.loads(data[20 : 20 + json_length]), data[20 + json_length :]
    else:
        document = json.loads(data)
    slots = []

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
        for key, value in items:
            slots.append((node, key))
            walk(value)

    walk(document)
    if not slots:
        return None
    for _ in range(rng.randint(1, 2)):
        node, key = rng.choice(slots)
        if isinstance(node, dict) and rng.random() < 0.25:
            node.pop(key, None)
        else:
            node[key] = rng.choice(_EDGE_JSON)
        slots = []
        walk(document)
        if not slots:
            break
    text = json.dumps(document).encode("utf-8")
    if not binary:
        return text
    text += b" " * (-len(text) % 4)
    return (
        struct.pack("<4sII", b"glTF", 2, 20 + len(text) + len(rest))
        + struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + rest
    )


def read_and_check(path: Path, *, render: bool = False) -> str:
    """Read ``path`` with the reader for its extension; returns "ok" or "refused", raises
    ``AssertionError`` describing a finding. ``render``: a mesh that reads is also made into a
    scene and rendered (8 × 8, NumPy), as ``normaltools render MESH`` does, whose errors the
    command line prefixes with the file's name."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # a warning printed to the user is a finding too
            contents = _read_and_check(path)
            if render and contents is not None:
                _render_mesh(path, contents.mesh)
    except NormaltoolsError as error:
        assert str(path) in str(error), f"the error does not name the file: {error}"
        assert "\n" not in str(error), f"the error is not one line: {error!r}"
        return "refused"
    except AssertionError:
        raise
    except Exception as error:  # a finding, whatever it is
        raise AssertionError(f"{type(error).__name__}: {' '.join(str(error).split())}") from error
    return "ok"


def _read_and_check(path: Path) -> None:
    from normaltools.io import read_image, read_ktx_cubemap, read_mesh

    extension = path.suffix.lower()
    if extension in (".glb", ".gltf", ".obj", ".ply"):
        contents = read_mesh(path)
        _check_mesh(contents)
        return contents
    elif extension == ".ktx":
        cube = read_ktx_cubemap(path)
        assert cube.ndim == 4 and cube.shape[0] == 6 and cube.shape[1] == cube.shape[2] > 0, cube.shape
        assert cube.dtype.kind != "f" or np.isfinite(cube).all(), "non-finite texels returned"
    else:
        pixels = read_image(path, max_pixels=MAX_PIXELS)
        assert pixels.ndim == 3 and min(pixels.shape) > 0, f"image shape {pixels.shape}"
        assert pixels.dtype in IMAGE_DTYPES, f"image dtype {pixels.dtype}"


def _render_mesh(path, mesh):
    from normaltools.errors import InvalidDataError
    from normaltools.render import mesh_scene, render

    try:
        picture = render(mesh_scene(mesh, size=(8, 8), backend="numpy"), backend="numpy").image
    except InvalidDataError as error:  # named by the command line, as cli/render.py does
        raise InvalidDataError(f"{path}: {error}") from None
    assert picture.shape == (8, 8, 3) and np.isfinite(picture).all(), "the render is not a finite 8 × 8 picture"


def _check_mesh(contents):
    mesh = contents.mesh
    vertices = len(mesh.positions)
    assert vertices > 0 and mesh.positions.shape == (vertices, 3), f"positions {mesh.positions.shape}"
    for name, width in (("positions", 3), ("normals", 3), ("tangents", 4), ("uv", 2)):
        values = getattr(mesh, name)
        if values is not None:
            assert values.dtype == np.float32 and values.shape == (vertices, width), f"{name} {values.shape}"
            assert np.isfinite(values).all(), f"non-finite {name} returned"
    indices = mesh.indices
    assert indices.dtype == np.int32 and indices.ndim == 2 and indices.shape[1] == 3, f"indices {indices.shape}"
    assert indices.size == 0 or (indices.min() >= 0 and indices.max() < vertices), "index out of range"
    if contents.normal_texture is not None:
        assert contents.normal_texture_mime in ("image/png", "image/jpeg"), contents.normal_texture_mime


def fuzz(count: int, seed: int, folder: Path, *, render: bool = False):
    """Mutate and read ``count`` files (spread over the seed files); returns (counts, findings)."""
    rng = random.Random(seed)
    seeds = [(path, path.read_bytes()) for path in seed_files(folder)]
    counts = collections.Counter()
    findings = []
    for number in range(count):
        original, data = seeds[number % len(seeds)]
        mutant = folder / f"fuzz{number}{original.suffix}"
        mutant.write_bytes(mutate(data, original.suffix.lower(), rng))
        try:
            outcome = read_and_check(mutant, render=render)
        except AssertionError as finding:
            outcome = "finding"
            findings.append(f"{mutant.name} (from {original.name}): {finding}")
        else:
            mutant.unlink()  # a finding's file stays, to look at
        counts[original.suffix.lower(), outcome] += 1
    return counts, findings


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--count", type=int, default=1000, help="files to mutate and read (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--render",
        action="store_true",
        help="also render every mesh that reads (8 × 8, NumPy), as `normaltools render MESH` does",
    )
    parser.add_argument("--keep", metavar="DIR", help="write the files into DIR (kept) instead of a temporary folder")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as temporary:
        folder = Path(args.keep or temporary)
        folder.mkdir(parents=True, exist_ok=True)
        counts, findings = fuzz(args.count, args.seed, folder, render=args.render)
    for finding in findings:
        print(finding)
    for extension in sorted({e for e, _ in counts}):
        row = ", ".join(f"{outcome} {counts[extension, outcome]}" for outcome in ("ok", "refused", "finding"))
        print(f"{extension}: {row}")
    print(f"{sum(counts.values())} files, {len(findings)} findings")
    return 1 if findings else 0


if __name__ == "__main__":
    sys.exit(main())
