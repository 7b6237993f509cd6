"""The names of every option, in one light module (no NumPy), shared by the library and the CLI.

Each mapping is name → what it means; the library validates against them and the command line
builds its ``choices`` and help from them, so a new filter or border appears in both at once.
"""

from .height_filters import HEIGHT_FILTERS

__all__ = [
    "FILTERS",
    "BORDERS",
    "Y_CONVENTIONS",
    "CHANNELS",
    "ENCODINGS",
    "BITS",
    "BACKENDS",
    "BLEND_METHODS",
    "INTEGRATION_BORDERS",
    "BENCH_WORKLOADS",
    "CURVATURE_BORDERS",
    "HEIGHT_BITS",
    "CURVATURE_BITS",
    "TANGENT_FRAMES",
    "BAKE_TANGENTS",
    "BAKE_SPACES",
    "BAKE_MAPS",
    "DECIMATE_VIEW",
    "TORUS_NORMALS",
    "LIGHTING_SPACES",
    "NORMALIZATIONS",
    "SCENES",
    "PREVIEW_READINGS",
    "CUBEMAP_STORAGES",
    "CUBEMAP_CHOICE_STORAGES",
    "CUBEMAP_FILTERS",
    "CUBEMAP_LAYOUTS",
    "BLOCK_QUALITIES",
    "MIP_FILTERS",
    "DDS_HEADERS",
]

#: Height → normal filters: name → what it is. The taps, radius and response of each are rows of
#: ``height_filters.HEIGHT_FILTERS``; all have unit gain on a ramp (h = column gives ∂h/∂col = 1).
FILTERS = {name: row.description for name, row in HEIGHT_FILTERS.items()}

#: Border rules: where a filter reads past the edge.
BORDERS = {
    # tileable: position n is position 0 (numpy 'wrap', OpenCV BORDER_WRAP)
    "wrap": "the image repeats (tileable textures)",
    # the edge texel repeats (numpy 'edge', OpenCV BORDER_REPLICATE)
    "clamp": "the edge texel repeats",
    # reflect about the edge texel, without repeating it (numpy 'reflect', OpenCV BORDER_REFLECT_101)
    "mirror": "reflect about the edge texel without repeating it: ... 2 1 | 0 1 2 ...",
    # reflect about the edge, repeating the edge texel (numpy 'symmetric', OpenCV BORDER_REFLECT)
    "reflect": "reflect about the edge, repeating the edge texel: ... 1 0 | 0 1 ...",
}

#: Y conventions: which way green points.
Y_CONVENTIONS = {
    "opengl": "green up (+v), as OpenGL, glTF, Blender",
    "directx": "green down, as DirectX, Unreal",
}

#: How an image with several channels becomes one height.
CHANNELS = {
    "luminance": "Rec. 709 luminance of R, G, B (0.2126, 0.7152, 0.0722), on the values as stored",
    "average": "mean of R, G, B",
    "max": "largest of R, G, B",
    "r": "red",
    "g": "green",
    "b": "blue",
    "a": "alpha",
}

#: Normal encodings → (stored channels, what it is).
ENCODINGS = {
    "rgb": (3, "n·0.5 + 0.5 in three channels (the classic normal map)"),
    "xy": (2, "x and y in two channels, z = sqrt(1 − x² − y²) on decode (BC5 style)"),
    "oct": (2, "octahedral, two channels, evenly spread precision (Cigolle et al. 2014)"),
}

#: Storage of encoded normals, as the CLI spells it → the library's ``bits``.
BITS = {"8": 8, "16": 16, "half": "half", "float": "float"}

#: Compute backends.
BACKENDS = ("auto", "opencl", "numpy")

#: Benchmark workloads (normaltools.bench, one module each), in the order the suite runs them.
BENCH_WORKLOADS = (
    "height",
    "devices",
    "codec",
    "blocks",
    "cubemap",
    "frames",
    "tessellation",
    "displacement",
    "normalmaps",
    "rendering",
    "bake",
    "end_to_end",
    "startup",
    "scale",
    "cluster",
    "studio",
)

#: Ways to blend a detail normal map into a base (docs/conventions.md, "Blending normal maps").
BLEND_METHODS = {
    "rnm": "Reoriented Normal Mapping (Barré-Brisebois & Hill 2012): the detail rotated onto the base",
    "udn": "UDN: normalize(n1.xy + n2.xy, n1.z); cheap, flattens the detail on steep bases",
    "whiteout": "Whiteout: normalize(n1.xy + n2.xy, n1.z·n2.z)",
    "partial-derivative": "slopes add: the normal of the summed height fields",
    "linear": "normalize(n1 + n2); flattens both (for comparison only)",
}

#: Borders of normal → height integration (docs/conventions.md, "Normal → height").
INTEGRATION_BORDERS = {
    "wrap": "the map tiles: Frankot–Chellappa in the Fourier domain",
    "reflect": "the map does not tile: the height is extended evenly across each edge (DCT-II Poisson)",
}

#: Curvature borders (docs/conventions.md, "Reading a normal map").
CURVATURE_BORDERS = {
    "wrap": "the map tiles",
    "reflect": "the map does not tile: the slopes are extended evenly across each edge",
}

#: Storages of integrated heights (normal2height --bits; 8 bits are not offered: they band).
HEIGHT_BITS = {"16": 16, "float": "float"}

#: Storages of a curvature map (curvature --bits).
CURVATURE_BITS = {"8": 8, "16": 16, "float": "float"}

#: Tangent frames of a mesh (render and torus --tangents), as docs/conventions.md describes them:
#: "Tangent frames on meshes", "Tangent basis: MikkTSpace".
TANGENT_FRAMES = {
    "analytic": "the surface's exact frame (the torus's parameter derivatives)",
    "lengyel": "Lengyel's per-triangle uv solve, accumulated per vertex",
    "mikktspace": "Mikkelsen's MikkTSpace, as bakers and engines compute it",
}

#: Tangent bases a bake can use (a mesh file has no analytic frame).
BAKE_TANGENTS = {name: TANGENT_FRAMES[name] for name in ("mikktspace", "lengyel")}

#: Spaces a baked normal map can be in.
BAKE_SPACES = {
    "tangent": "tangent space of the low mesh's frames (the usual normal map)",
    "object": "the high mesh's normals in object space",
}

#: Maps one bake makes from one high/low pair (``bake_maps``; docs/bake.md "The texture set"):
#: name → what a texel holds. Each is written as ``NAME_<map>.EXT`` beside the normal map.
BAKE_MAPS = {
    "normal": "the high normal in the low frame (or object space): the normal map",
    "ao": "ambient occlusion of HIGH at the hit: 1 open, 0 enclosed (cosine-weighted rays)",
    "bent": "the mean unoccluded direction at the hit, encoded like the normal map",
    "cavity": "0.5 flat, darker in concave creases, lighter on convex ridges (from curvature)",
    "curvature": "HIGH's signed mean curvature at the hit, 1/length, + convex (float)",
    "thickness": "mean distance of inward rays / the AO distance, in [0, 1]",
    "position": "the hit point normalized per axis to HIGH's bounding box (float)",
    "world-normal": "HIGH's object-space normal at the hit, encoded like a normal map",
    "height": "the signed hit distance above the low surface (float)",
    "id": "one colour per HIGH mesh part or material",
}

#: Normals of a tessellated torus.
TORUS_NORMALS = {
    "exact": "the analytic normal at each vertex",
    "averaged": "area-weighted averages of the faces' normals (what a mesh tool computes)",
}

#: Where a render lights (docs/conventions.md, "Shading (tangent space)").
LIGHTING_SPACES = {
    "world": "n taken out of the per-pixel frame into world space (exact for any frame; default)",
    "tangent": "L and V rotated into tangent space by the rows T, B, N (the notes' way; equal for "
    "orthonormal frames only)",
}

#: How a render normalizes l and h.
NORMALIZATIONS = {
    "math": "normalize()",
    "cubemap": "a normalization cube map lookup (the notes' Cg variant)",
}

#: The sample scenes of ``normaltools render`` (any mesh file is a scene too).
SCENES = {
    "wall": "the notes' brick wall: the XY plane, +Z normal, brick normal map",
    "two-planes": "wall and floor with correct per-surface frames (left) and with the map's normal "
    "used as the world normal (right): the floor comes out wrong",
    "torus": "the notes' torus (M = 6, N = 2, brick map repeated 6 × 2)",
    "bump-vs-displaced": "the bump-mapped torus (left) beside the displaced torus (right), one height map",
    "mirrored": "a plane whose uv mirrors across x = 0: w honoured (left) and ignored (right)",
}

#: Which readings ``preview --y`` shows.
PREVIEW_READINGS = {"both": "the OpenGL and the DirectX reading side by side", **Y_CONVENTIONS}

#: Texel storages of a normalization cube map: name → what a texel stores.
CUBEMAP_STORAGES = {
    "unorm8": "uint8, round(255 (n/2 + 1/2)): round to nearest, the default",
    "cg": "uint8, 128 + 127 n truncated: the Cg Tutorial's original (vectors 0.4% short)",
    "snorm8": "int8, round(127 n): signed, not range compressed",
    "unorm16": "uint16, round(65535 (n/2 + 1/2))",
    "half": "float16, n/2 + 1/2",
    "float": "float32, n/2 + 1/2",
}

#: The storages ``choose_cubemap`` tries when none are named (cg and snorm8 only on request).
CUBEMAP_CHOICE_STORAGES = ("unorm8", "unorm16", "half", "float")

#: The view ``--decimate auto`` (``decimate.auto_triangle_count``) models when not told: vertical
#: field of view in degrees, the error allowed in pixels, the image height in pixels.
DECIMATE_VIEW = {"fov": 60.0, "pixel_error": 1.0, "size": 1080}

#: Cube map lookup filters: name → what a lookup returns.
CUBEMAP_FILTERS = {
    "nearest": "the texel the direction lands in",
    "bilinear": "the four nearest texels blended; across face edges and corners when seamless",
}

#: Cube map layouts: name → what it writes.
CUBEMAP_LAYOUTS = {
    "faces": "six face images NAME_posx ... NAME_negz",
    "strip": "one image, faces stacked top to bottom (N x 6N)",
    "3x2": "one image, +X -X +Y over -Y +Z -Z (3N x 2N)",
    "cross": "one image, the horizontal cross (4N x 3N), for looking at",
    "dds": "DirectDraw Surface cube map: RGBA8 (legacy header) or RGBA16F (DX10 header)",
    "ktx": "KTX 1.1 cube map",
    "ktx2": "KTX 2.0 cube map, RGBA8 or RGBA16F",
}

#: Block encoder efforts (--quality). The encoder (normaltools.blocks.encoder.QUALITIES) and the
#: texture options (cli/texture_output.py) name the same three; tests/test_choices.py checks it.
BLOCK_QUALITIES = {
    "fast": "range endpoints and two weighted least-squares refits; indices chosen jointly for the angle",
    "normal": "endpoints searched within ±2 codes of the range; indices chosen jointly for the angle",
    "best": "±3 codes, then one ±1 step of each endpoint on the rebuilt normal's error (BC4: ±4 codes)",
}

#: Mip filters (--mip-filter), as normaltools.mips.MIP_FILTERS names them (tests/test_choices.py).
MIP_FILTERS = {
    # area average: exact footprint means, lengths ≤ 1 (the spread), the default
    "box": "box over 2×2 (3-tap polyphase box on odd sizes): exact footprint averages",
    # sharper, less blur; negative lobes can make |n̄| slightly exceed 1
    "kaiser": "Kaiser-windowed sinc, radius 3 output texels, beta 4: sharper than box",
}

#: DDS headers (--dds-header; normaltools.io.dds writes both).
DDS_HEADERS = {
    "dx10": "the DX10 extension header with its DXGI format (the default)",
    "legacy": "the legacy FourCC header (ATI2, DXT5, DXT1) for old readers",
}
