"""The renderer: sample scenes lit in tangent space through the shared ray caster, the analytic
torus as ground truth, sRGB pictures. See docs/render.md for the camera and shading conventions.
"""

from .analytic import cast_torus, torus_parameters
from .renderer import (TEXTURE_FILTERS, AnalyticTorus, Render, Scene, analytic_surface, encode_srgb, mip_lod, render,
                       side_by_side)
from .scenes import (SCENES, TORUS, AutoTessellation, BuiltScene, brick_height, build_scene, brick_normal_map, bump_vs_displaced_scenes, mesh_scene,
                     mirrored_mesh, mirrored_scenes, preview_scenes, quad, torus_mesh, torus_scene,
                     torus_segments_for_camera, two_planes_meshes, two_planes_scenes, uv_sphere, verify_torus_tessellation, wall_scene)

__all__ = [
    "SCENES", "TEXTURE_FILTERS", "TORUS", "AnalyticTorus", "AutoTessellation", "BuiltScene", "build_scene", "mip_lod", "Render", "Scene", "analytic_surface", "brick_height",
    "brick_normal_map", "bump_vs_displaced_scenes", "cast_torus", "encode_srgb", "mesh_scene",
    "mirrored_mesh", "mirrored_scenes", "preview_scenes", "quad", "render", "side_by_side", "torus_mesh",
    "torus_parameters", "torus_scene", "torus_segments_for_camera", "two_planes_meshes", "two_planes_scenes",
    "uv_sphere", "verify_torus_tessellation", "wall_scene",
]
