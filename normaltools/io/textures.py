"""GPU texture files: what a DDS or KTX2 file holds, and the choice of container by extension.

A ``Texture`` (``normaltools.blocks.Texture``) is one texture format of the registry
(``normaltools.blocks.TEXTURE_FORMATS``), a level-0 size, 2-D or a cube map, and its mip levels.
The container modules ``dds`` and ``ktx2`` stream it level by level (face by face for DDS) through
``chunks.write_chunks``; their readers check every size against the file before slicing. This
module sits above both and imports them; neither imports it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..blocks.textures import SCALAR_FORMATS, Texture, encode_mip_chain, texture_format
from ..errors import InvalidDataError, UsageError
from .chunks import read_bytes, write_chunks
from .dds import check_dds_format, read_dds, write_dds
from .ktx2 import check_ktx2_format, read_ktx2, write_ktx2
from .publish import publication

#: Texture containers by extension.
CONTAINERS = {".dds": "DirectDraw Surface (DX10 header, or legacy FourCC)", ".ktx2": "KTX 2.0 (Khronos)"}


def container_of(path) -> str:
    """``.dds`` or ``.ktx2`` from the name; ``UsageError`` for anything else."""
    extension = Path(path).suffix.lower()
    if extension not in CONTAINERS:
        raise UsageError(f"{path}: a texture file is .dds or .ktx2, not {extension or 'a name without an extension'}")
    return extension


def check_texture_output(path, *, format: str, cube: bool = False, legacy_dds: bool = False) -> str:
    """Refuse a texture output that its container cannot hold, before any work.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.dds`` or ``.ktx2`` file.
    format : str
        One of ``TEXTURE_FORMATS``.
    cube : bool
        A cube map.
    legacy_dds : bool
        A DDS file with the legacy header (no DX10 extension).

    Returns
    -------
    str
        The container (``CONTAINERS``).
    """
    container = container_of(path)
    texture_format(format)
    if container == ".dds":
        check_dds_format(path, format, legacy=legacy_dds)
    elif legacy_dds:
        raise UsageError(f"{path}: the legacy DDS header applies to .dds outputs only")
    else:
        check_ktx2_format(path, format)
    return container


def write_texture(
    path, texture: Texture, *, legacy_dds: bool = False, inputs=(), overwrite=True, transaction=None
) -> Path:
    """Write ``texture`` as DDS or KTX2, by ``path``'s extension.

    Parameters
    ----------
    path : str or os.PathLike
        A ``.dds`` or ``.ktx2`` file.
    texture : Texture
        The levels (or cube faces) and their format.
    legacy_dds : bool
        A DDS file with the legacy header (no DX10 extension).
    inputs : sequence of paths
        As for ``write_image``.
    overwrite : bool
        As for ``write_image``.
    transaction : Transaction, optional
        As for ``write_image``.

    Returns
    -------
    pathlib.Path
        ``path``.
    """
    container = check_texture_output(path, format=texture.format, cube=texture.cube, legacy_dds=legacy_dds)
    if container == ".dds":
        return write_dds(path, texture, legacy=legacy_dds, inputs=inputs, overwrite=overwrite, transaction=transaction)
    return write_ktx2(path, texture, inputs=inputs, overwrite=overwrite, transaction=transaction)


def read_texture(path, *, max_pixels=None) -> Texture:
    """Read a DDS or KTX2 file this project writes (the formats of ``TEXTURE_FORMATS``).

    Parameters
    ----------
    max_pixels : int, optional
        Refuse a texture of more level-0 texels (all faces) than this, from its header, before
        its data is read (default ``max_image_pixels()``, as for ``read_image``).

    Returns
    -------
    Texture

    Raises
    ------
    ImageFileError
        Not such a file, truncated, larger than ``max_pixels``, or float texels NaN or infinite.
    """
    reader = read_dds if container_of(path) == ".dds" else read_ktx2
    return reader(path, max_pixels=max_pixels)


@dataclass(frozen=True)
class TextureOutput:
    """What ``write_normal_texture`` or ``write_scalar_texture`` wrote."""

    path: Path
    format: str
    levels: int
    roughness_path: Path | None = None

    def summary(self) -> str:
        """``bc5, 6 levels; roughness → OUT_roughness.dds``: the line the command line prints."""
        text = f"{self.format}, {self.levels} level{'s' if self.levels > 1 else ''}"
        return text + (f"; roughness → {self.roughness_path}" if self.roughness_path is not None else "")


def default_roughness_path(path) -> Path:
    """Where the roughness chain goes by default: ``NAME_roughness.EXT`` beside ``NAME.EXT``.

    Parameters
    ----------
    path : str or os.PathLike
        The normal texture.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    return path.with_name(f"{path.stem}_roughness{path.suffix}")


def write_normal_texture(
    path,
    normals,
    *,
    format: str = "bc5",
    quality: str = "normal",
    mips: bool = False,
    border: str = "wrap",
    filter: str = "box",
    legacy_dds: bool = False,
    roughness=None,
    roughness_map=None,
    roughness_path=None,
    inputs=(),
    overwrite=True,
    backend=None,
    queue=None,
) -> TextureOutput:
    """Encode a normal map (and its mip chain) into ``path`` (.dds or .ktx2), with the roughness
    chain of its spread beside it; both are published together or not at all.

    Parameters
    ----------
    normals : (H, W, 3) array_like
        Unit normals.
    format : str
        One of ``NORMAL_FORMATS`` (the registry's normal formats).
    mips : bool
        The chain (``encode_mip_chain``): each level renormalized and encoded.
    border : str
    filter : str
    quality : str
    roughness : float, optional
        Base GGX α: also write the roughness chain (``roughness_mip_chain``) as ``r8``.
    roughness_map : (H, W) array_like, optional
        Base α per texel, in [0, 1], instead of ``roughness``.
    roughness_path : path, optional
        Where the roughness chain goes; default ``NAME_roughness.EXT`` (``default_roughness_path``).
    inputs : sequence of paths
        As for ``write_image``: the files that must not be replaced, and whether ``path`` and the
        roughness file (named or not) may be; an existing one is refused before either is written.
    overwrite : bool

    Returns
    -------
    TextureOutput
        The texture's path, format and level count, and the roughness file's path if one was written.
    """
    from ..roughness import encode_roughness, roughness_mip_chain

    spec = texture_format(format)
    if not spec.normals:
        raise UsageError(f"{format} stores one channel, not normals; write it with write_scalar_texture")
    if roughness is not None and roughness_map is not None:
        raise UsageError("give roughness or roughness_map, not both")
    path = Path(path)
    levels, chain = encode_mip_chain(
        normals, format=format, quality=quality, mips=mips, border=border, filter=filter, backend=backend, queue=queue
    )
    height, width = np.asarray(normals).shape[:2]
    target, rough = None, None
    if roughness is not None or roughness_map is not None:
        # computed (and so validated) before anything is written
        target = Path(roughness_path) if roughness_path is not None else default_roughness_path(path)
        alphas = roughness_mip_chain(
            chain,
            roughness=roughness or 0.0,
            roughness_map=roughness_map,
            border=border,
            filter=filter,
            backend=backend,
            queue=queue,
        )
        rough = Texture("r8", height, width, encode_roughness(alphas))
    with publication() as transaction:
        write_texture(
            path,
            Texture(format, height, width, levels),
            legacy_dds=legacy_dds and container_of(path) == ".dds",
            inputs=inputs,
            overwrite=overwrite,
            transaction=transaction,
        )
        if target is not None and rough is not None:  # both or neither
            write_texture(target, rough, inputs=[*inputs, path], overwrite=overwrite, transaction=transaction)
    return TextureOutput(path, format, len(levels), target)


def write_scalar_texture(
    path,
    values,
    *,
    format: str = "bc4",
    quality: str = "normal",
    mips: bool = False,
    border: str = "wrap",
    filter: str = "box",
    legacy_dds: bool = False,
    inputs=(),
    overwrite=True,
    backend=None,
    queue=None,
) -> TextureOutput:
    """Encode one scalar channel — heights, roughness, AO — (and its mip chain) into ``path``.

    Parameters
    ----------
    values : (H, W) array_like
        In [0, 1] (bc4, r8) or [−1, 1] (bc4s); values outside are refused (rescale them first).
    format : str
        One of ``SCALAR_FORMATS``.

    Returns
    -------
    TextureOutput

    Notes
    -----
    The values are not normals: nothing is renormalized, and each mip level holds the plain
    (box or Kaiser) averages of level 0 (``mip_chain``).
    """
    spec = texture_format(format)
    if spec.normals:
        raise UsageError(f"{format} stores normals; write one channel as one of {', '.join(SCALAR_FORMATS)}")
    values = np.asarray(values)
    if values.ndim == 3 and values.shape[2] == 1:
        values = values[:, :, 0]
    if values.ndim != 2 or 0 in values.shape:
        raise InvalidDataError(f"a one-channel texture is an (H, W) array; got shape {values.shape}")
    if values.dtype.kind in "fc" and not np.isfinite(values).all():
        raise InvalidDataError("the values contain NaN or infinite values")
    low, high = spec.value_range
    if values.size and (values.min() < low or values.max() > high):
        raise InvalidDataError(
            f"the values span [{values.min():g}, {values.max():g}]; {format} stores "
            f"[{low:g}, {high:g}]: rescale them first"
        )
    levels, _ = encode_mip_chain(
        values, format=format, quality=quality, mips=mips, border=border, filter=filter, backend=backend, queue=queue
    )
    height, width = values.shape
    path = Path(path)
    write_texture(
        path,
        Texture(format, height, width, levels),
        legacy_dds=legacy_dds and container_of(path) == ".dds",
        inputs=inputs,
        overwrite=overwrite,
    )
    return TextureOutput(path, format, len(levels))


__all__ = [
    "CONTAINERS",
    "Texture",
    "TextureOutput",
    "check_texture_output",
    "container_of",
    "default_roughness_path",
    "read_bytes",
    "read_texture",
    "write_chunks",
    "write_normal_texture",
    "write_scalar_texture",
    "write_texture",
]
