"""normaltools: height fields to tangent-space normal maps, normal codecs, normalization cube maps
and tangent frames, computed by OpenCL kernels (PoCL on the CPU) with NumPy references.

The public functions are imported on first use, so ``import normaltools`` (and the command line's
``--help``) stays fast.
"""

import importlib

__version__ = "0.1.0"

#: Public name → the module that defines it.
_EXPORTS = {
    "height_to_normal": "height",
    "height_to_normal_map": "height",
    "height_from_image": "height",
    "stream_height_to_normal_map": "stream",
    "FILTERS": "choices",
    "BORDERS": "choices",
    "encode_normals": "codec",
    "decode_normals": "codec",
    "ENCODINGS": "choices",
    "unit_heights": "height",
    "torus_surface": "torus",
    "tessellate_torus": "torus",
    "torus_segments_for_tolerance": "torus",
    "measure_torus_error": "torus",
    "TorusMesh": "torus",
    "Mesh": "frames",
    "lengyel_tangents": "frames",
    "fixed_up_tangents": "frames",
    "orthonormal_basis": "frames",
    "vertex_normals": "frames",
    "world_to_tangent": "frames",
    "tangent_to_world": "frames",
    "frame_errors": "frames",
    "FrameStatus": "frames",
    "displace_torus": "displacement",
    "bump_and_displacement": "displacement",
    "normalization_cubemap": "cubemap",
    "cubemap_lookup": "cubemap",
    "cubemap_error": "cubemap",
    "choose_cubemap": "cubemap",
    "CubemapError": "cubemap",
    "CubemapChoice": "cubemap",
    "normal_mip_chain": "mips",
    "mip_chain": "mips",
    "encode_blocks": "blocks",
    "decode_blocks": "blocks",
    "encode_texture": "blocks",
    "decode_texture": "blocks",
    "encode_mip_chain": "blocks",
    "TEXTURE_FORMATS": "blocks",
    "spread_roughness": "roughness",
    "roughness_mip_chain": "roughness",
    "toksvig_exponent": "roughness",
    "Texture": "io",
    "write_texture": "io",
    "write_normal_texture": "io",
    "write_scalar_texture": "io",
    "read_texture": "io",
    "write_cubemap": "io",
    "read_ktx_cubemap": "io",
    "read_mesh": "io",
    "write_mesh": "io",
    "read_image": "io",
    "write_image": "io",
    "atomic_output": "io",
    "blend_normals": "blend",
    "BLEND_METHODS": "choices",
    "normal_to_height": "integrate",
    "IntegrationReport": "integrate",
    "normal_curvature": "curvature",
    "curvature_mask": "curvature",
    "inspect_normal_map": "inspect",
    "repair_normal_map": "inspect",
    "NormalMapReport": "inspect",
    "Finding": "inspect",
    "normals_from_image": "fields",
    "shade": "shading",
    "interpolate_surface": "shading",
    "Light": "shading",
    "Material": "shading",
    "default_queue": "runtime",
    "device_info": "runtime",
    "bake_normals": "bake",
    "check_bake_mesh": "bake",
    "image_kind": "kinds",
    "check_kind": "kinds",
    "check_normal_map_output": "kinds",
    "mikktspace_tangents": "mikktspace",
    "mikktspace_mesh": "mikktspace",
    "orthogonalize_tangents": "frames",
    "unitize": "vectors",
    "finite_number": "fields",
    "check_encoding": "codec",
    "check_blend_options": "blend",
    "check_curvature_options": "curvature",
    "check_integration_options": "integrate",
    "texture_format": "blocks",
    "Camera": "raycast",
    "preview_scenes": "render",
    "side_by_side": "render",
    "encode_srgb": "render",
    "SCENES": "render",
    "convert_tiled": "dask",
    "write_apng": "io",
    "encode_apng": "io",
    "check_output_path": "io",
    "check_texture_output": "io",
    "same_file": "io",
    "max_image_pixels": "io",
    "is_temporary_name": "io",
    "publication": "io",
    "default_roughness_path": "io",
    "image_size": "io.bands",
    "read_geotiff_tags": "io.bands",
    "is_zarr_store": "io.tiles",
    "exclusive_stderr": "native",
    "HeightOptions": "height",
    "convert_height_file": "height_files",
    "conversion_mode": "height_files",
    "converts_by_tiles": "height_files",
    "file_errors": "height_files",
    "is_global_filter": "height_filters",
    "quantize_height": "integrate",
    "build_scene": "render",
    "caption": "render.captions",
    "NormaltoolsError": "errors",
    "UsageError": "errors",
    "InvalidDataError": "errors",
    "ImageFileError": "errors",
    "OpenCLUnavailableError": "errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'normaltools' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
