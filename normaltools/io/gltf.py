"""glTF 2.0 meshes (``.glb``, ``.gltf``): the writer (the document from pygltflib, the buffer
streamed view by view) and the reader of untrusted files (a checked walk of the JSON).

What a file holds: POSITION, NORMAL, TANGENT (vec4, w = handedness, glTF's
``bitangent = cross(normal, tangent.xyz) · w``, the convention used here), TEXCOORD_0 and, when
given, the normal map as the material's ``normalTexture`` (PNG or JPEG bytes embedded). glTF puts
the uv origin at the image's top-left, so TEXCOORD_0 = (u, 1 − v) of our v-up uv; the tangent
frame is unchanged (glTF's normal textures are green-up, +Y = towards the image top). ``.glb``
holds everything in one binary file; ``.gltf`` is JSON with the buffer embedded as a base64 data
URI, so it is one self-contained file too. Floats are float32, indices 32-bit unsigned.

A normal texture given as an array is encoded to PNG in memory by the package's PNG writer
(``normaltools.io.png``, the bytes ``write_image`` would write to a ``.png``). Reading, a
``.gltf`` refers to no file outside its folder (``EXTERNAL_URI_POLICY``). ``normaltools.io.mesh``
chooses this module by extension and checks the arrays on either side.

``write_baked_gltf`` writes a bake's texture set: the low mesh with its tangents and a material
with ``normalTexture`` and ``occlusionTexture`` embedded, the other maps named in its ``extras``.
"""

from __future__ import annotations

import base64
import json
import os
import struct
import urllib.parse
from pathlib import Path
from typing import TypeVar, overload

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from ..frames import Mesh
from .images import check_output_path, read_image
from .mesh_arrays import MeshFile, checked_mesh_arrays, row_blocks
from .png import png_chunks
from .publish import publication

__all__ = [
    "TEXTURE_MIME_TYPES",
    "EXTERNAL_URI_POLICY",
    "normal_texture_bytes",
    "write_gltf",
    "write_baked_gltf",
    "BAKED_TEXTURES",
    "read_gltf",
    "gltf_json",
    "MAX_NODE_VISITS",
    "MAX_PLACED_VERTICES",
]

#: What a normal texture file may be in glTF.
TEXTURE_MIME_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}

_FLOAT, _UNSIGNED_INT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_REPEAT, _LINEAR, _LINEAR_MIPMAP_LINEAR = 10497, 9729, 9987
_COMPONENT_DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
_TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


def normal_texture_bytes(normal_texture, *, max_pixels=None) -> tuple[bytes, str, tuple]:
    """The bytes to embed of a normal texture given as a PNG/JPEG path or a uint8/uint16 array.

    A file is decoded first (``read_image``): what is not a whole PNG or JPEG image is refused,
    and the MIME type comes from the bytes' signature, not from the name. An array is encoded to
    PNG in memory, by the writer and with the settings ``write_image`` uses for a ``.png``
    (``normaltools.io.png``, zlib level ``DEFAULT_LEVEL``, Paeth filter), so the bytes are those
    of the file it would write.

    Parameters
    ----------
    normal_texture : str, os.PathLike or (H, W, 3 or 4) uint8 or uint16 ndarray
    max_pixels : int, optional
        The largest texture file accepted (``read_image``'s limit).

    Returns
    -------
    tuple of (bytes, str, tuple of Path)
        The bytes, their MIME type, and the file read (none for an array): an input the mesh
        must not overwrite.
    """
    if isinstance(normal_texture, (str, os.PathLike)):
        path = Path(os.fsdecode(os.fspath(normal_texture)))
        if path.suffix.lower() not in TEXTURE_MIME_TYPES:
            raise UsageError(f"{path}: glTF normal textures must be PNG or JPEG files")
        try:
            data = path.read_bytes()
        except OSError as error:
            raise ImageFileError(f"{path}: cannot read the normal texture ({error.strerror})") from None
        mime = _image_mime(data)
        if mime is None:
            raise ImageFileError(f"{path}: not a PNG or JPEG image (its bytes start with {data[:8]!r})")
        read_image(path, max_pixels=max_pixels)  # the whole image decodes, or this raises
        return data, mime, (path,)
    pixels = np.asarray(normal_texture)
    if pixels.dtype not in (np.uint8, np.uint16) or pixels.ndim != 3 or pixels.shape[2] not in (3, 4):
        raise UsageError(
            "a normal texture array must be an encoded (H, W, 3 or 4) uint8 or uint16 image "
            f"(see encode_normals), not {pixels.dtype} {pixels.shape}"
        )
    return b"".join(png_chunks(pixels)), "image/png", ()


def write_gltf(staged, arrays, texture=None, *, binary: bool, occlusion=None, material_extras=None) -> None:
    """Write the checked mesh arrays as glTF into a staged file: the document from pygltflib,
    the buffer streamed view by view (GLB: as its BIN chunk; .gltf: base64-encoded into the data
    URI of the JSON text).

    Parameters
    ----------
    staged : normaltools.io.publish.StagedFile
        Where the bytes go (``write``).
    arrays : dict of str to ndarray or None
        ``positions``, ``indices`` and ``normals``, ``tangents``, ``uv`` (or None), as
        ``write_mesh`` checked them.
    texture : tuple, optional
        ``normal_texture_bytes``'s (bytes, MIME type, inputs): embedded as the material's
        ``normalTexture``.
    binary : bool
        GLB (True) or JSON ``.gltf`` (False).
    occlusion : tuple, optional
        (bytes, MIME type, inputs) of the ambient occlusion texture (AO in its R channel, as glTF
        reads it): embedded as the material's ``occlusionTexture`` (``write_baked_gltf``).
    material_extras : dict, optional
        JSON-serializable: the material's ``extras``.
    """
    import pygltflib as gltf

    document = gltf.GLTF2(asset=gltf.Asset(generator="normaltools", version="2.0"))
    views = []  # (byteOffset, byteLength, function yielding the view's bytes in blocks)
    blob_length = 0

    def add_view(length: int, blocks, target_kind=None) -> int:
        nonlocal blob_length
        offset = -(-blob_length // 4) * 4
        document.bufferViews.append(gltf.BufferView(buffer=0, byteOffset=offset, byteLength=length, target=target_kind))
        views.append((offset, length, blocks))
        blob_length = offset + length
        return len(document.bufferViews) - 1

    def add_accessor(values, kind, component, target_kind, *, convert=None, bounds=False) -> int:
        dtype = np.dtype("<u4" if component == _UNSIGNED_INT else "<f4")
        count = values.size // _TYPE_WIDTHS[kind]

        def blocks():
            for block in row_blocks(values):
                block = block if convert is None else convert(block)
                yield np.ascontiguousarray(block, dtype=dtype)

        view = add_view(values.size * dtype.itemsize, blocks, target_kind)
        accessor = gltf.Accessor(bufferView=view, componentType=component, count=count, type=kind)
        if bounds:
            accessor.min = values.min(axis=0).tolist()
            accessor.max = values.max(axis=0).tolist()
        document.accessors.append(accessor)
        return len(document.accessors) - 1

    def flip_v(block):  # glTF: origin at the image's top-left
        block = block.copy()
        block[:, 1] = 1 - block[:, 1]
        return block

    attributes = gltf.Attributes(POSITION=add_accessor(arrays["positions"], "VEC3", _FLOAT, _ARRAY_BUFFER, bounds=True))
    if arrays["normals"] is not None:
        attributes.NORMAL = add_accessor(arrays["normals"], "VEC3", _FLOAT, _ARRAY_BUFFER)
    if arrays["tangents"] is not None:
        attributes.TANGENT = add_accessor(arrays["tangents"], "VEC4", _FLOAT, _ARRAY_BUFFER)
    if arrays["uv"] is not None:
        attributes.TEXCOORD_0 = add_accessor(arrays["uv"], "VEC2", _FLOAT, _ARRAY_BUFFER, convert=flip_v)
    indices = add_accessor(arrays["indices"], "SCALAR", _UNSIGNED_INT, _ELEMENT_ARRAY_BUFFER)

    material = gltf.Material(
        name="normaltools",
        pbrMetallicRoughness=gltf.PbrMetallicRoughness(metallicFactor=0.0, roughnessFactor=0.5),
    )

    def add_texture(embedded) -> int:
        data, mime, _ = embedded
        if not document.samplers:
            document.samplers.append(
                gltf.Sampler(magFilter=_LINEAR, minFilter=_LINEAR_MIPMAP_LINEAR, wrapS=_REPEAT, wrapT=_REPEAT)
            )
        document.images.append(gltf.Image(bufferView=add_view(len(data), lambda: iter((data,))), mimeType=mime))
        document.textures.append(gltf.Texture(sampler=0, source=len(document.images) - 1))
        return len(document.textures) - 1

    if texture is not None:
        material.normalTexture = gltf.NormalMaterialTexture(index=add_texture(texture), scale=1.0)
    if occlusion is not None:
        material.occlusionTexture = gltf.OcclusionTextureInfo(index=add_texture(occlusion), strength=1.0)
    if material_extras is not None:
        material.extras = material_extras
    document.materials.append(material)
    document.meshes.append(
        gltf.Mesh(primitives=[gltf.Primitive(attributes=attributes, indices=indices, material=0, mode=4)])
    )
    document.nodes.append(gltf.Node(mesh=0, name="torus"))
    document.scenes.append(gltf.Scene(nodes=[0]))
    document.scene = 0
    blob_length = -(-blob_length // 4) * 4

    def blob():
        position = 0
        for offset, length, blocks in views:
            if offset > position:
                yield bytes(offset - position)
            yield from blocks()
            position = offset + length
        if blob_length > position:
            yield bytes(blob_length - position)

    if binary:
        document.buffers.append(gltf.Buffer(byteLength=blob_length))
        # pygltflib types indent as str; json.dumps takes None (no newlines)
        text = document.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")  # pyright: ignore[reportArgumentType]
        text += b" " * (-len(text) % 4)
        staged.write(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + blob_length))
        staged.write(struct.pack("<I4s", len(text), b"JSON") + text)
        staged.write(struct.pack("<I4s", blob_length, b"BIN\x00"))
        for block in blob():
            staged.write(block)
    else:
        marker = "normaltools-buffer-data"
        document.buffers.append(
            gltf.Buffer(byteLength=blob_length, uri="data:application/octet-stream;base64," + marker)
        )
        before, after = document.gltf_to_json().split(marker)
        staged.write(before.encode("utf-8"))
        pending = b""
        for block in blob():
            pending += memoryview(block).cast("B").tobytes()
            whole = len(pending) - len(pending) % 3
            staged.write(base64.b64encode(pending[:whole]))
            pending = pending[whole:]
        staged.write(base64.b64encode(pending) + after.encode("utf-8"))


#: The maps ``write_baked_gltf`` embeds, and the material slot each fills (the other maps are
#: files beside the glTF, listed in the material's ``extras``).
BAKED_TEXTURES = {"normal": "normalTexture", "ao": "occlusionTexture"}


def _occlusion_pixels(ao) -> np.ndarray:
    """AO as the pixels of a PNG whose R channel glTF reads: uint8/uint16 kept, floats in [0, 1]
    rounded to uint8; (H, W) becomes a one-channel grey image (R = G = B = AO when decoded)."""
    pixels = np.asarray(ao)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4) or 0 in pixels.shape:
        raise UsageError(f"the ao texture must be an (H, W) or (H, W, C) image, not shape {pixels.shape}")
    if np.issubdtype(pixels.dtype, np.floating):
        if not np.isfinite(pixels).all() or pixels.min() < 0 or pixels.max() > 1:
            raise UsageError("a float ao texture must hold finite values in [0, 1]")
        pixels = np.round(pixels.astype(np.float64) * 255).astype(np.uint8)
    elif pixels.dtype not in (np.uint8, np.uint16):
        raise UsageError(f"the ao texture must be uint8, uint16 or float in [0, 1], not {pixels.dtype}")
    return pixels


def _checked_relative(name, reference) -> str:
    if not isinstance(name, str) or not isinstance(reference, str) or not reference:
        raise UsageError(f"files must map map names to relative file names (str), not {name!r}: {reference!r}")
    parts = reference.replace("\\", "/").split("/")
    if os.path.isabs(reference) or reference.startswith(("/", "\\")) or ":" in parts[0] or ".." in parts:
        raise UsageError(f"files[{name!r}] = {reference!r}: give a path relative to the glTF, inside its folder")
    return reference


def write_baked_gltf(path, mesh, *, textures, files, extras, inputs=(), overwrite=False, transaction=None) -> Path:
    """Write a baked low mesh and its texture set as a glTF 2.0 material, all or nothing.

    The file holds the mesh's POSITION, NORMAL, TANGENT (xyz and w = handedness, the basis the
    normal map was baked in: MikkTSpace is what glTF viewers assume), TEXCOORD_0 (v flipped as
    glTF wants) and one material: ``normalTexture`` (``textures["normal"]``, an OpenGL (green up)
    tangent-space map, glTF's convention) and, when given, ``occlusionTexture``
    (``textures["ao"]``, read from the R channel), both embedded as PNG in the file's buffer.
    The other maps stay files beside it: the material's ``extras`` is
    ``{"maps": files, **extras}``.

    Parameters
    ----------
    path : str or os.PathLike
        ``.glb`` or ``.gltf`` (JSON with the buffer embedded as a data URI).
    mesh : Mesh
        Positions, indices, normals, tangents (w = ±1) and uv (v up): the low mesh as baked,
        e.g. ``bake.mesh_with_tangents(low)[0]``.
    textures : dict of str to ndarray
        ``"normal"``: (H, W, 3 or 4) uint8/uint16 encoded normals (``codec.encode_normals``);
        ``"ao"`` (optional): (H, W) or (H, W, C) uint8/uint16, or float in [0, 1] (rounded to
        8 bits).
    files : dict of str to str
        Map name → the map's file name relative to the glTF's folder (no ``..``, not absolute).
    extras : dict
        JSON values added to the material's ``extras`` (e.g. the position map's bounding box);
        it may not use the key ``"maps"``.
    inputs : sequence of paths
        Files the output must not overwrite.
    overwrite : bool
        Replace an existing ``path``; without it an existing file is an error.
    transaction : normaltools.io.publish.Transaction, optional
        Stage the file in this transaction, published when its owner commits it.

    Returns
    -------
    Path

    Raises
    ------
    UsageError
        Not ``.glb``/``.gltf``, a texture missing or of the wrong kind, a name not in
        ``BAKED_TEXTURES``, file names that leave the folder, extras that are not JSON.
    InvalidDataError
        The mesh lacks normals, tangents or uv, or its arrays are malformed.
    """
    path = Path(path)
    extension = path.suffix.lower()
    if extension not in (".glb", ".gltf"):
        raise UsageError(f"{path}: a baked texture set is written as glTF; use .glb or .gltf")
    textures = dict(textures)
    unknown = sorted(set(textures) - set(BAKED_TEXTURES))
    if unknown:
        raise UsageError(
            f"write_baked_gltf embeds {', '.join(BAKED_TEXTURES)}; list {', '.join(unknown)} in files instead"
        )
    if "normal" not in textures:
        raise UsageError("write_baked_gltf needs textures['normal'], the encoded normal map")
    arrays = checked_mesh_arrays(mesh)
    for name in ("normals", "tangents", "uv"):
        if arrays[name] is None:
            raise InvalidDataError(f"{path}: a baked glTF needs the mesh's {name}; nothing written")
    if not np.all(np.abs(arrays["tangents"][:, 3]) == 1):
        raise InvalidDataError(f"{path}: tangent w must be ±1 (the handedness); nothing written")
    normal = normal_texture_bytes(textures["normal"])
    occlusion = None
    if textures.get("ao") is not None:
        occlusion = (b"".join(png_chunks(_occlusion_pixels(textures["ao"]))), "image/png", ())
    if not isinstance(files, dict) or not isinstance(extras, dict):
        raise UsageError("files and extras must be dicts")
    maps = {name: _checked_relative(name, reference) for name, reference in files.items()}
    if "maps" in extras:
        raise UsageError("extras may not use the key 'maps' (the map files go there)")
    material_extras = {"maps": maps, **extras}
    try:
        json.dumps(material_extras, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise UsageError(f"the material extras must be JSON values ({error})") from None
    check_output_path(path, inputs=tuple(inputs), overwrite=overwrite)
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            write_gltf(
                staged,
                arrays,
                normal,
                binary=extension == ".glb",
                occlusion=occlusion,
                material_extras=material_extras,
            )
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


#: How a ``.gltf`` may refer to other files: data URIs, and relative references that resolve
#: (symbolic links included) inside the folder of the ``.gltf``. Anything else (absolute paths,
#: ``../``, other schemes) is refused, so that reading an untrusted glTF reads no other file.
EXTERNAL_URI_POLICY = "data URIs and relative paths inside the glTF file's folder"

_GLB_MAGIC, _GLB_JSON, _GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942
#: Accessor types and component types each attribute may have here.
_ATTRIBUTE_LAYOUT = {"POSITION": "VEC3", "NORMAL": "VEC3", "TANGENT": "VEC4", "TEXCOORD_0": "VEC2"}
_INDEX_COMPONENTS = (5121, 5123, 5125)
_TRIANGLES = 4


def read_gltf(path: Path) -> MeshFile:
    """Every triangle primitive of the meshes the default scene places, in world space (each
    node's transform applied; without a scene, the first mesh as it stands), joined into one mesh
    whose groups are their materials (or nodes: ``_joined_primitives``), and the first
    primitive's normal texture, the
    JSON walked with every field checked (pygltflib writes; reading untrusted files needs the
    checks more than an object model, so the JSON is read directly). ``read_mesh`` then checks
    the arrays.

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    MeshFile
        The mesh (uv with v up) and the normal texture's bytes and MIME type, or None.
    """
    data = path.read_bytes()
    binary_chunk = None
    if data[:4] == _GLB_MAGIC:
        document, binary_chunk = _glb_chunks(data)
    else:
        document = json.loads(data.decode("utf-8"))
    if not isinstance(document, dict):
        raise InvalidDataError("the glTF JSON is not an object")
    version = _get(document, "asset", dict, "the document").get("version")
    if not isinstance(version, str) or not version.startswith("2."):
        raise InvalidDataError(f"not glTF 2 (asset.version {version!r})")
    buffers = [
        _buffer_bytes(path, buffer, index, binary_chunk) for index, buffer in enumerate(_list(document, "buffers"))
    ]
    views = _list(document, "bufferViews")
    accessors = _list(document, "accessors")

    def view_bytes(index) -> tuple[memoryview, int | None]:
        view = _item(views, index, "bufferView")
        buffer = _item(buffers, _get(view, "buffer", int, "a bufferView"), "buffer")
        offset = _get(view, "byteOffset", int, "a bufferView", default=0)
        length = _get(view, "byteLength", int, "a bufferView")
        stride = _get(view, "byteStride", int, "a bufferView", default=None)
        if offset < 0 or length < 0 or offset + length > len(buffer):
            raise InvalidDataError(
                f"bufferView {index} ({offset} + {length} bytes) is outside its buffer of {len(buffer)} bytes"
            )
        if stride is not None and not (4 <= stride <= 252 and stride % 4 == 0):
            raise InvalidDataError(f"bufferView {index}: byteStride {stride} is not a multiple of 4 in 4..252")
        return buffer[offset : offset + length], stride

    def accessor_values(index, name, kind, components):
        accessor = _item(accessors, index, "accessor")
        what = f"accessor {index} ({name})"
        if "sparse" in accessor:
            raise InvalidDataError(f"{what}: sparse accessors are not supported")
        component = _get(accessor, "componentType", int, what)
        if component not in components:
            raise InvalidDataError(f"{what}: componentType {component} is not one of {components}")
        if accessor.get("type") != kind:
            raise InvalidDataError(f"{what}: type {accessor.get('type')!r}, expected {kind!r}")
        count = _get(accessor, "count", int, what)
        if count < 0:
            raise InvalidDataError(f"{what}: count {count} is negative")
        data, stride = view_bytes(_get(accessor, "bufferView", int, what))
        offset = _get(accessor, "byteOffset", int, what, default=0)
        dtype = np.dtype(_COMPONENT_DTYPES[component]).newbyteorder("<")
        width = _TYPE_WIDTHS[kind]
        element = dtype.itemsize * width
        stride = element if stride is None else stride
        if offset < 0 or offset % dtype.itemsize or stride < element:
            raise InvalidDataError(
                f"{what}: byteOffset {offset} / byteStride {stride} do not fit "
                f"{kind} of {dtype.itemsize}-byte components"
            )
        needed = offset + (stride * (count - 1) + element if count else 0)
        if needed > len(data):
            raise InvalidDataError(f"{what}: {count} elements need {needed} bytes of a {len(data)}-byte bufferView")
        values = np.ndarray((count, width), dtype=dtype, buffer=data, offset=offset, strides=(stride, dtype.itemsize))
        return values.astype(dtype.newbyteorder("="))

    meshes = _list(document, "meshes")
    if not meshes:
        raise InvalidDataError("the glTF has no mesh")

    def triangle_primitives(mesh_index):
        """(arrays, indices, material) of each triangle primitive of a mesh."""
        primitives = _get(_item(meshes, mesh_index, "mesh"), "primitives", list, f"mesh {mesh_index}")
        _item(primitives, 0, "primitive")
        found = []
        for number in range(len(primitives)):
            what = f"primitive {number}"
            primitive = _item(primitives, number, "primitive")
            if _get(primitive, "mode", int, what, default=_TRIANGLES) != _TRIANGLES:
                continue  # lines and points have no surface to bake
            attributes = _get(primitive, "attributes", dict, what)
            if "POSITION" not in attributes:
                raise InvalidDataError(f"{what} has no POSITION")
            arrays = {}
            for name, kind in _ATTRIBUTE_LAYOUT.items():
                if name in attributes:
                    arrays[name] = accessor_values(_get(attributes, name, int, "attributes"), name, kind, (_FLOAT,))
            if "indices" in primitive:
                indices = accessor_values(
                    _get(primitive, "indices", int, what), "indices", "SCALAR", _INDEX_COMPONENTS
                ).ravel()
            else:  # non-indexed triangles: vertices 0, 1, 2, 3, ...
                indices = np.arange(len(arrays["POSITION"]), dtype=np.int64)
            if len(indices) % 3:
                raise InvalidDataError(f"{len(indices)} indices are not whole triangles")
            if len(indices) and int(indices.max()) >= len(arrays["POSITION"]):
                raise InvalidDataError(
                    f"index {int(indices.max())} refers to a vertex that does not exist ({len(arrays['POSITION'])} vertices)"
                )
            found.append((arrays, indices, _get(primitive, "material", int, what, default=None)))
        return found

    instances = _mesh_instances(document, len(meshes))
    first_mesh = instances[0][0]
    parts = []  # (arrays, indices, material, instance name) of each triangle primitive, placed
    read = {}
    for mesh_index, matrix, name in instances:
        if mesh_index not in read:
            read[mesh_index] = triangle_primitives(mesh_index)
        for arrays, indices, material in read[mesh_index]:
            arrays, indices = _placed(arrays, indices, matrix)
            parts.append((arrays, indices, material, name))
    if not parts:
        raise InvalidDataError("only triangle primitives (mode 4) are supported")
    placed_vertices = sum(len(arrays["POSITION"]) for arrays, *_ in parts)
    if placed_vertices > MAX_PLACED_VERTICES:
        raise InvalidDataError(
            f"the scene places {placed_vertices:,} vertices, more than the {MAX_PLACED_VERTICES:,} read"
        )
    primitives = _get(_item(meshes, first_mesh, "mesh"), "primitives", list, f"mesh {first_mesh}")
    mesh = _joined_primitives(parts, _list(document, "materials"))
    primitive = _item(primitives, 0, "primitive")
    texture = mime = None
    material_index = _get(primitive, "material", int, "primitive 0", default=None)
    if material_index is not None:
        material = _item(_list(document, "materials"), material_index, "material")
        normal_texture = _get(material, "normalTexture", dict, "material", default=None)
        if normal_texture is not None:
            texture_info = _item(
                _list(document, "textures"), _get(normal_texture, "index", int, "normalTexture"), "texture"
            )
            image = _item(_list(document, "images"), _get(texture_info, "source", int, "texture"), "image")
            if "bufferView" in image:
                texture = bytes(view_bytes(_get(image, "bufferView", int, "image"))[0])
            else:
                texture = _uri_bytes(path, _get(image, "uri", str, "image"), "image")
            mime = _image_mime(texture)
            if mime is None:
                raise InvalidDataError("the normal texture is neither PNG nor JPEG")
    return MeshFile(mesh, texture, mime)


#: The most node visits a scene walk makes: a node graph that reuses nodes could otherwise ask
#: for exponentially many mesh instances.
MAX_NODE_VISITS = 1 << 16
#: The most vertices the placed meshes may hold together (a small file can place one mesh many
#: times): 2²⁶, 0.8 GB of float32 positions.
MAX_PLACED_VERTICES = 1 << 26


def _mesh_instances(document: dict, mesh_count: int) -> list:
    """(mesh index, 4 × 4 float64 world matrix or None for the identity, name) of every mesh the
    default scene's node tree places (glTF 2.0: a node's matrix, or T · R · S, times its
    parent's); without scenes or nodes placing a mesh, mesh 0 as it stands."""
    nodes = _list(document, "nodes")
    scenes = _list(document, "scenes")
    instances = []
    if scenes:
        scene = _item(scenes, _get(document, "scene", int, "the document", default=0), "scene")
        visits = 0

        def walk(index, parent, path):
            nonlocal visits
            visits += 1
            if visits > MAX_NODE_VISITS or index in path:
                raise InvalidDataError("the glTF node tree has a cycle or more than 65,536 node visits")
            node = _item(nodes, index, "node")
            world = parent @ _node_matrix(node, index)
            if "mesh" in node:
                mesh = _get(node, "mesh", int, f"node {index}")
                _item(_list(document, "meshes"), mesh, "mesh")
                name = node.get("name") if isinstance(node.get("name"), str) else None
                instances.append((mesh, None if np.array_equal(world, np.eye(4)) else world, name or f"node {index}"))
            for child in _get(node, "children", list, f"node {index}", default=[]):
                walk(child, world, path | {index})

        for root in _get(scene, "nodes", list, "the scene", default=[]):
            walk(root, np.eye(4), frozenset())
    if not instances:
        if mesh_count == 0:
            raise InvalidDataError("the glTF has no mesh")
        instances.append((0, None, "mesh 0"))
    return instances


def _node_matrix(node: dict, index: int) -> np.ndarray:
    """A node's local transform: its ``matrix`` (column-major) or translation · rotation · scale."""
    what = f"node {index}"

    def numbers(key, count, default):
        values = _get(node, key, list, what, default=None)
        if values is None:
            return np.array(default, np.float64)
        if len(values) != count or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise InvalidDataError(f"{what}: {key} must be {count} numbers")
        values = np.array(values, np.float64)
        if not np.isfinite(values).all():
            raise InvalidDataError(f"{what}: {key} is not finite")
        return values

    if "matrix" in node:
        return numbers("matrix", 16, np.eye(4).ravel()).reshape(4, 4).T
    x, y, z, w = numbers("rotation", 4, (0, 0, 0, 1))
    length = float(np.sqrt(x * x + y * y + z * z + w * w))
    if not length > 0:
        raise InvalidDataError(f"{what}: rotation is a zero quaternion")
    x, y, z, w = x / length, y / length, z / length, w / length
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * numbers("scale", 3, (1, 1, 1))
    matrix[:3, 3] = numbers("translation", 3, (0, 0, 0))
    return matrix


def _placed(arrays: dict, indices, matrix):
    """A primitive's arrays in world space: positions by the matrix, normals by its inverse
    transpose and tangents by it (both renormalized), w and the winding flipped where it mirrors."""
    if matrix is None:
        return arrays, indices
    linear = matrix[:3, :3]
    determinant = float(np.linalg.det(linear))
    if not (np.isfinite(determinant) and determinant != 0):
        raise InvalidDataError("a node's transform is singular: its mesh has no extent")
    placed = dict(arrays)
    placed["POSITION"] = arrays["POSITION"].astype(np.float64) @ linear.T + matrix[:3, 3]

    def unit(vectors):
        length = np.linalg.norm(vectors, axis=1, keepdims=True)
        return vectors / np.where(length > 0, length, 1.0)

    if "NORMAL" in arrays:
        placed["NORMAL"] = unit(arrays["NORMAL"].astype(np.float64) @ np.linalg.inv(linear))
    if "TANGENT" in arrays:
        tangents = arrays["TANGENT"].astype(np.float64)
        w = tangents[:, 3:] * (1.0 if determinant > 0 else -1.0)
        placed["TANGENT"] = np.concatenate([unit(tangents[:, :3] @ linear.T), w], axis=1)
    if determinant < 0:  # a mirror turns counter-clockwise triangles clockwise: turn them back
        indices = indices.reshape(-1, 3)[:, ::-1].ravel()
    return placed, indices


def _joined_primitives(parts, materials) -> Mesh:
    """One mesh of the placed triangle primitives, their vertices one after another; the
    attributes every primitive has (a NORMAL only some have is dropped: the bake computes them
    all). The triangles' groups: their primitive's material where the primitives name more than
    one (those of one material share a group, named by the material's ``name``), else their
    node where more than one node places a mesh, else none."""
    names = [name for name in _ATTRIBUTE_LAYOUT if all(name in arrays for arrays, *_ in parts)]
    offsets = np.cumsum([0] + [len(arrays["POSITION"]) for arrays, *_ in parts])
    joined = {name: np.concatenate([arrays[name] for arrays, *_ in parts]) for name in names}
    indices = np.concatenate([part[1].astype(np.int64) + offset for part, offset in zip(parts, offsets)])
    uv = joined.get("TEXCOORD_0")
    if uv is not None:
        uv = uv.copy()
        uv[:, 1] = 1 - uv[:, 1]
    groups = group_names = None

    def material_name(material):
        if material is None:
            return "default"
        entry = _item(materials, material, "material")
        given = entry.get("name") if isinstance(entry, dict) else None
        return given if isinstance(given, str) and given else f"material {material}"

    by_material = len({part[2] for part in parts}) > 1
    by_node = not by_material and len({part[3] for part in parts}) > 1
    if by_material or by_node:
        order = {}
        keys = [part[2] if by_material else part[3] for part in parts]
        per_part = [order.setdefault(key, len(order)) for key in keys]
        groups = np.repeat(np.array(per_part, np.int32), [len(part[1]) // 3 for part in parts])
        group_names = tuple(material_name(key) if by_material else key for key in order)
    return Mesh(
        positions=joined["POSITION"],
        indices=indices.reshape(-1, 3).astype(np.int32),
        normals=joined.get("NORMAL"),
        tangents=joined.get("TANGENT"),
        uv=uv,
        groups=groups,
        group_names=group_names,
    )


def _glb_chunks(data: bytes):
    """The JSON document and the BIN chunk (or None) of a GLB container, checked."""
    if len(data) < 20:
        raise InvalidDataError("truncated GLB header")
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise InvalidDataError(f"GLB version {version}, not 2")
    if length > len(data) or length < 20:
        raise InvalidDataError(f"the GLB header says {length} bytes, the file has {len(data)}")
    json_length, json_type = struct.unpack_from("<II", data, 12)
    if json_type != _GLB_JSON or 20 + json_length > length:
        raise InvalidDataError("the first GLB chunk is not a complete JSON chunk")
    document = json.loads(data[20 : 20 + json_length].decode("utf-8"))
    offset = 20 + json_length + (-json_length % 4)
    binary = None
    if offset + 8 <= length:
        binary_length, binary_type = struct.unpack_from("<II", data, offset)
        if binary_type == _GLB_BIN:
            if offset + 8 + binary_length > length:
                raise InvalidDataError("the GLB binary chunk is truncated")
            binary = memoryview(data)[offset + 8 : offset + 8 + binary_length]
    return document, binary


def _buffer_bytes(path: Path, buffer, index: int, binary_chunk) -> memoryview:
    if not isinstance(buffer, dict):
        raise InvalidDataError(f"buffer {index} is not an object")
    length = _get(buffer, "byteLength", int, f"buffer {index}")
    if "uri" in buffer:
        data = memoryview(
            _uri_bytes(path, _get(buffer, "uri", str, f"buffer {index}"), f"buffer {index}", limit=length)
        )
    elif index == 0 and binary_chunk is not None:
        data = binary_chunk
    else:
        raise InvalidDataError(f"buffer {index} has no uri and there is no GLB binary chunk")
    if length < 0 or len(data) < length:
        raise InvalidDataError(f"buffer {index} has {len(data)} bytes, fewer than its byteLength {length}")
    return data[:length]


def _uri_bytes(path: Path, uri: str, what: str, *, limit=None) -> bytes:
    """The bytes a glTF URI refers to, under ``EXTERNAL_URI_POLICY``."""
    if uri.startswith("data:"):
        header, comma, payload = uri.partition(",")
        if not comma or not header.endswith(";base64"):
            raise InvalidDataError(f"{what}: only base64 data URIs are supported")
        return base64.b64decode(payload, validate=True)
    parsed = urllib.parse.urlsplit(uri)
    relative = urllib.parse.unquote(parsed.path)
    folder = path.resolve().parent
    if parsed.scheme or parsed.netloc or not relative or os.path.isabs(relative) or "\0" in relative:
        raise ImageFileError(f"{path}: {what} refers to {uri!r}; only {EXTERNAL_URI_POLICY} are read")
    target = (folder / relative).resolve()
    if not target.is_relative_to(folder) or target == folder:
        raise ImageFileError(
            f"{path}: {what} refers to {uri!r}, outside the glTF's folder; only {EXTERNAL_URI_POLICY} are read"
        )
    if not target.is_file():
        raise ImageFileError(f"{path}: {what} refers to {uri!r}, which is not a file there")
    with open(target, "rb") as stream:
        # What was opened, checked again (Linux): a link swapped in since the check is refused.
        try:
            opened = Path(os.readlink(f"/proc/self/fd/{stream.fileno()}"))
        except OSError:  # no /proc: the check above stands alone
            opened = target
        if not opened.is_relative_to(folder):
            raise ImageFileError(f"{path}: {what} {uri!r} changed to a file outside the glTF's folder")
        return stream.read() if limit is None else stream.read(max(limit, 0))


def _image_mime(data: bytes) -> str | None:
    """The MIME type from an image's signature: PNG or JPEG, else None."""
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return "image/png"
    if data.startswith(b"\xff\xd8\xff"):
        return "image/jpeg"
    return None


def _list(document: dict, key: str) -> list:
    value = document.get(key, [])
    if not isinstance(value, list):
        raise InvalidDataError(f"glTF {key} is not an array")
    return value


_T = TypeVar("_T")
_D = TypeVar("_D")


def _item(items: list[_T], index, what: str) -> _T:
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
        raise InvalidDataError(f"{what} {index!r} does not exist ({len(items)} in the file)")
    item = items[index]
    if not isinstance(item, (dict, memoryview)):
        raise InvalidDataError(f"{what} {index} is not an object")
    return item


_MISSING = object()


@overload
def _get(obj: dict, key: str, kind: type[_T], what: str) -> _T: ...
@overload
def _get(obj: dict, key: str, kind: type[_T], what: str, default: _D) -> _T | _D: ...
def _get(obj: dict, key: str, kind, what: str, default=_MISSING):
    """``obj[key]`` if it is a ``kind`` (bool is no int here), else ``default`` when absent."""
    if key not in obj:
        if default is _MISSING:
            raise InvalidDataError(f"{what} has no {key}")
        return default
    value = obj[key]
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise InvalidDataError(f"{what}: {key} is {type(value).__name__}, not {kind.__name__}")
    return value


def gltf_json(path) -> dict:
    """The JSON part of a ``.gltf`` or ``.glb`` file, for inspection."""
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20 : 20 + length])
    return json.loads(data)
