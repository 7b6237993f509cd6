"""What the mesh format modules share: the ``MeshFile`` a reader returns and the blocks of rows
the writers stream in.

A leaf below ``normaltools.io.mesh`` (which chooses a format module by extension) and the format
modules ``gltf``, ``obj`` and ``ply``, so that each of them imports it and none imports another.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import InvalidDataError
from ..frames import Mesh

__all__ = ["CHUNK_ROWS", "MeshFile", "row_blocks", "checked_mesh_arrays"]

#: Rows of an attribute or index array formatted or copied at a time by the writers.
CHUNK_ROWS = 1 << 16


class MeshFile(NamedTuple):
    """A mesh read back from a file."""

    mesh: Mesh
    #: The embedded normal texture's bytes (glTF only), or None.
    normal_texture: bytes | None = None
    #: Its MIME type ("image/png" or "image/jpeg"), or None.
    normal_texture_mime: str | None = None
    #: The format's rule for a mesh without normals (``frames.MISSING_NORMAL_RULES``): "flat"
    #: for glTF (the spec's), "smooth" (welded) for OBJ and PLY; ``frames.with_missing_normals``.
    missing_normals: str = "smooth"


def row_blocks(values: np.ndarray, rows: int = CHUNK_ROWS):
    """``values`` in consecutive slices of ``rows`` rows (views, the last one shorter), so that a
    writer's memory beyond the mesh stays a block's whatever the mesh's size.

    Parameters
    ----------
    values : (N, ...) ndarray
    rows : int

    Yields
    ------
    ndarray
        ``values[start : start + rows]`` for start = 0, rows, 2·rows, ...
    """
    for start in range(0, len(values), rows):
        yield values[start : start + rows]


def checked_mesh_arrays(mesh, *, consequence="; nothing written") -> dict:
    """The mesh's arrays as float32 / int, validated (``write_mesh``, ``read_mesh`` and
    ``gltf.write_baked_gltf`` check with it); missing attributes are None."""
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
