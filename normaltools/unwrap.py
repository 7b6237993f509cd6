"""uv for a low mesh that has none: charts cut, flattened and packed by xatlas (Jonathan Young's
unwrapper, the one Blender's and Godot's lightmappers use; PyPI ``xatlas``, MIT), with the padding
between islands the bake's dilation needs (docs/bake.md "Meshes without uv").

xatlas sees the mesh welded by position (``frames.position_weld``), so that vertices a file split
for hard edges or flat normals do not cut charts; the result has a vertex for every distinct
(xatlas vertex, input vertex) pair of a corner: split where xatlas cut a seam and wherever the
input was split, each new vertex keeping its input vertex's position and normal. Tangents are
dropped (the bake computes them for the new uv).

Packing: xatlas pads every chart by ``padding`` texels, so two islands are at least
2·``padding`` texels apart at ``size`` (the bake's dilation of ``padding`` texels then never
reaches another island); the atlas is fitted in one ``size × size`` page (the texel density
lowered until it fits), uv with v up as ``Mesh`` keeps them.
"""

from __future__ import annotations

import numpy as np

from .errors import InvalidDataError, UsageError
from .frames import Mesh, position_weld

__all__ = ["unwrap", "UNWRAP_TRIES"]

#: How many times the texel density is lowered (by 10 % each) for the atlas to fit one page.
UNWRAP_TRIES = 30


def _atlas(positions, indices, size, padding, texels_per_unit):
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(positions, indices)
    options = xatlas.PackOptions()
    options.resolution = size
    options.padding = padding
    options.bilinear = True
    options.texels_per_unit = texels_per_unit
    atlas.generate(pack_options=options)
    return atlas


def unwrap(mesh: Mesh, *, size: int, padding: int) -> Mesh:
    """``mesh`` with new uv from xatlas, its vertices split along the charts' seams.

    Parameters
    ----------
    mesh : Mesh
        Positions and triangles (normals kept if present; uv and tangents replaced/dropped).
    size : int
        The map's width and height in texels, which the atlas fills.
    padding : int
        Texels of padding around each chart (islands end up at least 2·padding apart).

    Returns
    -------
    Mesh
        uv in [0, 1] with v up; ``tangents`` None.
    """
    if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or not 1 <= size <= 16384:
        raise UsageError(f"size must be a whole number of texels in 1..16384, not {size!r}")
    if isinstance(padding, bool) or not isinstance(padding, (int, np.integer)) or padding < 0:
        raise UsageError(f"padding must be a whole number >= 0, not {padding!r}")
    positions = np.asarray(mesh.positions)
    indices = np.asarray(mesh.indices, np.int64).reshape(-1, 3)
    if len(indices) == 0:
        raise InvalidDataError("the mesh has no triangles to unwrap")
    weld = position_weld(positions)
    classes, welded = np.unique(weld, return_inverse=True)
    atlas = _atlas(
        np.ascontiguousarray(positions[classes], np.float32),
        np.ascontiguousarray(welded[indices], np.uint32),
        int(size),
        int(padding),
        0.0,
    )
    density = atlas.texels_per_unit
    for _ in range(UNWRAP_TRIES):
        if atlas.atlas_count == 1 and atlas.width <= size and atlas.height <= size:
            break
        density *= 0.9
        atlas = _atlas(
            np.ascontiguousarray(positions[classes], np.float32),
            np.ascontiguousarray(welded[indices], np.uint32),
            int(size),
            int(padding),
            density,
        )
    else:
        raise InvalidDataError(
            f"xatlas could not pack the mesh's charts in one {size}×{size} page with {padding} texels "
            "of padding around each; give a larger size or less padding"
        )
    chart_vertex, chart_indices, chart_uv = atlas[0]
    chart_indices = np.asarray(chart_indices, np.int64).reshape(-1, 3)
    if chart_indices.shape != indices.shape or not np.array_equal(
        np.asarray(chart_vertex, np.int64)[chart_indices], welded[indices]
    ):
        raise InvalidDataError("xatlas returned triangles that are not the mesh's, in its order")
    # A vertex per distinct (xatlas vertex, input vertex) pair of a corner.
    pairs = chart_indices.reshape(-1) * len(positions) + indices.reshape(-1)
    _, first, inverse = np.unique(pairs, return_index=True, return_inverse=True)
    source = indices.reshape(-1)[first]
    texels = np.asarray(chart_uv, np.float64)[chart_indices.reshape(-1)[first]] * [atlas.width, atlas.height]
    uv = np.stack([texels[:, 0] / size, 1.0 - texels[:, 1] / size], axis=1).astype(np.float32)
    normals = None if mesh.normals is None else np.asarray(mesh.normals)[source]
    return Mesh(
        positions=positions[source],
        indices=inverse.reshape(-1, 3).astype(np.int32),
        normals=normals,
        tangents=None,
        uv=uv,
    )
