"""PLY meshes (binary; little-endian written, either byte order read): x y z, nx ny nz, the
tangent as the extra properties tx ty tz tw, and uv as ``u v`` (v up), faces as
``vertex_indices`` lists of three signed 32-bit indices.

The reader takes one vertex and one face element of any PLY scalar types, triangles only; integer
face properties after the index list are allowed, and ``material_index`` gives the faces' groups.
``normaltools.io.mesh`` chooses this module by extension and checks the arrays on either side.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InvalidDataError
from ..frames import Mesh
from .mesh_arrays import CHUNK_ROWS, MeshFile, row_blocks

__all__ = ["write_ply", "read_ply", "GROUP_PROPERTY"]

#: The integer face property that names each triangle's group (the bake's id map); without it a
#: PLY mesh is one group.
GROUP_PROPERTY = "material_index"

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


def write_ply(staged, arrays) -> None:
    """Write the checked mesh arrays as binary little-endian PLY into a staged file, a block of
    rows at a time.

    Parameters
    ----------
    staged : normaltools.io.publish.StagedFile
        Where the bytes go (``write``).
    arrays : dict of str to ndarray or None
        ``positions``, ``indices`` and ``normals``, ``tangents``, ``uv`` (or None), as
        ``write_mesh`` checked them.
    """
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
    for block in row_blocks(arrays["indices"]):
        faces = np.empty(len(block), dtype=face_type)
        faces["count"] = 3
        faces["indices"] = block
        staged.write(faces.view(np.uint8))


def read_ply(path: Path) -> MeshFile:
    """The vertex and face elements of a binary PLY file, its header and sizes checked
    (``read_mesh`` then checks the arrays).

    Parameters
    ----------
    path : pathlib.Path

    Returns
    -------
    MeshFile
        Its mesh (float64 arrays, int64 indices, v up); no normal texture.
    """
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
            extra = properties[1:]  # integer scalars after the index list (material_index: groups)
            if any(len(p) != 2 or _PLY_TYPES.get(p[0], "f")[-2] not in "iu" for p in extra):
                raise InvalidDataError("face properties after the index list must be integer scalars")
            if (
                len(properties) < 1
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
                    *[(p[1], _PLY_TYPES[p[0]].replace("<", order)) for p in extra],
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
    mesh = Mesh(
        positions=positions,
        indices=faces["indices"].astype(np.int64),
        normals=columns(_PLY_PROPERTIES["normals"]),
        tangents=columns(_PLY_PROPERTIES["tangents"]),
        uv=columns(_PLY_PROPERTIES["uv"]),
    )
    if GROUP_PROPERTY in (faces.dtype.names or ()):
        values, groups = np.unique(faces[GROUP_PROPERTY].astype(np.int64), return_inverse=True)
        names = tuple(f"{GROUP_PROPERTY} {value}" for value in values.tolist())
        mesh = mesh.replace(groups=groups.reshape(-1).astype(np.int32), group_names=names)
    return MeshFile(mesh)
