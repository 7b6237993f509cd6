"""Mesh files: glTF 2.0 (``.glb``, ``.gltf``), Wavefront OBJ and PLY, written atomically, and
readers for them that treat every file as untrusted: each field, count, offset and index is
checked and a ``.gltf`` reads no file outside its folder (``read_mesh``, docs/untrusted.md). The
readers are the project's own, small and checked, rather than trimesh (which merges and reorders
vertices) or plyfile (PLY only): either would still need the same checks around it.

This module is the format-neutral part: ``write_mesh`` and ``read_mesh`` check the arrays (shapes,
finite values, indices within the vertices) and look the format up by extension in
``MESH_FILE_FORMATS``; each format is a module of its own that writes and reads it, and says what
it keeps:

- ``normaltools.io.gltf``: glTF 2.0 (written through pygltflib, read by a checked walk of the
  JSON): positions, normals, tangents (w = handedness), uv and, when given, the normal map as the
  material's ``normalTexture`` (PNG or JPEG bytes embedded).
- ``normaltools.io.obj``: OBJ's ``v``, ``vt`` and ``vn`` (no tangents, no normal map).
- ``normaltools.io.ply``: binary PLY, tangents as extra vertex properties.

Floats are written as float32 (the formats' usual type) and indices as 32-bit unsigned (glTF) or
signed (PLY) integers. Every writer streams from the arrays in blocks of ``CHUNK_ROWS`` rows into a
staged file (``normaltools.io.publish``), so that memory beyond the mesh itself stays bounded (a
few MB) whatever its size, and the file is published only once complete and verified.
"""

from __future__ import annotations

import functools
import os
import struct
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np

from ..errors import ImageFileError, InvalidDataError, UsageError
from ..frames import Mesh
from ..native import one_line
from . import gltf, obj, ply
from .files import check_input_file
from .gltf import EXTERNAL_URI_POLICY, TEXTURE_MIME_TYPES, gltf_json
from .images import check_output_path
from .mesh_arrays import CHUNK_ROWS, MeshFile, checked_mesh_arrays
from .obj import OBJ_CHUNK_ROWS
from .publish import publication

__all__ = [
    "MESH_FORMATS",
    "MESH_FILE_FORMATS",
    "MeshFileFormat",
    "TEXTURE_MIME_TYPES",
    "CHUNK_ROWS",
    "OBJ_CHUNK_ROWS",
    "MeshFile",
    "write_mesh",
    "read_mesh",
    "EXTERNAL_URI_POLICY",
    "gltf_json",
]


class MeshFileFormat(NamedTuple):
    """One mesh format: its name and the functions of its module that write and read it."""

    #: What the format is called in messages and help.
    name: str
    #: ``write(staged, arrays)`` (glTF: ``write(staged, arrays, texture)``, the normal texture's
    #: ``gltf.normal_texture_bytes``): the checked arrays into a staged file.
    write: Callable[..., None]
    #: ``read(path) -> MeshFile``: the file's contents, not yet checked.
    read: Callable[[Path], MeshFile]
    #: Whether the format stores a normal texture.
    stores_normal_texture: bool = False
    #: What a mesh of this format without normals gets (``frames.MISSING_NORMAL_RULES``).
    missing_normals: str = "smooth"


#: Extension → the format that writes and reads it (one row per format module's function).
MESH_FILE_FORMATS = {
    ".glb": MeshFileFormat(
        "glTF binary", functools.partial(gltf.write_gltf, binary=True), gltf.read_gltf, True, missing_normals="flat"
    ),
    ".gltf": MeshFileFormat(
        "glTF JSON", functools.partial(gltf.write_gltf, binary=False), gltf.read_gltf, True, missing_normals="flat"
    ),
    ".obj": MeshFileFormat("Wavefront OBJ", obj.write_obj, obj.read_obj),
    ".ply": MeshFileFormat("PLY", ply.write_ply, ply.read_ply),
}
#: Extension → format name.
MESH_FORMATS = {extension: row.name for extension, row in MESH_FILE_FORMATS.items()}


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
    file_format = MESH_FILE_FORMATS[extension]
    if normal_texture is not None and not file_format.stores_normal_texture:
        raise UsageError(f"{path}: only glTF (.glb, .gltf) stores a normal texture; {extension} cannot")
    arrays = checked_mesh_arrays(mesh)
    texture = None
    if normal_texture is not None:
        texture = gltf.normal_texture_bytes(normal_texture, max_pixels=max_pixels)
    inputs = tuple(inputs) + (texture[2] if texture else ())
    check_output_path(path, inputs=inputs)
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            if texture is None:
                file_format.write(staged, arrays)
            else:
                file_format.write(staged, arrays, texture)
        except ImageFileError:
            raise
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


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
        texture's bytes and their MIME type (from the bytes' signature). Missing normals stay
        None; ``missing_normals`` says the format's rule for them ("flat" for glTF, "smooth" for
        OBJ and PLY), which ``frames.with_missing_normals`` applies.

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
            contents = MESH_FILE_FORMATS[extension].read(path)
            arrays = checked_mesh_arrays(contents.mesh, consequence=" (or values beyond float32)")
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
        groups=contents.mesh.groups,
        group_names=contents.mesh.group_names,
    )
    return contents._replace(mesh=mesh, missing_normals=MESH_FILE_FORMATS[extension].missing_normals)
