"""The one ray caster (STYLE §14), shared by the renderer and the baker.

- ``build(positions, indices, method="lbvh"|"sah") -> BVH``: a four-wide bounding volume
  hierarchy from a linear BVH (default) or a binned-SAH build (``bvh``);
- ``cast(bvh, origins, directions, tmin=, tmax=) -> Hits``: nearest hits (t, triangle, barycentrics);
- ``cast_camera(bvh, camera, supersample=)``: the nearest hits of a camera's primary rays, the
  rays generated in the kernel (no ray arrays);
- ``occluded(bvh, origins, directions, tmin=, tmax=)``: any-hit, for shadow rays;
- ``Camera``: the pinhole camera and its primary rays (``camera``).

The triangle test is watertight (Woop, Benthin and Wald 2013): see ``kernels/raycast.cl``.
"""

from .bvh import BVH, build
from .camera import Camera
from .cast import Hits, cast, cast_camera, occluded

__all__ = ["BVH", "Camera", "Hits", "build", "cast", "cast_camera", "occluded"]
