"""What the mesh format modules share: the ``MeshFile`` a reader returns and the blocks of rows
the writers stream in.

A leaf below ``normaltools.io.mesh`` (which chooses a format module by extension) and the format
modules ``gltf``, ``obj`` and ``ply``, so that each of them imports it and none imports another.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..frames import Mesh

__all__ = ["CHUNK_ROWS", "MeshFile", "row_blocks"]

#: Rows of an attribute or index array formatted or copied at a time by the writers.
CHUNK_ROWS = 1 << 16


class MeshFile(NamedTuple):
    """A mesh read back from a file."""

    mesh: Mesh
    #: The embedded normal texture's bytes (glTF only), or None.
    normal_texture: bytes | None = None
    #: Its MIME type ("image/png" or "image/jpeg"), or None.
    normal_texture_mime: str | None = None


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
