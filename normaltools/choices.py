"""The names of every option, in one light module (no NumPy), shared by the library and the CLI.

Each mapping is name → what it means; the library validates against them and the command line
builds its ``choices`` and help from them, so a new filter or border appears in both at once.
"""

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
]

#: Height → normal filters. All have unit gain on a ramp (h = column gives ∂h/∂col = 1).
FILTERS = {
    "forward": "forward difference h[c+1] − h[c]; cheapest, shifted half a texel",
    "central": "central difference (h[c+1] − h[c−1]) / 2; no smoothing",
    "sobel3": "Sobel 3×3: [−1 0 1] ⊗ [1 2 1] / 8 (the default)",
    "scharr": "Scharr 3×3: [−1 0 1] ⊗ [3 10 3] / 32; the most rotation-invariant 3×3",
    "prewitt": "Prewitt 3×3: [−1 0 1] ⊗ [1 1 1] / 6",
    "sobel5": "Sobel 5×5: [−1 −2 0 2 1] ⊗ [1 4 6 4 1] / 128; smoothest",
    "spectral": "FFT derivative, exact for band-limited periodic heights (wrap only; NumPy)",
}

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
