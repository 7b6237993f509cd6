"""The studio's API for images: opening files, uploads, the operations of the commands
(height → normal, inspect and repair, blend, normal → height, curvature), texels for the page,
export and download.

Texels go to the page as raw bytes (``application/octet-stream``, RGBA8, row 0 the top row) with
``X-Width``, ``X-Height``, ``X-Channels`` (4), ``X-Format`` ("rgba8"), ``X-Document`` (the
document they show) and ``X-Compute-Ms`` (the library call's time; 0 for stored texels). What an
image's texels show (docs/studio.md, "API"):

- a normal map: its stored RGB codes at 8 bits (integers ``rint(code / max · 255)``, floats
  ``rint(clip(v, 0, 1) · 255)``; two-channel maps R, G with B = 0); alpha always opaque;
- a height map as grey: its height (``height_from_image``, luminance) in [0, 1] as heights are
  read (integers / max, floats as they are, clipped to [0, 1]) times 255, rounded;
- an integrated height (normal → height): minimum black, maximum white (the 16-bit PNG's codes
  of ``normal2height``, / 257, rounded);
- a curvature: the 8-bit mask ``normaltools curvature`` writes (0.5 + 0.5·clip(G·κ, −1, 1)).

Every result is what the command writes: ``height2normal``'s codes bit for bit, ``inspect
--fix``'s repaired map, ``blend``'s, ``normal2height``'s and ``curvature``'s outputs; export
writes files through the same library writers the commands call (``write_image``,
``write_normal_texture`` / ``write_scalar_texture`` by way of ``cli/texture_output.py``), so each
is staged, verified and published, or not written at all.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import re
import time
from pathlib import Path

import numpy as np

from ..choices import (
    BLEND_METHODS,
    BORDERS,
    CHANNELS,
    CURVATURE_BORDERS,
    ENCODINGS,
    FILTERS,
    INTEGRATION_BORDERS,
    MIP_FILTERS,
    Y_CONVENTIONS,
)
from ..errors import NormaltoolsError, UsageError
from ..height import DEFAULT_STRENGTH
from ..height_filters import DEFAULT_FILTER
from ..integrate import DEFAULT_STRENGTH as INTEGRATION_STRENGTH
from ..json_values import json_ready
from .server import Document, Response, Studio, StudioError, open_file, route

__all__ = [
    "BLEND_DEFAULTS",
    "CURVATURE_DEFAULTS",
    "EXPORT_DEFAULTS",
    "FIXES",
    "HEIGHT2NORMAL_DEFAULTS",
    "IMAGE_CONTAINERS",
    "NORMAL2HEIGHT_DEFAULTS",
    "QUALITIES",
    "TEXTURE_CONTAINERS",
    "blend",
    "curvature",
    "download",
    "export",
    "fix",
    "height2normal",
    "inspect",
    "normal2height",
    "reduce_for_display",
    "state",
    "texels",
    "texels_of",
    "upload",
    "write_document",
]

#: Image containers export writes → the storages each holds (``--bits``), the default first.
IMAGE_CONTAINERS = {"png": ("8", "16"), "exr": ("half", "float"), "tif": ("8", "16", "float")}
#: GPU texture containers export writes (``--format`` picks the texel or block format).
TEXTURE_CONTAINERS = ("dds", "ktx2")
#: Block encoder efforts (``--quality``).
QUALITIES = ("fast", "normal", "best")

#: The options of each operation → its command's default (what the page shows first).
HEIGHT2NORMAL_DEFAULTS = {
    "strength": DEFAULT_STRENGTH,
    "filter": DEFAULT_FILTER,
    "border": "wrap",
    "y": "opengl",
    "channel": "luminance",
    "invert_height": False,
    "replace_nonfinite": None,
}
BLEND_DEFAULTS = {"method": "rnm", "strength": 1.0, "tile": [1.0, 1.0], "y": "opengl", "detail_y": None, "mask": None}
NORMAL2HEIGHT_DEFAULTS = {
    "strength": INTEGRATION_STRENGTH,
    "y": "opengl",
    "border": "wrap",
    "filter": None,
    "encoding": "rgb",
}
CURVATURE_DEFAULTS = {"scales": [1.0], "gain": 4.0, "y": "opengl", "border": "wrap", "encoding": "rgb"}


# documents


def _inputs(studio: Studio) -> list[Path]:
    """Every file the session read (named or uploaded): no export may replace one."""
    with studio.lock:
        return [document.path for document in studio.documents.values() if document.path is not None]


def _pixels(document: Document) -> np.ndarray:
    """An image document's pixels (400 for a mesh)."""
    if document.pixels is None:
        raise StudioError(400, f"{document.name} is a {document.kind}, not an image")
    return document.pixels


def _operation(document: Document) -> str | None:
    return document.details.get("operation")


# options


def _options(request, defaults: dict, *, required=("id",)) -> tuple[dict, dict]:
    """(the identifiers named in ``required``, the operation's options over ``defaults``);
    an unknown field is refused (a typo is not silently ignored)."""
    body = request.json()
    ids = {}
    for key in required:
        if key not in body:
            raise StudioError(400, f"the request needs {key!r} (a document id)")
        ids[key] = body.pop(key)
    unknown = set(body) - set(defaults)
    if unknown:
        raise StudioError(
            400, f"unknown options {', '.join(sorted(unknown))}; known: {', '.join(sorted(defaults)) or 'none'}"
        )
    return ids, {**defaults, **body}


def _number(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise StudioError(400, f"{name} must be a finite number, not {value!r}")
    return float(value)


def _choice(value, choices, name: str) -> str:
    if value not in choices:
        raise StudioError(400, f"{name} must be one of {', '.join(choices)}, not {value!r}")
    return value


# texels


def _rgba(rgb8: np.ndarray) -> np.ndarray:
    """(H, W, 1..3) uint8 → (H, W, 4) uint8 with opaque alpha (grey repeated; two channels: B = 0)."""
    height, width, channels = rgb8.shape
    out = np.empty((height, width, 4), np.uint8)
    if channels == 1:
        out[:, :, :3] = rgb8
    else:
        out[:, :, :channels] = rgb8[:, :, :3]
        if channels == 2:
            out[:, :, 2] = 0
    out[:, :, 3] = 255
    return out


def _to8(values: np.ndarray) -> np.ndarray:
    """Stored values → 8-bit codes: uint8 as they are, other integers ``rint(code / max · 255)``,
    floats ``rint(clip(v, 0, 1) · 255)``."""
    if values.dtype == np.uint8:
        return values
    if values.dtype.kind == "u":
        scaled = values.astype(np.float64) * (255.0 / np.iinfo(values.dtype).max)
    else:
        scaled = np.clip(np.nan_to_num(values.astype(np.float64), nan=0.0), 0.0, 1.0) * 255.0
    return np.rint(scaled).astype(np.uint8)


def texels_of(document: Document) -> np.ndarray:
    """The RGBA8 texels the page shows for an image document (module docstring)."""
    from ..curvature import curvature_mask
    from ..height import height_from_image, unit_heights
    from ..integrate import quantize_height

    pixels = _pixels(document)
    if document.kind == "normal":
        stored = pixels[:, :, :3] if pixels.shape[2] >= 3 else pixels[:, :, :2]
        return _rgba(_to8(stored))
    if document.kind == "curvature":
        gain = document.details["options"]["gain"]
        mask = curvature_mask(pixels[:, :, 0], gain=gain)
        return _rgba(np.rint(mask * 255).astype(np.uint8)[:, :, None])
    if _operation(document) == "normal2height":
        codes = quantize_height(pixels[:, :, 0]).codes
        return _rgba(np.rint(codes.astype(np.float64) / 257.0).astype(np.uint8)[:, :, None])
    if pixels.dtype == np.uint8 and pixels.shape[2] == 1:
        return _rgba(pixels)
    height = unit_heights(height_from_image(pixels))
    return _rgba(_to8(np.asarray(height, np.float32))[:, :, None])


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


# state, upload, texels


def _texture_formats() -> dict:
    from ..blocks import TEXTURE_FORMATS
    from ..io.dds import check_dds_format
    from ..io.ktx2 import check_ktx2_format

    described = {}
    for name, spec in TEXTURE_FORMATS.items():
        containers = []
        for container in ("dds", "ktx2"):
            try:
                if container == "ktx2":
                    check_ktx2_format("x.ktx2", name)
                else:
                    check_dds_format("x.dds", name, legacy=False)
            except NormaltoolsError:
                continue
            containers.append(container)
        described[name] = {
            "description": spec.description,
            "normals": spec.normals,
            "block": spec.block,
            "encoding": spec.encoding,
            "containers": containers,
        }
    return described


@route("GET", "/api/state")
def state(studio: Studio, request) -> Response:
    """The documents and every choice the page offers (names → what they mean)."""
    from ..blocks import TEXTURE_FORMATS

    with studio.lock:
        documents = [document.describe() for document in studio.documents.values()]
    return Response.json(
        {
            "documents": documents,
            "filters": list(FILTERS),
            "borders": list(BORDERS),
            "channels": list(CHANNELS),
            "conventions": list(Y_CONVENTIONS),
            "y_conventions": list(Y_CONVENTIONS),
            "encodings": list(ENCODINGS),
            "blend_methods": list(BLEND_METHODS),
            "integration_borders": list(INTEGRATION_BORDERS),
            "curvature_borders": list(CURVATURE_BORDERS),
            "descriptions": {
                "filters": dict(FILTERS),
                "borders": dict(BORDERS),
                "channels": dict(CHANNELS),
                "conventions": dict(Y_CONVENTIONS),
                "encodings": {name: text for name, (_, text) in ENCODINGS.items()},
                "blend_methods": dict(BLEND_METHODS),
                "integration_borders": dict(INTEGRATION_BORDERS),
                "curvature_borders": dict(CURVATURE_BORDERS),
            },
            "defaults": {
                "height2normal": HEIGHT2NORMAL_DEFAULTS,
                "blend": BLEND_DEFAULTS,
                "normal2height": NORMAL2HEIGHT_DEFAULTS,
                "curvature": CURVATURE_DEFAULTS,
            },
            "export": {
                "images": {name: list(bits) for name, bits in IMAGE_CONTAINERS.items()},
                "textures": list(TEXTURE_CONTAINERS),
                "texture_formats": _texture_formats(),
                "default_texture_format": "bc5",
                "mips": [False, True],
                "mip_filters": list(MIP_FILTERS),
                "qualities": list(QUALITIES),
            },
            "texture_formats": list(TEXTURE_FORMATS),
            "max_upload": studio.max_upload,
        }
    )


@route("POST", "/api/upload")
def upload(studio: Studio, request) -> Response:
    """Body: the file's bytes; ``?name=N`` (its name: the extension says what it is),
    ``&kind=height|normal`` (optional: overrides the guess). Kept in the private folder; a
    file that is neither a readable image nor a mesh is refused and removed."""
    name = Path(request.query.get("name") or "upload").name or "upload"
    kind = request.query.get("kind") or None
    path = studio.private_path(name)
    try:
        descriptor = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
        with os.fdopen(descriptor, "wb") as file:
            file.write(request.body)
        document = open_file(studio, path, source="upload", name=name, kind=kind)
    except StudioError:
        path.unlink(missing_ok=True)
        raise
    except Exception as error:  # whatever a reader says of a hostile file: one line, nothing kept
        from ..native import one_line

        path.unlink(missing_ok=True)
        message = str(error) if isinstance(error, NormaltoolsError) else one_line(error)
        message = _first_line(message.replace(str(path), name))
        message = message[len(name) + 2 :] if message.startswith(f"{name}: ") else message
        raise StudioError(400, f"{name}: {message}") from None
    return Response.json(document.describe())


def _first_line(message: str) -> str:
    lines = message.strip().splitlines()
    return " ".join(lines[0].split()) if lines else "not a readable image or mesh"


@route("GET", "/api/texels")
def texels(studio: Studio, request) -> Response:
    """``?id=`` → the RGBA8 texels of an image document (module docstring)."""
    document = studio.document(request.query.get("id"))
    return _texels(document, texels_of(document), 0.0)


# height → normal


@route("POST", "/api/height2normal")
def height2normal(studio: Studio, request) -> Response:
    """Body: {"id", "strength", "filter", "border", "y", "channel", "invert_height",
    "replace_nonfinite"} → RGBA8 texels of the encoded map (``height2normal``'s 8-bit codes);
    the result is kept as a "normal" document (``X-Document``)."""
    from ..height import HeightOptions, height_to_normal_map

    ids, options = _options(request, HEIGHT2NORMAL_DEFAULTS)
    source = studio.document(ids["id"], kind="height")
    checked = HeightOptions(**options)  # one UsageError naming the first bad option
    with studio.compute_lock:
        clock = time.perf_counter()
        encoded = height_to_normal_map(
            _pixels(source), alpha=True, bits=8, backend=studio.backend, **checked.keywords()
        )
        seconds = time.perf_counter() - clock
        result = studio.result_document(
            f"{Path(source.name).stem}_normal.png",
            "normal",
            encoded,
            source,
            checked.keywords(),
            operation="height2normal",
        )
        result.details.update(operation="height2normal", source=source.id)
    reduction = _reduction(request, encoded.shape)
    if reduction == 1:
        return _texels(result, encoded, seconds)
    response = _texels(result, reduce_for_display(encoded, reduction), seconds)
    response.headers.update({"X-Reduced": str(reduction), "X-Full-Width": str(encoded.shape[1])})
    response.headers["X-Full-Height"] = str(encoded.shape[0])
    return response


def _reduction(request, shape) -> int:
    """``?preview=W,H`` (the 2D view's size in device pixels) → the whole factor f ≥ 1 by which
    the map can shrink and still give every displayed pixel at least one texel of its own when
    it is fitted into W × H (f = ⌊max(width/W, height/H)⌋); 1 without ``preview``."""
    value = request.query.get("preview")
    if value is None:
        return 1
    try:
        width, height = (int(part) for part in value.split(","))
    except ValueError:
        raise StudioError(400, f"preview must be W,H in device pixels, not {value!r}") from None
    if width < 1 or height < 1:
        raise StudioError(400, f"preview must be W,H of at least 1 pixel each, not {value!r}")
    return max(1, int(max(shape[1] / width, shape[0] / height)))


def reduce_for_display(texels: np.ndarray, factor: int) -> np.ndarray:
    """RGBA8 texels shrunk by ``factor`` for the 2D view while a slider moves: each displayed
    texel the rounded mean of a factor × factor block (OpenCV's area resampling at a whole
    factor); at a ragged right or bottom edge the last block is filled out by repeating the
    last column or row. The map itself is never reduced: the page fetches it whole
    (``/api/texels``) once the slider rests."""
    import cv2

    height, width = texels.shape[:2]
    size = (-(-width // factor), -(-height // factor))
    pad_rows, pad_columns = size[1] * factor - height, size[0] * factor - width
    if pad_rows or pad_columns:
        texels = cv2.copyMakeBorder(texels, 0, pad_rows, 0, pad_columns, cv2.BORDER_REPLICATE)
    return cv2.resize(texels, size, interpolation=cv2.INTER_AREA)


# inspect and repair

#: The fixes /api/inspect may offer → what each does (all are ``repair_normal_map``).
FIXES = {
    "repair": "repair all findings: undo sRGB, green to OpenGL, renormalize (inspect --fix OUT)",
    "repair-directx": "repair all findings, green to DirectX (inspect --fix OUT --fix-y directx)",
    "undo-srgb": "undo the sRGB transfer only (and renormalize)",
    "flip-green": "flip green: OpenGL ↔ DirectX (and renormalize)",
    "renormalize": "rescale the vectors to unit length only",
}


def _report(studio: Studio, document: Document):
    from ..inspect import inspect_normal_map

    report = document.details.get("report")
    if report is None:
        with studio.compute_lock:
            report = inspect_normal_map(_pixels(document), backend=studio.backend)
        document.details["report"] = report
    return report


def _applicable_fixes(report) -> list[dict]:
    if report.encoding.verdict not in ("rgb", "xy", "oct"):
        return []
    convention, srgb = report.convention.verdict, report.srgb.verdict
    fixes = []
    if srgb != "none" or convention == "directx" or report.statistics.figures.get("median_length_error", 0) > 0:
        fixes.append("repair")
    if convention != "directx" or srgb != "none":
        fixes.append("repair-directx")
    if srgb != "none":
        fixes.append("undo-srgb")
    fixes += ["flip-green", "renormalize"]
    return [{"fix": name, "label": FIXES[name]} for name in fixes]


@route("POST", "/api/inspect")
def inspect(studio: Studio, request) -> Response:
    """Body: {"id"} → {"report": inspect's JSON report, "summary": its text, "fixes": [...]}."""
    ids, _ = _options(request, {})
    document = studio.document(ids["id"], kind="normal")
    report = _report(studio, document)
    return Response.json(
        {
            "id": document.id,
            "report": json_ready(report.to_dict()),
            "summary": report.summary(),
            "fixes": _applicable_fixes(report),
        }
    )


def _fixed(image, report, fix: str, backend):
    """``repair_normal_map`` with the findings ``fix`` repairs (the others read as harmless)."""
    from ..inspect import Finding, repair_normal_map

    none, unknown = Finding("none", 1.0), Finding("unknown", 0.0)
    if fix == "repair":
        return repair_normal_map(image, report, y="opengl", backend=backend)
    if fix == "repair-directx":
        return repair_normal_map(image, report, y="directx", backend=backend)
    if fix == "undo-srgb":
        return repair_normal_map(image, dataclasses.replace(report, convention=unknown), backend=backend)
    if fix == "flip-green":  # read as DirectX, wanted as OpenGL: green negated whatever the map is
        flipped = dataclasses.replace(report, srgb=none, convention=Finding("directx", 1.0))
        return repair_normal_map(image, flipped, y="opengl", backend=backend)
    if fix == "renormalize":
        return repair_normal_map(image, dataclasses.replace(report, srgb=none, convention=unknown), backend=backend)
    raise StudioError(400, f"fix must be one of {', '.join(FIXES)}, not {fix!r}")


@route("POST", "/api/fix")
def fix(studio: Studio, request) -> Response:
    """Body: {"id", "fix"} → the new "normal" document holding the repaired map (its storage the
    input's, as ``inspect --fix`` writes it; its texels by /api/texels), as /api/state lists
    documents, with "fix" and "compute_ms"."""
    ids, options = _options(request, {"fix": "repair"})
    document = studio.document(ids["id"], kind="normal")
    name = _choice(options["fix"], tuple(FIXES), "fix")
    report = _report(studio, document)
    with studio.compute_lock:
        clock = time.perf_counter()
        repaired = _fixed(_pixels(document), report, name, studio.backend)
        seconds = time.perf_counter() - clock
        result = studio.result_document(
            f"{Path(document.name).stem}_fixed.png", "normal", repaired, document, {"fix": name}, operation="fix"
        )
        result.details.update(operation="fix", source=document.id)
    result.details.pop("report", None)  # the report was of the map the result replaces
    return Response.json({**result.describe(), "fix": name, "compute_ms": round(seconds * 1e3, 2)})


# blend


def _stored_normals(document: Document, encoding: str, backend):
    from ..fields import normals_from_image

    if "normals" in document.details and encoding == "rgb":  # a texture's decoded normals
        return document.details["normals"].copy()
    try:
        return normals_from_image(_pixels(document), encoding=encoding, backend=backend)
    except NormaltoolsError as error:
        raise type(error)(f"{document.name}: {error}") from None


@route("POST", "/api/blend")
def blend(studio: Studio, request) -> Response:
    """Body: {"base", "detail", "method", "strength", "tile": [u, v], "y", "detail_y", "mask"
    (a height document's id, optional)} → RGBA8 texels of ``normaltools blend``'s output (stored
    at the base's 8 or 16 bits), kept as a "normal" document."""
    from ..blend import blend_normals, check_blend_options
    from ..codec import encode_normals

    ids, options = _options(request, BLEND_DEFAULTS, required=("base", "detail"))
    base = studio.document(ids["base"], kind="normal")
    detail = studio.document(ids["detail"], kind="normal")
    tile = options["tile"]
    if isinstance(tile, (int, float)) and not isinstance(tile, bool):
        tile = [tile, tile]  # one number: as many repeats across as down
    if not isinstance(tile, (list, tuple)) or len(tile) != 2:
        raise StudioError(400, f"tile must be [u, v] or one number, not {tile!r}")
    tile = tuple(_number(value, "tile") for value in tile)
    strength = _number(options["strength"], "strength")
    check_blend_options(
        method=options["method"], strength=strength, tile=tile, y=options["y"], detail_y=options["detail_y"]
    )
    mask = None
    if options["mask"] is not None:
        mask = _pixels(studio.document(options["mask"]))[:, :, 0]
    bits = 16 if _pixels(base).dtype == np.uint16 else 8  # the command's PNG: the base's storage
    with studio.compute_lock:
        clock = time.perf_counter()
        blended = blend_normals(
            _stored_normals(base, "rgb", studio.backend),
            _stored_normals(detail, "rgb", studio.backend),
            method=options["method"],
            strength=strength,
            mask=mask,
            tile=tile,
            y=options["y"],
            detail_y=options["detail_y"],
            backend=studio.backend,
        )
        encoded = encode_normals(blended, bits=bits, backend=studio.backend)
        seconds = time.perf_counter() - clock
        kept = {**options, "tile": list(tile), "strength": strength, "detail": detail.id}
        result = studio.result_document(
            f"{Path(base.name).stem}_blend.png", "normal", encoded, base, kept, operation="blend"
        )
        result.details.update(operation="blend", source=base.id)
    return _texels(result, texels_of(result), seconds)


# normal → height, curvature


@route("POST", "/api/normal2height")
def normal2height(studio: Studio, request) -> Response:
    """Body: {"id", "strength", "y", "border", "filter", "encoding"} → grey RGBA8 texels of the
    integrated height (minimum black, maximum white); the float heights are kept as a "height"
    document (``X-Document``), whose export writes what ``normaltools normal2height`` writes.
    ``X-Residual``: the integration's residual."""
    from ..integrate import check_integration_options, normal_to_height

    ids, options = _options(request, NORMAL2HEIGHT_DEFAULTS)
    document = studio.document(ids["id"], kind="normal")
    strength = _number(options["strength"], "strength")
    check_integration_options(strength=strength, y=options["y"], border=options["border"], filter=options["filter"])
    encoding = _choice(options["encoding"], tuple(ENCODINGS), "encoding")
    with studio.compute_lock:
        clock = time.perf_counter()
        normals = _stored_normals(document, encoding, studio.backend)
        height, report = normal_to_height(
            normals,
            strength=strength,
            y=options["y"],
            border=options["border"],
            filter=options["filter"],
            return_report=True,
            backend=studio.backend,
        )
        seconds = time.perf_counter() - clock
        pixels = np.asarray(height, np.float32)[:, :, None]
        kept = {**options, "strength": strength}
        result = studio.result_document(
            f"{Path(document.name).stem}_height.exr", "height", pixels, document, kept, operation="normal2height"
        )
        result.details.update(operation="normal2height", source=document.id, residual=float(report.residual))
    response = _texels(result, texels_of(result), seconds)
    response.headers["X-Residual"] = f"{float(report.residual):.6g}"
    return response


@route("POST", "/api/curvature")
def curvature(studio: Studio, request) -> Response:
    """Body: {"id", "scales", "gain", "y", "border", "encoding"} → RGBA8 texels of the 8-bit
    mask ``normaltools curvature`` writes; the raw κ (1/texels) is kept as a "curvature"
    document (its .exr export is the command's float output)."""
    from ..curvature import check_curvature_options, normal_curvature

    ids, options = _options(request, CURVATURE_DEFAULTS)
    document = studio.document(ids["id"], kind="normal")
    scales = options["scales"]
    if not isinstance(scales, list) or not scales:
        raise StudioError(400, f"scales must be a list of numbers, not {scales!r}")
    scales = [_number(value, "scales") for value in scales]
    gain = _number(options["gain"], "gain")
    check_curvature_options(scales=scales, y=options["y"], border=options["border"])
    encoding = _choice(options["encoding"], tuple(ENCODINGS), "encoding")
    with studio.compute_lock:
        clock = time.perf_counter()
        normals = _stored_normals(document, encoding, studio.backend)
        kappa = normal_curvature(
            normals, scales=scales, y=options["y"], border=options["border"], backend=studio.backend
        )
        seconds = time.perf_counter() - clock
        pixels = np.asarray(kappa, np.float32)[:, :, None]
        kept = {**options, "scales": scales, "gain": gain}
        result = studio.result_document(
            f"{Path(document.name).stem}_curvature.png", "curvature", pixels, document, kept, operation="curvature"
        )
        result.details.update(operation="curvature", source=document.id)
    return _texels(result, texels_of(result), seconds)


# export and download

#: The fields of an export (and a download's query) → their defaults: ``format`` None takes the
#: path's extension (bc5 for .dds/.ktx2), ``bits`` None the document's own storage where the
#: container holds it, ``border`` None the mip filter's wrap (a height → normal map: its border).
EXPORT_DEFAULTS = {
    "format": None,
    "bits": None,
    "encoding": "rgb",
    "mips": False,
    "quality": "normal",
    "mip_filter": "box",
    "border": None,
    "overwrite": False,
}


def _texture_args(texture_format: str, options: dict) -> argparse.Namespace:
    """The texture options as ``cli/texture_output.py`` takes them from the command line."""
    return argparse.Namespace(
        format=texture_format,
        quality=_choice(options["quality"], QUALITIES, "quality"),
        mips=bool(options["mips"]),
        mip_filter=_choice(options["mip_filter"], tuple(MIP_FILTERS), "mip_filter"),
        border=options["border"] or "wrap",
        dds_header="dx10",
        roughness=None,
        roughness_map=None,
        roughness_out=None,
        roughness_wanted=False,
    )


def _container_and_format(target: Path, fmt) -> tuple[str, str | None]:
    """(container: png/exr/tif/dds/ktx2 from ``target``'s extension, the texture format or None)."""
    from ..blocks import TEXTURE_FORMATS

    container = {".tiff": "tif"}.get(target.suffix.lower(), target.suffix.lower()[1:])
    if container not in (*IMAGE_CONTAINERS, *TEXTURE_CONTAINERS):
        known = ", ".join(f".{name}" for name in (*IMAGE_CONTAINERS, *TEXTURE_CONTAINERS))
        raise StudioError(400, f"{target.name}: export writes {known} files")
    if fmt is None or fmt == container:
        return container, ("bc5" if container in TEXTURE_CONTAINERS else None)
    if fmt in TEXTURE_FORMATS:
        if container not in TEXTURE_CONTAINERS:
            raise StudioError(400, f"format {fmt} is a GPU texture format: export it to a .dds or .ktx2 file")
        return container, fmt
    raise StudioError(
        400, f"format {fmt!r} does not match {target.name} (give png, exr, tif, dds, ktx2 or a texture format)"
    )


def _bits(container: str, bits, default=None):
    from ..choices import BITS

    allowed = IMAGE_CONTAINERS[container]
    chosen = str(bits) if bits is not None else (default if default in allowed else None) or allowed[0]
    if chosen not in allowed:
        raise StudioError(400, f"a .{container} file stores {', '.join(allowed)} bits, not {bits!r}")
    return BITS[chosen]


def write_document(studio: Studio, document: Document, target: Path, options: dict) -> str:
    """Write ``document`` to ``target`` as its command would (one line saying what was written).

    Normal maps made from a height write ``height2normal``'s output (images: its codes at the
    bits asked; textures: from the float normals, as the command does); other normal maps
    ``convert``'s output of the stored map; integrated heights ``normal2height``'s, curvatures
    ``curvature``'s; height files the heights in [0, 1] (``convert``'s one-channel rules).
    """
    from ..codec import STORAGE
    from ..io import check_output_path

    container, texture_format = _container_and_format(target, options["format"])
    overwrite = bool(options["overwrite"])
    inputs = _inputs(studio)
    if document.pixels is None:
        raise StudioError(400, f"{document.name} is a {document.kind}; export writes images and textures")
    if not target.parent.is_dir():
        raise StudioError(400, f"{target.parent} is not a folder; export into an existing folder")
    from ..io import same_file

    for source in inputs:
        if same_file(target, source):
            raise StudioError(400, f"{target}: that is one of the session's inputs; choose another name")
    if target.exists() and not overwrite:
        raise StudioError(409, f"{target} exists; tick overwrite to replace it")
    if texture_format is not None:
        from ..io import check_texture_output

        check_texture_output(target, format=texture_format)
        args = _texture_args(texture_format, options)
        check_output_path(target, inputs=inputs, overwrite=overwrite)
        return _write_texture(studio, document, target, args, inputs=inputs, overwrite=overwrite)
    encoding = _choice(options["encoding"], tuple(ENCODINGS), "encoding")
    if options["mips"]:
        raise StudioError(400, "mips apply to .dds and .ktx2 exports only")
    with studio.compute_lock:
        pixels, attributes = _image_pixels(studio, document, container, options["bits"], encoding)
    dtype = pixels.dtype
    check_output_path(target, inputs=inputs, dtype=dtype, overwrite=overwrite)
    from ..io import write_image

    write_image(target, pixels, inputs=inputs, attributes=attributes, overwrite=overwrite)
    storage = next(name for name, (stored, *_) in STORAGE.items() if np.dtype(stored) == dtype)
    storage = f"{storage}-bit" if isinstance(storage, int) else storage
    channels = "one channel" if pixels.shape[2] == 1 else f"{pixels.shape[2]} channels"
    return f"{pixels.shape[1]}×{pixels.shape[0]}, {channels}, {storage}"


def _image_pixels(studio: Studio, document: Document, container: str, bits, encoding: str):
    """(pixels, writer attributes) of an image export."""
    backend = studio.backend
    operation = _operation(document)
    if document.kind == "normal":
        if operation == "height2normal":  # height2normal IN OUT --bits B --encoding E
            from ..height import height_to_normal_map

            source = studio.document(document.details["source"])
            chosen = _bits(container, bits, "half" if container == "exr" else "8")
            encoded = height_to_normal_map(
                _pixels(source), encoding=encoding, bits=chosen, backend=backend, **document.details["options"]
            )
            return _blue(encoded), None
        own = {"uint8": "8", "uint16": "16", "float16": "half", "float32": "float"}[_pixels(document).dtype.name]
        chosen = _bits(container, bits, own)
        if encoding == "rgb" and str(chosen) == own and _pixels(document).shape[2] >= 3:
            return _pixels(document), None  # what blend / inspect --fix wrote
        return _blue(_convert_image(document, encoding, chosen, backend)), None
    if document.kind == "curvature":  # curvature IN OUT [--bits]
        from ..curvature import curvature_mask

        kappa = _pixels(document)[:, :, 0]
        chosen = _bits(container, bits, "float")
        if chosen in ("float", "half"):
            return kappa.astype(np.float32 if chosen == "float" else np.float16)[:, :, None], None
        largest = 255 if chosen == 8 else 65535
        mask = curvature_mask(kappa, gain=document.details["options"]["gain"])
        return np.rint(mask * largest).astype(np.uint8 if chosen == 8 else np.uint16)[:, :, None], None
    if operation == "normal2height":  # normal2height IN OUT [--bits]
        from ..integrate import quantize_height

        height = _pixels(document)[:, :, 0]
        chosen = _bits(container, bits, "float" if "float" in IMAGE_CONTAINERS[container] else "16")
        attributes = {"normaltools:residual": float(document.details["residual"])}
        if chosen == 8:
            raise StudioError(400, "integrated heights are written at 16 bits or float (8 bits band)")
        if chosen in ("float", "half"):
            return height.astype(np.float32 if chosen == "float" else np.float16)[:, :, None], attributes
        quantized = quantize_height(height)
        attributes.update(quantized.attributes())
        return quantized.codes[:, :, None] if quantized.codes.ndim == 2 else quantized.codes, attributes
    values = _unit_heights(document)  # a height map: [0, 1], as convert writes one channel
    chosen = _bits(container, bits, "16")
    if isinstance(chosen, int):
        dtype = np.uint8 if chosen == 8 else np.uint16
        stored = np.rint(np.clip(values.astype(np.float64), 0, 1) * np.iinfo(dtype).max).astype(dtype)
    else:
        stored = values.astype(np.float16 if chosen == "half" else np.float32)
    return stored[:, :, None], None


def _unit_heights(document: Document) -> np.ndarray:
    from ..height import height_from_image, unit_heights

    return np.asarray(unit_heights(height_from_image(_pixels(document))), dtype=np.float32)


def _blue(encoded):
    """Two-channel encodings go in R and G with B = 0 (as the commands write them)."""
    if encoded.shape[2] == 2:
        return np.concatenate([encoded, np.zeros_like(encoded[:, :, :1])], axis=2)
    return encoded


def _convert_image(document: Document, encoding: str, bits, backend):
    """``convert MAP OUT --encoding E --bits B``'s pixels (cli/convert.py ``_write_image``)."""
    from ..codec import encode_normals
    from ..vectors import unitize

    normals = _decoded(document, backend)
    if encoding == "oct":
        normals, valid = unitize(normals)
        normals[~valid] = (0.0, 0.0, 1.0)
    return encode_normals(normals, encoding=encoding, bits=bits, backend=backend)


def _decoded(document: Document, backend):
    """The stored map decoded as ``convert`` reads an rgb image (no renormalization)."""
    from ..codec import decode_normals
    from ..errors import InvalidDataError

    if "normals" in document.details:  # a texture's decoded normals, as convert reads them
        return document.details["normals"].copy()
    image = _pixels(document)
    if image.shape[2] < 3:
        raise InvalidDataError(f"{document.name}: {image.shape[2]} channel(s); the rgb encoding needs 3")
    try:
        normals = decode_normals(image[:, :, :3], encoding="rgb", renormalize=False, backend=backend)
    except InvalidDataError as error:
        raise InvalidDataError(f"{document.name}: {error}") from None
    return np.asarray(normals, dtype=np.float32)


def _write_texture(studio: Studio, document: Document, target: Path, args, *, inputs, overwrite) -> str:
    from ..blocks import TEXTURE_FORMATS

    # cli/ installs as normaltools.cli (pyproject.toml package-dir), which pyright of the source tree does not see
    from ..cli.texture_output import (  # pyright: ignore[reportMissingImports]
        write_scalar_output,
        write_texture_output,
    )

    spec = TEXTURE_FORMATS[args.format]
    backend = studio.backend
    operation = _operation(document)
    if document.kind == "normal":
        if not spec.normals:
            raise StudioError(400, f"{args.format} stores one channel; a normal map needs {_normal_formats()}")
        with studio.compute_lock:
            if operation == "height2normal":  # height2normal H OUT.dds: from the float normals
                from ..height import height_to_normal

                source = studio.document(document.details["source"])
                options = document.details["options"]
                normals = height_to_normal(_pixels(source), backend=backend, **options)
                args.border = options["border"]  # the mip filter reads past the edge as the filter did
            else:  # convert MAP OUT.dds
                normals = _decoded(document, backend)
            return write_texture_output(
                normals, target, args, border=args.border, inputs=inputs, backend=backend, overwrite=overwrite
            )
    if spec.normals:
        raise UsageError(f"--format {args.format} stores normals; {document.name} is a {document.kind}")
    with studio.compute_lock:
        if document.kind == "curvature":
            from ..curvature import curvature_mask

            values = curvature_mask(_pixels(document)[:, :, 0], gain=document.details["options"]["gain"])
        elif operation == "normal2height":
            values = _pixels(document)[:, :, 0]
        else:
            values = _unit_heights(document)
        return write_scalar_output(
            np.asarray(values, np.float32), target, args, inputs=inputs, backend=backend, overwrite=overwrite
        )


def _normal_formats() -> str:
    from ..blocks import NORMAL_FORMATS

    return ", ".join(NORMAL_FORMATS)


def _export_options(body: dict) -> dict:
    unknown = set(body) - set(EXPORT_DEFAULTS)
    if unknown:
        raise StudioError(
            400, f"unknown options {', '.join(sorted(unknown))}; known: {', '.join(sorted(EXPORT_DEFAULTS))}"
        )
    return {**EXPORT_DEFAULTS, **body}


@route("POST", "/api/export")
def export(studio: Studio, request) -> Response:
    """Body: {"id", "path", "format", "bits", "encoding", "mips", "quality", "mip_filter",
    "overwrite"} → {"path", "written"}: the file written as its command writes it, staged,
    verified and published (``normaltools.io.publication``). Refused in one line, nothing
    written: an existing file without "overwrite", a path that is one of the session's inputs,
    a missing folder, a format the extension does not hold."""
    body = request.json()
    document = studio.document(body.pop("id", None))
    raw = body.pop("path", None)
    if not isinstance(raw, str) or not raw or "\0" in raw:
        raise StudioError(400, "export needs a path: the file to write")
    target = Path(os.path.abspath(os.path.expanduser(raw)))
    options = _export_options(body)
    written = write_document(studio, document, target, options)
    return Response.json({"path": str(target), "written": written, "summary": written})


_SAFE_NAME = re.compile(r"[^A-Za-z0-9._-]")


@route("GET", "/api/download")
def download(studio: Studio, request) -> Response:
    """``?id=&format=png|exr|tif|dds|ktx2|<texture format>&container=dds|ktx2&bits=&mips=1...``
    (or ``format=dds|ktx2&block=<texture format>``) →
    the bytes export would write, as an attachment; built in the private folder and removed
    once read."""
    query = dict(request.query)
    document = studio.document(query.pop("id", None))
    fmt = query.pop("format", None) or "png"
    container = query.pop("container", None)
    block = query.pop("block", None)
    from ..blocks import TEXTURE_FORMATS

    if block is not None:  # format=dds|ktx2&block=bc5: the container, then the texture format
        container = _choice(fmt, TEXTURE_CONTAINERS, "format")
        fmt = _choice(block, tuple(TEXTURE_FORMATS), "block")
    elif fmt in TEXTURE_FORMATS:
        container = _choice(container or "dds", TEXTURE_CONTAINERS, "container")
    else:
        container = _choice(fmt, (*IMAGE_CONTAINERS, *TEXTURE_CONTAINERS), "format")
    query.pop("token", None)
    options = {}
    for key, value in query.items():
        if key in ("mips", "overwrite"):
            options[key] = value in ("1", "true", "yes", "on")
        else:
            options[key] = value
    options = _export_options({**options, "format": fmt, "overwrite": False})
    stem = _SAFE_NAME.sub("_", Path(document.name).stem)[:80] or "map"
    target = studio.private_path(f"{stem}.{container}")
    try:
        write_document(studio, document, target, options)
        data = target.read_bytes()
    finally:
        target.unlink(missing_ok=True)
    return Response(
        200,
        data,
        "application/octet-stream",
        {"Content-Disposition": f'attachment; filename="{stem}.{container}"'},
    )
