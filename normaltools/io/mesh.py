"""Mesh files: glTF 2.0 (``.glb``, ``.gltf``), Wavefront OBJ and PLY, written atomically, and
readers for them that treat every file as untrusted: each field, count, offset and index is
checked and a ``.gltf`` reads no file outside its folder (``read_mesh``, docs/untrusted.md). The
readers are the project's own, small and checked, rather than trimesh (which merges and reorders
vertices) or plyfile (PLY only): either would still need the same checks around it.

What each format keeps:

- glTF 2.0 (written through pygltflib, read by a checked walk of the JSON): POSITION, NORMAL, TANGENT (vec4, w = handedness, glTF's
  ``bitangent = cross(normal, tangent.xyz) · w``, the convention used here), TEXCOORD_0 and, when
  given, the normal map as the material's ``normalTexture`` (PNG or JPEG bytes embedded). glTF
  puts the uv origin at the image's top-left, so TEXCOORD_0 = (u, 1 − v) of our v-up uv; the
  tangent frame is unchanged (glTF's normal textures are green-up, +Y = towards the image top).
  ``.glb`` holds everything in one binary file; ``.gltf`` is JSON with the buffer embedded as a
  base64 data URI, so it is one self-contained file too.
- OBJ: ``v``, ``vt`` (v up, OBJ's own convention) and ``vn``; OBJ has no tangents or normal-map
  slot without a material file, so those are not written (importers recompute tangents).
- PLY (binary little-endian): x y z, nx ny nz, tangent as the extra properties tx ty tz tw, and uv
  as ``u v`` (v up), faces as ``vertex_indices`` lists.

Floats are written as float32 (the formats' usual type) and indices as 32-bit unsigned (glTF) or
signed (PLY) integers. Every writer streams from the arrays in blocks of ``CHUNK_ROWS`` rows into a
staged file (``normaltools.io.publish``), so that memory beyond the mesh itself stays bounded (a
few MB) whatever its size, and the file is published only once complete and verified.
"""

from __future__ import annotations

import base64
import json
import os
import struct
import tempfile
import urllib.parse
from pathlib import Path
from typing import NamedTuple, TypeVar, overload

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from ..frames import Mesh
from ..native import one_line
from .files import check_input_file
from .images import check_output_path, read_image, write_image
from .publish import publication

__all__ = [
    "MESH_FORMATS",
    "TEXTURE_MIME_TYPES",
    "CHUNK_ROWS",
    "OBJ_CHUNK_ROWS",
    "MeshFile",
    "write_mesh",
    "read_mesh",
    "EXTERNAL_URI_POLICY",
    "gltf_json",
]

#: Extension → format name.
MESH_FORMATS = {".glb": "glTF binary", ".gltf": "glTF JSON", ".obj": "Wavefront OBJ", ".ply": "PLY"}
#: What a normal texture file may be in glTF.
TEXTURE_MIME_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}

_FLOAT, _UNSIGNED_INT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963
_REPEAT, _LINEAR, _LINEAR_MIPMAP_LINEAR = 10497, 9729, 9987
#: Rows of an attribute or index array formatted or copied at a time by the writers.
CHUNK_ROWS = 1 << 16
#: OBJ formats its lines through Python numbers, so it takes smaller blocks (≈ 2 MB of them).
OBJ_CHUNK_ROWS = 1 << 12
_COMPONENT_DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
_TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}


class MeshFile(NamedTuple):
    """A mesh read back from a file."""

    mesh: Mesh
    #: The embedded normal texture's bytes (glTF only), or None.
    normal_texture: bytes | None = None
    #: Its MIME type ("image/png" or "image/jpeg"), or None.
    normal_texture_mime: str | None = None


def _checked_mesh(mesh, *, consequence="; nothing written") -> dict:
    """The mesh's arrays as float32 / int, validated; missing attributes are None."""
    positions = np.asarray(mesh.positions, dtype=np.float32)
    if positions.ndim != 2 or positions.shape[1] != 3 or len(positions) == 0:
        raise InvalidDataError(f"a mesh needs (V, 3) positions, not shape {positions.shape}")
    indices = np.asarray(mesh.indices)
    if indices.ndim != 2 or indices.shape[1] != 3 or not np.issubdtype(indices.dtype, np.integer):
        raise InvalidDataError(f"a mesh needs (F, 3) integer indices, not {indices.dtype} {indices.shape}")
    if indices.size and (indices.min() < 0 or indices.max() >= len(positions)):
        raise InvalidDataError("mesh indices refer to vertices that do not exist")
    arrays = {"positions": positions, "indices": indices}
    for name, width in (("normals", 3), ("tangents", 4), ("uv", 2)):
        values = getattr(mesh, name, None)
        if values is not None:
            values = np.asarray(values, dtype=np.float32)
            if values.shape != (len(positions), width):
                raise InvalidDataError(f"mesh {name} must be ({len(positions)}, {width}), not {values.shape}")
        arrays[name] = values
    for name, values in arrays.items():
        if values is not None and not np.isfinite(values).all():
            raise InvalidDataError(f"mesh {name} contain NaN or infinite values{consequence}")
    return arrays


def _texture_bytes(normal_texture, *, max_pixels=None) -> tuple[bytes, str, tuple]:
    """(bytes, MIME type, input paths) of a texture given as a PNG/JPEG path or a uint8/uint16 array.

    A file is decoded first (``read_image``): what is not a whole PNG or JPEG image is refused,
    and the MIME type comes from the bytes' signature, not from the name.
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
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder, "normal.png")
        write_image(path, pixels)
        return path.read_bytes(), "image/png", ()


def write_mesh(
    path, mesh, *, normal_texture=None, inputs=(), max_pixels=None, overwrite=True, transaction=None
) -> Path:
    """Write a mesh in the format named by ``path``'s extension (``MESH_FORMATS``), all or nothing.

    Parameters
    ----------
    path : str or os.PathLike
        ``.glb``, ``.gltf``, ``.obj`` or ``.ply``.
    mesh : Mesh
        Positions and indices, and whichever of normals, tangents and uv it has.
    normal_texture : str, os.PathLike or (H, W, C) ndarray, optional
        glTF only: a PNG/JPEG file or an encoded uint8/uint16 image, embedded as ``normalTexture``.
    inputs : sequence of paths
        Files the output must not overwrite.
    max_pixels : int, optional
        The largest normal texture file accepted (``read_image``'s limit).
    overwrite : bool
        Replace an existing ``path`` (default); with False a file of that name, even one that
        appears while the mesh is written, is left as it is and ``OutputExistsError`` raised.
    transaction : normaltools.io.publish.Transaction, optional
        Stage the file in this transaction, published when its owner commits it.

    Returns
    -------
    Path
    """
    path = Path(path)
    extension = path.suffix.lower()
    if extension not in MESH_FORMATS:
        raise UsageError(
            f"{path}: cannot write {extension or 'files without an extension'} meshes; "
            f"use one of {', '.join(MESH_FORMATS)}"
        )
    if normal_texture is not None and extension not in (".glb", ".gltf"):
        raise UsageError(f"{path}: only glTF (.glb, .gltf) stores a normal texture; {extension} cannot")
    arrays = _checked_mesh(mesh)
    texture = _texture_bytes(normal_texture, max_pixels=max_pixels) if normal_texture is not None else None
    inputs = tuple(inputs) + (texture[2] if texture else ())
    check_output_path(path, inputs=inputs)
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            if extension in (".glb", ".gltf"):
                _write_gltf(staged, arrays, texture, binary=extension == ".glb")
            elif extension == ".obj":
                _write_obj(staged, arrays)
            else:
                _write_ply(staged, arrays)
        except ImageFileError:
            raise
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


def _chunks(values: np.ndarray, rows: int = CHUNK_ROWS):
    for start in range(0, len(values), rows):
        yield values[start : start + rows]


def read_mesh(path) -> MeshFile:
    """Read a glTF 2.0, OBJ or PLY mesh file, treating it as untrusted input.

    Everything read is checked before it is returned: the container's structure, every
    accessor's type, count, offset and stride against its buffer, finite values, indices within
    the vertices, attributes as long as the positions. A ``.gltf`` may refer only to data URIs
    and to files inside its own folder (``EXTERNAL_URI_POLICY``).

    Parameters
    ----------
    path : str or os.PathLike
        A ``.gltf``, ``.glb``, ``.obj`` or ``.ply`` file.

    Returns
    -------
    MeshFile
        The ``Mesh`` (float32 arrays, int32 indices, uv with v up) and, for glTF, the normal
        texture's bytes and their MIME type (from the bytes' signature).

    Raises
    ------
    UsageError
        Not a mesh extension this reader knows.
    ImageFileError
        The file is missing or unreadable, or a ``.gltf`` refers to a file outside its folder.
    InvalidDataError
        The content is malformed, truncated, out of range or not finite.
    """
    path = Path(os.fsdecode(os.fspath(path)))
    extension = path.suffix.lower()
    if extension not in MESH_FORMATS:
        raise UsageError(f"{path}: cannot read {extension or 'files without an extension'} meshes")
    check_input_file(path, what="mesh file")  # a FIFO or a device would block or never end
    try:
        # Casts of signalling NaNs and of values beyond float32 stay quiet: the check refuses them.
        with np.errstate(over="ignore", invalid="ignore"):
            if extension in (".glb", ".gltf"):
                contents = _read_gltf(path)
            elif extension == ".obj":
                contents = MeshFile(_read_obj(path))
            else:
                contents = MeshFile(_read_ply(path))
            arrays = _checked_mesh(contents.mesh, consequence=" (or values beyond float32)")
    except (InvalidDataError, ImageFileError) as error:
        message = str(error)
        raise type(error)(message if message.startswith(f"{path}:") else f"{path}: {message}") from None
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from None
    except (ValueError, KeyError, IndexError, TypeError, struct.error, RecursionError, MemoryError) as error:
        # What the checks below do not name (e.g. json's own syntax errors): still the file's fault.
        raise InvalidDataError(f"{path}: not a mesh this reader understands ({one_line(error)})") from None
    mesh = Mesh(
        positions=arrays["positions"],
        indices=arrays["indices"].astype(np.int32),
        normals=arrays["normals"],
        tangents=arrays["tangents"],
        uv=arrays["uv"],
    )
    return contents._replace(mesh=mesh)


# --- glTF -----------------------------------------------------------------------------------------


def _write_gltf(staged, arrays, texture, *, binary: bool) -> None:
    """The glTF document from pygltflib, the buffer streamed view by view (GLB: as its BIN
    chunk; .gltf: base64-encoded into the data URI of the JSON text)."""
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
            for block in _chunks(values):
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
    if texture is not None:
        data, mime, _ = texture
        document.images.append(gltf.Image(bufferView=add_view(len(data), lambda: iter((data,))), mimeType=mime))
        document.samplers.append(
            gltf.Sampler(magFilter=_LINEAR, minFilter=_LINEAR_MIPMAP_LINEAR, wrapS=_REPEAT, wrapT=_REPEAT)
        )
        document.textures.append(gltf.Texture(sampler=0, source=0))
        material.normalTexture = gltf.NormalMaterialTexture(index=0, scale=1.0)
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


#: How a ``.gltf`` may refer to other files: data URIs, and relative references that resolve
#: (symbolic links included) inside the folder of the ``.gltf``. Anything else (absolute paths,
#: ``../``, other schemes) is refused, so that reading an untrusted glTF reads no other file.
EXTERNAL_URI_POLICY = "data URIs and relative paths inside the glTF file's folder"

_GLB_MAGIC, _GLB_JSON, _GLB_BIN = b"glTF", 0x4E4F534A, 0x004E4942
#: Accessor types and component types each attribute may have here.
_ATTRIBUTE_LAYOUT = {"POSITION": "VEC3", "NORMAL": "VEC3", "TANGENT": "VEC4", "TEXCOORD_0": "VEC2"}
_INDEX_COMPONENTS = (5121, 5123, 5125)
_TRIANGLES = 4


def _read_gltf(path: Path) -> MeshFile:
    """glTF JSON walked with every field checked (pygltflib writes; reading untrusted files needs
    the checks more than an object model, so the JSON is read directly)."""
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
    primitives = _get(_item(meshes, 0, "mesh"), "primitives", list, "mesh 0")
    primitive = _item(primitives, 0, "primitive")
    if _get(primitive, "mode", int, "primitive 0", default=_TRIANGLES) != _TRIANGLES:
        raise InvalidDataError("only triangle primitives (mode 4) are supported")
    attributes = _get(primitive, "attributes", dict, "primitive 0")
    if "POSITION" not in attributes:
        raise InvalidDataError("the primitive has no POSITION")
    arrays = {}
    for name, kind in _ATTRIBUTE_LAYOUT.items():
        if name in attributes:
            arrays[name] = accessor_values(_get(attributes, name, int, "attributes"), name, kind, (_FLOAT,))
    if "indices" in primitive:
        indices = accessor_values(
            _get(primitive, "indices", int, "primitive 0"), "indices", "SCALAR", _INDEX_COMPONENTS
        ).ravel()
    else:  # non-indexed triangles: vertices 0, 1, 2, 3, ...
        indices = np.arange(len(arrays["POSITION"]), dtype=np.int64)
    if len(indices) % 3:
        raise InvalidDataError(f"{len(indices)} indices are not whole triangles")
    if len(indices) and int(indices.max()) >= len(arrays["POSITION"]):
        raise InvalidDataError(
            f"index {int(indices.max())} refers to a vertex that does not exist ({len(arrays['POSITION'])} vertices)"
        )
    uv = arrays.get("TEXCOORD_0")
    if uv is not None:
        uv = uv.copy()
        uv[:, 1] = 1 - uv[:, 1]
    mesh = Mesh(
        positions=arrays["POSITION"],
        indices=indices.reshape(-1, 3).astype(np.int32),
        normals=arrays.get("NORMAL"),
        tangents=arrays.get("TANGENT"),
        uv=uv,
    )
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


# --- OBJ ------------------------------------------------------------------------------------------


def _write_obj(staged, arrays) -> None:
    def write_rows(values, line):
        # One %-format per block of rows: the Python numbers live only as long as their block.
        for block in _chunks(values, OBJ_CHUNK_ROWS):
            staged.write(((line + "\n") * len(block) % tuple(block.ravel().tolist())).encode("ascii"))

    staged.write(b"# written by normaltools; OBJ stores no tangents (use glTF for them)\n")
    write_rows(arrays["positions"], "v %.9g %.9g %.9g")
    if arrays["uv"] is not None:
        write_rows(arrays["uv"], "vt %.9g %.9g")
    if arrays["normals"] is not None:
        write_rows(arrays["normals"], "vn %.9g %.9g %.9g")
    repeats = 1 + (arrays["uv"] is not None) + (arrays["normals"] is not None)
    corner = {1: "%d", 2: "%d/%d" if arrays["uv"] is not None else "%d//%d", 3: "%d/%d/%d"}[repeats]
    line = "f " + " ".join([corner] * 3)
    for block in _chunks(arrays["indices"], OBJ_CHUNK_ROWS):  # v[/vt][/vn] share one index, 1-based
        write_rows(np.repeat(block.astype(np.int64) + 1, repeats, axis=1), line)


#: Values a record may have: v x y z [w] or x y z r g b (vertex colours), vt u [v [w]], vn x y z.
_OBJ_WIDTHS = {"v": (3, 4, 6), "vt": (1, 2, 3), "vn": (3,)}


def _read_obj(path: Path) -> Mesh:
    records = {"v": [], "vt": [], "vn": []}
    faces = []
    with open(path, encoding="utf-8") as stream:
        for number, line in enumerate(stream, 1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            if fields[0] in records:
                if len(fields) - 1 not in _OBJ_WIDTHS[fields[0]]:
                    raise InvalidDataError(f"line {number}: {fields[0]} with {len(fields) - 1} values")
                values = [float(x) for x in fields[1:]]
                records[fields[0]].append((values + [0.0, 0.0])[: {"v": 3, "vt": 2, "vn": 3}[fields[0]]])
            elif fields[0] == "f":
                if len(fields) != 4:
                    raise InvalidDataError(f"line {number}: only triangles are supported")
                faces.append([_obj_corner(field, records, number) for field in fields[1:]])
    positions = np.array(records["v"], np.float64).reshape(-1, 3)
    if len(positions) == 0:
        raise InvalidDataError("no vertices")
    arrays = {}
    for key in ("vt", "vn"):
        if records[key] and len(records[key]) != len(positions):
            raise InvalidDataError(
                f"{len(records[key])} {key} records for {len(positions)} vertices "
                "(corners must use one index for v, vt and vn)"
            )
        arrays[key] = np.array(records[key], np.float64) if records[key] else None
    return Mesh(
        positions=positions, indices=np.array(faces, np.int64).reshape(-1, 3), normals=arrays["vn"], uv=arrays["vt"]
    )


def _obj_corner(field: str, records, number: int) -> int:
    """The 0-based vertex of one face corner ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` (1-based,
    negative counting back from the last record read)."""
    parts = field.split("/")
    if len(parts) > 3 or parts[0] == "":
        raise InvalidDataError(f"line {number}: bad face corner {field!r}")
    resolved = set()
    for key, part in zip(("v", "vt", "vn"), parts):
        if part == "":
            continue
        index = int(part)
        count = len(records[key])
        if index == 0 or not -count <= index <= count:
            raise InvalidDataError(f"line {number}: {key} index {index} refers to no record ({count} so far)")
        resolved.add(index - 1 if index > 0 else count + index)
    if len(resolved) != 1:
        raise InvalidDataError(f"line {number}: corners with different v/vt/vn indices are not supported")
    return resolved.pop()


# --- PLY ------------------------------------------------------------------------------------------

_PLY_PROPERTIES = {"normals": ("nx", "ny", "nz"), "tangents": ("tx", "ty", "tz", "tw"), "uv": ("u", "v")}
_PLY_TYPES = {
    "char": "i1",
    "uchar": "u1",
    "short": "<i2",
    "ushort": "<u2",
    "int": "<i4",
    "uint": "<u4",
    "float": "<f4",
    "double": "<f8",
    "int8": "i1",
    "uint8": "u1",
    "int32": "<i4",
    "uint32": "<u4",
    "float32": "<f4",
    "float64": "<f8",
}


def _write_ply(staged, arrays) -> None:
    names = ["x", "y", "z"]
    columns = [arrays["positions"]]
    for key, properties in _PLY_PROPERTIES.items():
        if arrays[key] is not None:
            names += properties
            columns.append(arrays[key])
    count = len(arrays["positions"])
    header = [
        "ply",
        "format binary_little_endian 1.0",
        "comment written by normaltools",
        f"element vertex {count}",
        *(f"property float {name}" for name in names),
        f"element face {len(arrays['indices'])}",
        "property list uchar int vertex_indices",
        "end_header",
    ]
    staged.write(("\n".join(header) + "\n").encode("ascii"))
    for start in range(0, count, CHUNK_ROWS):
        block = np.concatenate([c[start : start + CHUNK_ROWS] for c in columns], axis=1)
        staged.write(np.ascontiguousarray(block, dtype="<f4"))
    face_type = np.dtype([("count", "u1"), ("indices", "<i4", (3,))])
    for block in _chunks(arrays["indices"]):
        faces = np.empty(len(block), dtype=face_type)
        faces["count"] = 3
        faces["indices"] = block
        staged.write(faces.view(np.uint8))


def _read_ply(path: Path) -> Mesh:
    data = path.read_bytes()
    end = data.find(b"end_header\n")
    if not data.startswith(b"ply\n") or end < 0:
        raise InvalidDataError("not a PLY file (no ply ... end_header)")
    end += len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if len(header) < 3 or header[1].split() not in (
        ["format", "binary_little_endian", "1.0"],
        ["format", "binary_big_endian", "1.0"],
    ):
        raise InvalidDataError("only binary little-endian or big-endian PLY 1.0 is supported")
    order = "<" if "little" in header[1] else ">"
    elements = []
    for line in header[2:-1]:
        fields = line.split()
        if not fields or fields[0] in ("comment", "obj_info"):
            continue
        if fields[0] == "element" and len(fields) == 3 and fields[2].isdigit():
            elements.append((fields[1], int(fields[2]), []))
        elif fields[0] == "property" and elements and len(fields) in (3, 5):
            elements[-1][2].append(fields[1:])
        else:
            raise InvalidDataError(f"bad PLY header line {line!r}")
    offset = end
    vertices = faces = None
    for name, count, properties in elements:
        if name == "vertex" and vertices is None:
            if any(len(p) != 2 or p[0] not in _PLY_TYPES for p in properties):
                raise InvalidDataError("vertex properties must be scalars of PLY types")
            dtype = np.dtype([(p[1], _PLY_TYPES[p[0]].replace("<", order)) for p in properties])
        elif name == "face" and faces is None:
            if (
                len(properties) != 1
                or len(properties[0]) != 4
                or properties[0][0] != "list"
                or _PLY_TYPES.get(properties[0][1], "f")[-2] not in "iu"
                or _PLY_TYPES.get(properties[0][2], "f")[-2] not in "iu"
            ):
                raise InvalidDataError("faces must be one list of integer vertex indices")
            _, count_type, index_type, _ = properties[0]
            dtype = np.dtype(
                [
                    ("count", _PLY_TYPES[count_type].replace("<", order)),
                    ("indices", _PLY_TYPES[index_type].replace("<", order), (3,)),
                ]
            )
        else:
            raise InvalidDataError(f"unexpected element {name!r}")
        if offset + dtype.itemsize * count > len(data):
            raise InvalidDataError(
                f"truncated: {count} {name} records need {dtype.itemsize * count} bytes, {len(data) - offset} are left"
            )
        records = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
        if name == "vertex":
            vertices = records
        else:
            if (records["count"] != 3).any():  # a fixed-size record layout holds only for triangles
                raise InvalidDataError("only triangles are supported")
            faces = records
        offset += dtype.itemsize * count
    if vertices is None or faces is None:
        raise InvalidDataError("a PLY mesh needs a vertex and a face element")

    def columns(names):
        if not all(n in vertices.dtype.names for n in names):
            return None
        return np.stack([vertices[n] for n in names], axis=1).astype(np.float64)

    positions = columns(("x", "y", "z"))
    if positions is None:
        raise InvalidDataError("the vertices have no x, y, z")
    return Mesh(
        positions=positions,
        indices=faces["indices"].astype(np.int64),
        normals=columns(_PLY_PROPERTIES["normals"]),
        tangents=columns(_PLY_PROPERTIES["tangents"]),
        uv=columns(_PLY_PROPERTIES["uv"]),
    )


def gltf_json(path) -> dict:
    """The JSON part of a ``.gltf`` or ``.glb`` file, for inspection."""
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20 : 20 + length])
    return json.loads(data)
