"""Files in and out: the only library package that touches files.

``images`` reads and writes pixels through OpenImageIO; the cube map containers and the mesh
formats have modules of their own. Every writer goes through ``atomic_output``.
"""

from .images import (
    READABLE_EXTENSIONS,
    WRITABLE_DTYPES,
    atomic_output,
    check_output_path,
    read_image,
    same_file,
    write_image,
)
from .cubemap import read_ktx_cubemap, write_cubemap
from .mesh import MESH_FORMATS, read_mesh, write_mesh
from .textures import Texture, check_texture_output, read_texture, write_texture

__all__ = [
    "MESH_FORMATS",
    "READABLE_EXTENSIONS",
    "WRITABLE_DTYPES",
    "atomic_output",
    "check_output_path",
    "read_image",
    "read_ktx_cubemap",
    "read_mesh",
    "Texture",
    "check_texture_output",
    "read_texture",
    "same_file",
    "write_cubemap",
    "write_image",
    "write_mesh",
    "write_texture",
]
