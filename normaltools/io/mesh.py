"""Mesh files: glTF 2.0 (``.glb``, ``.gltf``), Wavefront OBJ and PLY, written atomically, and
readers for the same files (what the tests read back, and a way to inspect an export).

What each format keeps:

- glTF 2.0 (through pygltflib): POSITION, NORMAL, TANGENT (vec4, w = handedness, glTF's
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
import re
import struct
import tempfile
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from ..frames import Mesh
from .images import check_output_path, write_image
from .publish import publication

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


def _checked_mesh(mesh) -> dict:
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
            raise InvalidDataError(f"mesh {name} contain NaN or infinite values; nothing written")
    return arrays


def _texture_bytes(normal_texture) -> tuple[bytes, str, tuple]:
    """(bytes, MIME type, input paths) of a texture given as a PNG/JPEG path or a uint8/uint16 array."""
    if isinstance(normal_texture, (str, Path)):
        path = Path(normal_texture)
        mime = TEXTURE_MIME_TYPES.get(path.suffix.lower())
        if mime is None:
            raise UsageError(f"{path}: glTF normal textures must be PNG or JPEG files")
        try:
            return path.read_bytes(), mime, (path,)
        except OSError as error:
            raise ImageFileError(f"{path}: cannot read the normal texture ({error.strerror})") from None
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


def write_mesh(path, mesh, *, normal_texture=None, inputs=(), overwrite=True, transaction=None) -> Path:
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
        raise UsageError(f"{path}: cannot write {extension or 'files without an extension'} meshes; "
                         f"use one of {', '.join(MESH_FORMATS)}")
    if normal_texture is not None and extension not in (".glb", ".gltf"):
        raise UsageError(f"{path}: only glTF (.glb, .gltf) stores a normal texture; {extension} cannot")
    arrays = _checked_mesh(mesh)
    texture = _texture_bytes(normal_texture) if normal_texture is not None else None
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
        yield values[start:start + rows]


def read_mesh(path) -> MeshFile:
    """Read a mesh file written by ``write_mesh`` (glTF through pygltflib; OBJ and PLY as written).

    Returns
    -------
    MeshFile
        The ``Mesh`` (float32 arrays, int32 indices, uv with v up) and, for glTF, the normal
        texture's bytes.
    """
    path = Path(path)
    extension = path.suffix.lower()
    if extension not in MESH_FORMATS:
        raise UsageError(f"{path}: cannot read {extension or 'files without an extension'} meshes")
    if not path.is_file():
        raise ImageFileError(f"{path}: no such file")
    try:
        if extension in (".glb", ".gltf"):
            return _read_gltf(path)
        if extension == ".obj":
            return MeshFile(_read_obj(path))
        return MeshFile(_read_ply(path))
    except (ValueError, KeyError, IndexError, struct.error) as error:
        raise InvalidDataError(f"{path}: not a mesh this reader understands ({error})") from None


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
        document.bufferViews.append(
            gltf.BufferView(buffer=0, byteOffset=offset, byteLength=length, target=target_kind)
        )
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

    attributes = gltf.Attributes(
        POSITION=add_accessor(arrays["positions"], "VEC3", _FLOAT, _ARRAY_BUFFER, bounds=True)
    )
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
        document.samplers.append(gltf.Sampler(magFilter=_LINEAR, minFilter=_LINEAR_MIPMAP_LINEAR,
                                              wrapS=_REPEAT, wrapT=_REPEAT))
        document.textures.append(gltf.Texture(sampler=0, source=0))
        material.normalTexture = gltf.NormalMaterialTexture(index=0, scale=1.0)
    document.materials.append(material)
    document.meshes.append(gltf.Mesh(primitives=[
        gltf.Primitive(attributes=attributes, indices=indices, material=0, mode=4)
    ]))
    document.nodes.append(gltf.Node(mesh=0, name="torus"))
    document.scenes.append(gltf.Scene(nodes=[0]))
    document.scene = 0
    blob_length = -(-blob_length // 4) * 4

    def blob():
        position = 0
        for offset, length, blocks in views:
            if offset > position:
                yield bytes(offset - position)
            for block in blocks():
                yield block
            position = offset + length
        if blob_length > position:
            yield bytes(blob_length - position)

    if binary:
        document.buffers.append(gltf.Buffer(byteLength=blob_length))
        text = document.gltf_to_json(separators=(",", ":"), indent=None).encode("utf-8")
        text += b" " * (-len(text) % 4)
        staged.write(struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(text) + 8 + blob_length))
        staged.write(struct.pack("<I4s", len(text), b"JSON") + text)
        staged.write(struct.pack("<I4s", blob_length, b"BIN\x00"))
        for block in blob():
            staged.write(block)
    else:
        marker = "normaltools-buffer-data"
        document.buffers.append(gltf.Buffer(byteLength=blob_length,
                                            uri="data:application/octet-stream;base64," + marker))
        before, after = document.gltf_to_json().split(marker)
        staged.write(before.encode("utf-8"))
        pending = b""
        for block in blob():
            pending += memoryview(block).cast("B").tobytes()
            whole = len(pending) - len(pending) % 3
            staged.write(base64.b64encode(pending[:whole]))
            pending = pending[whole:]
        staged.write(base64.b64encode(pending) + after.encode("utf-8"))


def _read_gltf(path: Path) -> MeshFile:
    import pygltflib as gltf

    document = gltf.GLTF2().load(str(path))
    if document is None:
        raise ValueError("pygltflib could not load it")
    blob = document.get_data_from_buffer_uri(document.buffers[0].uri)

    def view_bytes(index: int) -> bytes:
        view = document.bufferViews[index]
        offset = view.byteOffset or 0
        return blob[offset:offset + view.byteLength]

    def accessor_values(index):
        if index is None:
            return None
        accessor = document.accessors[index]
        width = _TYPE_WIDTHS[accessor.type]
        dtype = np.dtype(_COMPONENT_DTYPES[accessor.componentType]).newbyteorder("<")
        data = view_bytes(accessor.bufferView)
        offset = accessor.byteOffset or 0
        values = np.frombuffer(data, dtype=dtype, count=accessor.count * width, offset=offset)
        return values.reshape(accessor.count, width) if width > 1 else values.copy()

    primitive = document.meshes[0].primitives[0]
    attributes = primitive.attributes
    uv = accessor_values(attributes.TEXCOORD_0)
    if uv is not None:
        uv = uv.copy()
        uv[:, 1] = 1 - uv[:, 1]
    mesh = Mesh(
        positions=accessor_values(attributes.POSITION).copy(),
        indices=accessor_values(primitive.indices).reshape(-1, 3).astype(np.int32),
        normals=None if attributes.NORMAL is None else accessor_values(attributes.NORMAL).copy(),
        tangents=None if attributes.TANGENT is None else accessor_values(attributes.TANGENT).copy(),
        uv=uv,
    )
    texture = mime = None
    material = document.materials[primitive.material] if primitive.material is not None else None
    if material is not None and material.normalTexture is not None:
        image = document.images[document.textures[material.normalTexture.index].source]
        texture, mime = bytes(view_bytes(image.bufferView)), image.mimeType
    return MeshFile(mesh, texture, mime)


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


def _read_obj(path: Path) -> Mesh:
    records = {"v": [], "vt": [], "vn": []}
    faces = []
    with open(path, encoding="ascii") as stream:
        for line in stream:
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            if fields[0] in records:
                records[fields[0]].append([float(x) for x in fields[1:]])
            elif fields[0] == "f":
                if len(fields) != 4:
                    raise ValueError("only triangles are supported")
                corners = [[int(x) for x in re.split("/+", field)] for field in fields[1:]]
                if any(len(set(c)) != 1 for c in corners):
                    raise ValueError("corners with different v/vt/vn indices are not supported")
                faces.append([c[0] - 1 for c in corners])
    return Mesh(
        positions=np.array(records["v"], np.float32),
        indices=np.array(faces, np.int32).reshape(-1, 3),
        normals=np.array(records["vn"], np.float32) if records["vn"] else None,
        uv=np.array(records["vt"], np.float32) if records["vt"] else None,
    )


# --- PLY ------------------------------------------------------------------------------------------

_PLY_PROPERTIES = {"normals": ("nx", "ny", "nz"), "tangents": ("tx", "ty", "tz", "tw"), "uv": ("u", "v")}
_PLY_TYPES = {"char": "i1", "uchar": "u1", "short": "<i2", "ushort": "<u2", "int": "<i4", "uint": "<u4",
              "float": "<f4", "double": "<f8", "int8": "i1", "uint8": "u1", "int32": "<i4",
              "uint32": "<u4", "float32": "<f4", "float64": "<f8"}


def _write_ply(staged, arrays) -> None:
    names = ["x", "y", "z"]
    columns = [arrays["positions"]]
    for key, properties in _PLY_PROPERTIES.items():
        if arrays[key] is not None:
            names += properties
            columns.append(arrays[key])
    count = len(arrays["positions"])
    header = ["ply", "format binary_little_endian 1.0", "comment written by normaltools",
              f"element vertex {count}", *(f"property float {name}" for name in names),
              f"element face {len(arrays['indices'])}", "property list uchar int vertex_indices", "end_header"]
    staged.write(("\n".join(header) + "\n").encode("ascii"))
    for start in range(0, count, CHUNK_ROWS):
        block = np.concatenate([c[start:start + CHUNK_ROWS] for c in columns], axis=1)
        staged.write(np.ascontiguousarray(block, dtype="<f4"))
    face_type = np.dtype([("count", "u1"), ("indices", "<i4", (3,))])
    for block in _chunks(arrays["indices"]):
        faces = np.empty(len(block), dtype=face_type)
        faces["count"] = 3
        faces["indices"] = block
        staged.write(faces.view(np.uint8))


def _read_ply(path: Path) -> Mesh:
    data = path.read_bytes()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    if header[0] != "ply" or header[1] != "format binary_little_endian 1.0":
        raise ValueError("only binary little-endian PLY is supported")
    elements = []
    for line in header[2:]:
        fields = line.split()
        if fields[0] == "element":
            elements.append((fields[1], int(fields[2]), []))
        elif fields[0] == "property":
            elements[-1][2].append(fields[1:])
    offset = end
    vertices = faces = None
    for name, count, properties in elements:
        if name == "vertex":
            dtype = np.dtype([(p[-1], _PLY_TYPES[p[0]]) for p in properties])
            vertices = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
        elif name == "face":
            (_, count_type, index_type, _), = properties
            dtype = np.dtype([("count", _PLY_TYPES[count_type]), ("indices", _PLY_TYPES[index_type], (3,))])
            faces = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            if (faces["count"] != 3).any():
                raise ValueError("only triangles are supported")
        else:
            raise ValueError(f"unexpected element {name}")
        offset += dtype.itemsize * count

    def columns(names):
        if not all(n in vertices.dtype.names for n in names):
            return None
        return np.stack([vertices[n] for n in names], axis=1).astype(np.float32)

    return Mesh(
        positions=columns(("x", "y", "z")),
        indices=faces["indices"].astype(np.int32),
        normals=columns(_PLY_PROPERTIES["normals"]),
        tangents=columns(_PLY_PROPERTIES["tangents"]),
        uv=columns(_PLY_PROPERTIES["uv"]),
    )


def gltf_json(path) -> dict:
    """The JSON part of a ``.gltf`` or ``.glb`` file, for inspection."""
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        length = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20:20 + length])
    return json.loads(data)
