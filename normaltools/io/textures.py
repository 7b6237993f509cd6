"""GPU texture files: what a DDS or KTX2 file holds, and the choice of container by extension.

A ``Texture`` is one texture format (``normaltools.blocks.TEXTURE_FORMATS``), a level-0 size, 2-D
or a cube map, and its mip levels, level 0 first; each level is the array ``encode_texture``
returns ((BH, BW, bytes) uint8 blocks or (H, W, C) texels), with a leading axis of 6 faces
(+X, −X, +Y, −Y, +Z, −Z) for a cube map. The writers stream it level by level (face by face for
DDS) through ``write_chunks`` (``normaltools.io.publish``); the readers check every size against the file before slicing.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..blocks.textures import TEXTURE_FORMATS, level_bytes, texture_format
from ..errors import ImageFileError, InvalidDataError, UsageError
from .files import check_input_file
from .images import check_output_path
from .publish import publication

#: Texture containers by extension.
CONTAINERS = {".dds": "DirectDraw Surface (DX10 header, or legacy FourCC)", ".ktx2": "KTX 2.0 (Khronos)"}


@dataclass
class Texture:
    """A texture ready for a container: ``levels[k]`` is level k's array (faces first for a cube)."""

    format: str
    height: int
    width: int
    levels: list
    cube: bool = False

    def level_size(self, k: int) -> tuple[int, int]:
        return max(1, self.height >> k), max(1, self.width >> k)

    def level_shape(self, k: int) -> tuple[int, ...]:
        spec = TEXTURE_FORMATS[self.format]
        h, w = self.level_size(k)
        shape = ((-(-h // 4), -(-w // 4), spec.unit_bytes) if spec.block else (h, w, spec.channels))
        return ((6,) if self.cube else ()) + shape

    def level_dtype(self) -> np.dtype:
        return np.dtype(TEXTURE_FORMATS[self.format].dtype)

    def face_bytes(self, k: int) -> int:
        h, w = self.level_size(k)
        return level_bytes(self.format, h, w)

    def check(self) -> "Texture":
        """Raise ``InvalidDataError`` unless every level has the shape and dtype its format needs."""
        texture_format(self.format)
        if self.height < 1 or self.width < 1:
            raise InvalidDataError(f"a texture is at least 1×1, not {self.height}×{self.width}")
        if self.cube and self.height != self.width:
            raise InvalidDataError(f"cube map faces are square, not {self.height}×{self.width}")
        if not 1 <= len(self.levels) <= max(self.height, self.width).bit_length():
            raise InvalidDataError(f"a {self.height}×{self.width} texture has 1 to "
                                   f"{max(self.height, self.width).bit_length()} levels, not {len(self.levels)}")
        for k, level in enumerate(self.levels):
            level = np.asarray(level)
            if level.shape != self.level_shape(k) or level.dtype != self.level_dtype():
                raise InvalidDataError(f"{self.format} level {k} must be a {self.level_shape(k)} "
                                       f"{self.level_dtype()} array, not {level.shape} {level.dtype}")
        return self

    def face_level_bytes(self, k: int, face: int) -> bytes:
        level = np.asarray(self.levels[k])
        data = level[face] if self.cube else level
        little = data.dtype.newbyteorder("<")
        return np.ascontiguousarray(data, dtype=little).tobytes()


def container_of(path) -> str:
    """``.dds`` or ``.ktx2`` from the name; ``UsageError`` for anything else."""
    extension = Path(path).suffix.lower()
    if extension not in CONTAINERS:
        raise UsageError(f"{path}: a texture file is .dds or .ktx2, not {extension or 'a name without an extension'}")
    return extension


def write_chunks(path, chunks, *, inputs=(), overwrite=True, transaction=None) -> Path:
    """Stream byte strings one after another into ``path``, published all or nothing (the one
    writer of every container built from bytes: DDS, KTX2, KTX 1.1 cube maps)."""
    path = check_output_path(path, inputs=inputs)  # an existing name: found when publishing
    with publication(transaction) as joined:
        staged = joined.stage(path, overwrite=overwrite)
        try:
            for chunk in chunks:
                staged.write(chunk)
        except ImageFileError:
            raise
        except OSError as error:
            raise ImageFileError(f"{path}: writing failed ({error.strerror or error})") from error
    return path


def read_bytes(path) -> bytes:
    path = check_input_file(path)  # a FIFO or a device (a link to /dev/zero) would block or never end
    try:
        return Path(path).read_bytes()
    except OSError as error:
        raise ImageFileError(f"{path}: cannot read ({error.strerror or error})") from error


def check_texture_output(path, *, format: str, cube: bool = False, legacy_dds: bool = False) -> str:
    """Refuse a texture output that its container cannot hold, before any work; returns the container."""
    container = container_of(path)
    texture_format(format)
    if container == ".dds":
        from .dds import check_dds_format

        check_dds_format(path, format, legacy=legacy_dds)
    elif legacy_dds:
        raise UsageError(f"{path}: the legacy DDS header applies to .dds outputs only")
    return container


def write_texture(path, texture: Texture, *, legacy_dds: bool = False, inputs=(), overwrite=True,
                  transaction=None) -> Path:
    """Write ``texture`` as DDS or KTX2, by ``path``'s extension (``overwrite`` and ``transaction``
    as for ``write_image``)."""
    container = check_texture_output(path, format=texture.format, cube=texture.cube, legacy_dds=legacy_dds)
    if container == ".dds":
        from .dds import write_dds

        return write_dds(path, texture, legacy=legacy_dds, inputs=inputs, overwrite=overwrite,
                         transaction=transaction)
    from .ktx2 import write_ktx2

    return write_ktx2(path, texture, inputs=inputs, overwrite=overwrite, transaction=transaction)


def read_texture(path) -> Texture:
    """Read a DDS or KTX2 file this project writes (the formats of ``TEXTURE_FORMATS``)."""
    container = container_of(path)
    if container == ".dds":
        from .dds import read_dds

        return read_dds(path)
    from .ktx2 import read_ktx2

    return read_ktx2(path)
