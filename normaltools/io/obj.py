"""Wavefront OBJ meshes: ``v``, ``vt`` (v up, OBJ's own convention) and ``vn`` records and
triangle ``f`` records, written and read.

OBJ has no tangents or normal-map slot without a material file, so those are not written
(importers recompute tangents). The reader takes what the writer writes and what other tools
commonly write of it (``v`` with w or vertex colours, ``vt`` with one to three values, negative
indices), and the faces' groups for the bake's id map: their ``usemtl`` material, or their
``o``/``g`` part where no material is named. ``normaltools.io.mesh``
chooses this module by extension and checks the arrays on either side.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidDataError
from ..frames import Mesh
from .mesh_arrays import MeshFile, row_blocks

__all__ = ["OBJ_CHUNK_ROWS", "write_obj", "read_obj"]

#: OBJ formats its lines through Python numbers, so it takes smaller blocks (≈ 2 MB of them) than
#: ``CHUNK_ROWS``.
OBJ_CHUNK_ROWS = 1 << 12


def write_obj(staged, arrays) -> None:
    """Write the checked mesh arrays as OBJ text into a staged file, a block of rows at a time.

    Parameters
    ----------
    staged : normaltools.io.publish.StagedFile
        Where the bytes go (``write``).
    arrays : dict of str to ndarray or None
        ``positions``, ``indices`` and ``normals``, ``uv`` (or None), as ``write_mesh`` checked
        them (float32, integer indices); ``tangents`` are not stored.
    """

    def write_rows(values, line):
        # One %-format per block of rows: the Python numbers live only as long as their block.
        for block in row_blocks(values, OBJ_CHUNK_ROWS):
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
    for block in row_blocks(arrays["indices"], OBJ_CHUNK_ROWS):  # v[/vt][/vn] share one index, 1-based
        write_rows(np.repeat(block.astype(np.int64) + 1, repeats, axis=1), line)


#: Values a record may have: v x y z [w] or x y z r g b (vertex colours), vt u [v [w]], vn x y z.
_OBJ_WIDTHS = {"v": (3, 4, 6), "vt": (1, 2, 3), "vn": (3,)}


def read_obj(path: Path) -> MeshFile:
    """The triangles and ``v``/``vt``/``vn`` records of an OBJ file, each record checked
    (``read_mesh`` then checks the arrays).

    Corners whose ``v``, ``vt`` and ``vn`` indices differ (``f 1/2/3``, as Blender, Maya and ZBrush
    write them) are split: each distinct (v, vt, vn) triple becomes one vertex, in the order the
    faces first use it. Where every corner uses one index for all three and there are as many
    ``vt``/``vn`` records as ``v``, the vertices are the ``v`` records as they stand.

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    MeshFile
        Its mesh (float64 arrays, int64 indices, v up); no normal texture.
    """
    records = {"v": [], "vt": [], "vn": []}
    corners = []  # (v, vt, vn) of each face corner, 0-based, -1 where the corner names none
    # The (usemtl, o/g) names in force at each face: the faces' groups (``_face_groups``).
    current: dict[str, str | None] = {"usemtl": None, "part": None}
    face_names = []
    with open(path, encoding="utf-8") as stream:
        for number, line in enumerate(stream, 1):
            fields = line.split()
            if not fields or fields[0].startswith("#"):
                continue
            if fields[0] == "usemtl":
                current["usemtl"] = " ".join(fields[1:])
            elif fields[0] in ("o", "g"):
                current["part"] = " ".join(fields[1:])
            elif fields[0] in records:
                if len(fields) - 1 not in _OBJ_WIDTHS[fields[0]]:
                    raise InvalidDataError(f"line {number}: {fields[0]} with {len(fields) - 1} values")
                values = [float(x) for x in fields[1:]]
                records[fields[0]].append((values + [0.0, 0.0])[: {"v": 3, "vt": 2, "vn": 3}[fields[0]]])
            elif fields[0] == "f":
                if len(fields) != 4:
                    raise InvalidDataError(f"line {number}: only triangles are supported")
                corners.extend(_obj_corner(field, records, number) for field in fields[1:])
                face_names.append((current["usemtl"], current["part"]))
    positions = np.array(records["v"], np.float64).reshape(-1, 3)
    if len(positions) == 0:
        raise InvalidDataError("no vertices")
    triples = np.array(corners, np.int64).reshape(-1, 3)
    for column, key in ((1, "vt"), (2, "vn")):
        named = triples[:, column] >= 0
        if named.any() and not named.all():
            raise InvalidDataError(f"some face corners name a {key} and others do not")
    arrays = {key: np.array(records[key], np.float64) if records[key] else None for key in ("vt", "vn")}
    used = [key for column, key in ((1, "vt"), (2, "vn")) if len(triples) and triples[0, column] >= 0]
    one_index = all(
        np.array_equal(triples[:, column], triples[:, 0]) and len(records[key]) == len(positions)
        for column, key in ((1, "vt"), (2, "vn"))
        if key in used
    )
    if one_index:  # the v records are the vertices; vt and vn records, if any, one per vertex
        for key in ("vt", "vn"):
            if records[key] and len(records[key]) != len(positions):
                raise InvalidDataError(
                    f"{len(records[key])} {key} records for {len(positions)} vertices, and no face corner names one"
                )
        indices = triples[:, 0]
        uv, normals = arrays["vt"], arrays["vn"]
    else:  # split: one vertex per distinct (v, vt, vn) triple, in the order of first use
        distinct, first, indices = np.unique(triples, axis=0, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        distinct, indices = distinct[order], rank[indices.reshape(-1)]
        positions = positions[distinct[:, 0]]
        uv = arrays["vt"][distinct[:, 1]] if "vt" in used and arrays["vt"] is not None else None
        normals = arrays["vn"][distinct[:, 2]] if "vn" in used and arrays["vn"] is not None else None
    groups, group_names = _face_groups(face_names)
    mesh = Mesh(positions=positions, indices=indices.reshape(-1, 3), normals=normals, uv=uv)
    return MeshFile(mesh.replace(groups=groups, group_names=group_names))


def _face_groups(face_names):
    """Each face's group and the groups' names, numbered in order of first use: by ``usemtl``
    where the file names a material, else by ``o``/``g`` where it names a part, else None (one
    group). Faces before the first name form the group ``"default"``."""
    for column in (0, 1):
        names = [pair[column] for pair in face_names]
        if any(name is not None for name in names):
            order = {}
            groups = np.array([order.setdefault(name or "default", len(order)) for name in names], np.int32)
            return groups, tuple(order)
    return None, None


def _obj_corner(field: str, records, number: int) -> tuple[int, int, int]:
    """The 0-based (v, vt, vn) of one face corner ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` (1-based,
    negative counting back from the last record read); -1 for an index the corner does not name."""
    parts = field.split("/")
    if len(parts) > 3 or parts[0] == "":
        raise InvalidDataError(f"line {number}: bad face corner {field!r}")
    resolved = [-1, -1, -1]
    for slot, (key, part) in enumerate(zip(("v", "vt", "vn"), parts)):
        if part == "":
            continue
        index = int(part)
        count = len(records[key])
        if index == 0 or not -count <= index <= count:
            raise InvalidDataError(f"line {number}: {key} index {index} refers to no record ({count} so far)")
        resolved[slot] = index - 1 if index > 0 else count + index
    return resolved[0], resolved[1], resolved[2]
