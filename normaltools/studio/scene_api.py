"""The studio's API for the lit 3D view: scenes (meshes with their tangent frames), cameras,
lights and materials as ``normaltools render`` builds them, and the normal map's texels."""

from __future__ import annotations
