"""The studio's API for images: opening files, uploads, height → normal, texels for the page.

Texels go to the page as raw bytes (``application/octet-stream``) with ``X-Width``,
``X-Height``, ``X-Channels`` and ``X-Format`` headers ("rgba8": what the file would hold, with an
opaque alpha; "r32f": one float channel), and ``X-Compute-Ms``: the library call's time.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from ..choices import BORDERS, FILTERS
from ..errors import NormaltoolsError
from .server import Document, Response, Studio, StudioError, route

__all__ = ["open_file"]

IMAGE_SUFFIXES = (".png", ".exr", ".tif", ".tiff", ".tga", ".jpg", ".jpeg", ".hdr", ".pgm", ".ppm", ".dds", ".ktx2")


def guess_kind(pixels) -> str:
    """ "height" for a grey image (one channel, or colour channels all equal), else "normal"."""
    if pixels.shape[2] < 3:
        return "height"
    rgb = pixels[:, :, :3]
    return (
        "height"
        if np.array_equal(rgb[:, :, 0], rgb[:, :, 1]) and np.array_equal(rgb[:, :, 1], rgb[:, :, 2])
        else "normal"
    )


def open_file(studio: Studio, path: Path, *, source: str, name: str | None = None) -> Document:
    """Read a file the user named or uploaded into a document (an error names the file)."""
    from ..io import read_image
    from ..io.mesh import MESH_FORMATS, read_mesh

    name = name or path.name
    suffix = Path(name).suffix.lower()
    if suffix in MESH_FORMATS:
        return studio.add_document(name, "mesh", source, path=path, mesh=read_mesh(path))
    pixels = read_image(path)
    return studio.add_document(name, guess_kind(pixels), source, path=path, pixels=pixels)


@route("GET", "/api/state")
def state(studio: Studio, request) -> Response:
    with studio.lock:
        documents = [document.describe() for document in studio.documents.values()]
    return Response.json(
        {"documents": documents, "filters": list(FILTERS), "borders": list(BORDERS), "max_upload": studio.max_upload}
    )


@route("POST", "/api/upload")
def upload(studio: Studio, request) -> Response:
    name = request.query.get("name") or "upload"
    path = studio.private_path(name)
    path.write_bytes(request.body)
    try:
        document = open_file(studio, path, source="upload", name=Path(name).name)
    except NormaltoolsError as error:
        path.unlink(missing_ok=True)
        raise StudioError(400, f"{Path(name).name}: {error}") from None
    return Response.json(document.describe())


def _texels(document: Document, encoded: np.ndarray, seconds: float) -> Response:
    return Response.binary(
        encoded,
        X_Width=encoded.shape[1],
        X_Height=encoded.shape[0],
        X_Channels=encoded.shape[2],
        X_Format="rgba8",
        X_Compute_Ms=f"{seconds * 1e3:.2f}",
        X_Document=document.id,
    )


@route("POST", "/api/height2normal")
def height2normal(studio: Studio, request) -> Response:
    """Body: {"id", "strength", "filter", "border", "y", "channel", "invert_height"} → RGBA8 texels
    of the encoded map; the result is kept as a "normal" document (``X-Document``)."""
    from ..height import height_to_normal_map

    options = request.json()
    source = studio.document(options.pop("id", None), kind="height")
    allowed = {"strength", "filter", "border", "y", "channel", "invert_height"}
    unknown = set(options) - allowed
    if unknown:
        raise StudioError(400, f"unknown options {', '.join(sorted(unknown))}; known: {', '.join(sorted(allowed))}")
    with studio.compute_lock:
        clock = time.perf_counter()
        encoded = height_to_normal_map(source.pixels, alpha=True, bits=8, backend=studio.backend, **options)
        seconds = time.perf_counter() - clock
    result = studio.result_document(f"{Path(source.name).stem}_normal.png", "normal", encoded, source, options)
    return _texels(result, encoded, seconds)
