"""Files in and out: the only library package that touches files.

``images`` reads and writes pixels through OpenImageIO; the cube map containers, the mesh
formats and animated PNGs (``apng``, encoded by Pillow) have modules of their own. Every writer
publishes through ``publish`` (staged in the target folder, verified, then linked or renamed into
place; several outputs as one transaction). ``normaltools.native`` (outside the package: the
runtime uses it too) keeps native libraries' stderr lines and undecodable error strings out of the
user's way.
"""

from .apng import encode_apng, write_apng
from .cubemap import read_ktx_cubemap, write_cubemap
from .gltf import write_baked_gltf
from .images import (
    READABLE_EXTENSIONS,
    WRITABLE_DTYPES,
    atomic_output,
    check_output_path,
    max_image_pixels,
    read_image,
    same_file,
    write_image,
)
from .mesh import MESH_FORMATS, read_mesh, write_mesh
from .publish import OutputExistsError, Transaction, is_temporary_name, publication
from .textures import (
    Texture,
    TextureOutput,
    check_texture_output,
    default_roughness_path,
    read_texture,
    write_normal_texture,
    write_scalar_texture,
    write_texture,
)

__all__ = [
    "MESH_FORMATS",
    "OutputExistsError",
    "READABLE_EXTENSIONS",
    "Transaction",
    "WRITABLE_DTYPES",
    "atomic_output",
    "check_output_path",
    "is_temporary_name",
    "max_image_pixels",
    "publication",
    "read_image",
    "read_ktx_cubemap",
    "read_mesh",
    "Texture",
    "TextureOutput",
    "default_roughness_path",
    "check_texture_output",
    "encode_apng",
    "read_texture",
    "same_file",
    "write_apng",
    "write_cubemap",
    "write_image",
    "write_mesh",
    "write_baked_gltf",
    "write_normal_texture",
    "write_scalar_texture",
    "write_texture",
]
