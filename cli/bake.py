"""``normaltools bake``: bake a detailed mesh's normals into a normal map of a simpler one.

For every texel of LOW's uv islands a ray runs from --front above LOW's surface inward to --rear
below it (or from the --cage mesh inward); the first hit on HIGH gives the normal, expressed in
LOW's per-pixel tangent frame (MikkTSpace by default: render the map with the same basis) or left
in object space. Texels whose rays miss HIGH hold the flat normal and are counted; --padding
texels around the islands copy their nearest covered texel. --maps bakes more of the texture set
from the same rays (ao, bent, cavity, curvature, thickness, position, world-normal, height, id;
docs/bake.md), each into NAME_<map>.EXT beside OUT; --height-out writes the signed hit distance
(float: .exr or .tif). Meshes: glTF (.glb, .gltf), OBJ, PLY.

Meshes without normals: a glTF primitive without NORMAL gets flat normals (every triangle its
own face normal, as glTF 2.0 requires); OBJ and PLY get smooth ones, area-weighted with the
vertices at one position welded (so uv seams do not crack). A LOW without uv is unwrapped (xatlas,
--padding texels around each chart), as is any LOW with --unwrap; with --decimate N|auto there is
no LOW file (give HIGH OUT, or - for LOW): LOW is HIGH simplified to N triangles (or the count the
view needs), then unwrapped. The summary counts texels where triangles overlap in uv (the lowest
triangle index wins there). --gltf writes LOW with its tangents and the maps as a glTF material.
"""

from __future__ import annotations

import argparse

from normaltools.choices import BAKE_MAPS, BAKE_SPACES, BAKE_TANGENTS, BITS, DECIMATE_VIEW, Y_CONVENTIONS

from .options import add_common_options, output_bits, positive_int

#: Maps written as float .exr whatever OUT is: their values are lengths or signed, or (position)
#: need more than 16 bits of a box.
FLOAT_MAPS = ("height", "curvature", "position")


def map_list(text: str) -> tuple[str, ...]:
    """argparse type: a comma-separated list of ``BAKE_MAPS`` names."""
    names = tuple(name.strip() for name in text.split(",") if name.strip())
    unknown = [name for name in names if name not in BAKE_MAPS]
    if unknown or not names:
        raise argparse.ArgumentTypeError(
            f"unknown map {', '.join(unknown) or '(none)'}; choose from {', '.join(BAKE_MAPS)}"
        )
    return tuple(dict.fromkeys(names))


def add_options(parser):
    """The options ``bake`` and ``bake-torus`` share."""
    parser.add_argument(
        "--size", type=positive_int, default=1024, metavar="N", help="map width and height (default 1024)"
    )
    parser.add_argument(
        "--tangents",
        choices=tuple(BAKE_TANGENTS),
        default="mikktspace",
        help="tangent basis of the map (default mikktspace; render with the same)",
    )
    parser.add_argument(
        "--space", choices=tuple(BAKE_SPACES), default="tangent", help="tangent-space (default) or object-space normals"
    )
    parser.add_argument(
        "--supersample", type=positive_int, default=1, metavar="N", help="N×N rays per texel, averaged (default 1)"
    )
    parser.add_argument(
        "--padding",
        type=int,
        default=4,
        metavar="P",
        help="texels of dilation around the uv islands (default 4; 0 for none)",
    )
    parser.add_argument(
        "--y",
        choices=tuple(Y_CONVENTIONS),
        default="opengl",
        help="green convention of a tangent-space map (default opengl)",
    )
    parser.add_argument(
        "--bits",
        choices=tuple(BITS),
        default=None,
        help="storage of OUT (default 8 for PNG/JPEG, else what the format holds)",
    )
    parser.add_argument(
        "--height-out",
        metavar="H",
        default=None,
        help="also write the signed hit distance as a float image (.exr or .tif): --maps height, at H",
    )
    maps = parser.add_argument_group(
        "the texture set",
        "OUT is the normal map; each further map goes to NAME_<map>.EXT beside it,\n"
        f"the float maps ({', '.join(FLOAT_MAPS)}) as .exr, the others in OUT's format and --bits",
    )
    maps.add_argument(
        "--maps",
        type=map_list,
        default=None,
        metavar="LIST",
        help=f"comma-separated maps to bake from one ray cast: {', '.join(BAKE_MAPS)} (default normal)",
    )
    maps.add_argument(
        "--ao-rays",
        type=positive_int,
        default=64,
        metavar="N",
        help="rays per texel of ao, bent, thickness (default 64)",
    )
    maps.add_argument(
        "--ao-distance",
        type=float,
        default=None,
        metavar="D",
        help="how far those rays look (default: a tenth of HIGH's bounding-box diagonal)",
    )
    maps.add_argument(
        "--ao-seed", type=int, default=0, metavar="S", help="seed of their directions (default 0: reproducible)"
    )
    maps.add_argument(
        "--cavity-scale",
        type=float,
        default=None,
        metavar="L",
        help="the crease radius at which cavity saturates (default 1%% of HIGH's bounding-box diagonal)",
    )
    add_common_options(parser, overwrite_help="replace existing outputs (without it an existing file is an error)")


def add_parser(subparsers):
    parser = subparsers.add_parser(
        "bake",
        help="bake a high mesh's normals into a low mesh's normal map",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  normaltools bake low.glb high.glb normal.png --size 2048 --front 0.02 --rear 0.02\n"
        "  normaltools bake low.obj high.ply normal.exr --cage cage.obj --space object --bits float\n"
        "  normaltools bake low.glb high.glb normal.png --supersample 2 --height-out height.exr\n"
        "  normaltools bake low.glb high.glb normal.png --maps normal,ao,bent,id --ao-rays 128\n"
        "  normaltools bake low.obj high.obj normal.png --gltf low_baked.glb\n"
        "  normaltools bake high.glb normal.png --decimate auto --view-distance 5 --gltf low.glb",
    )
    parser.add_argument(
        "low",
        metavar="LOW",
        nargs="?",
        help="the mesh the map is for (unwrapped when it has no uv); without normals: flat for glTF "
        "(the spec's rule), smooth with the vertices at one position welded for OBJ and PLY. "
        "Left out (or -) with --decimate",
    )
    parser.add_argument("high", metavar="HIGH", help="the detailed mesh (its normals, if missing, by the same rule)")
    parser.add_argument("output", metavar="OUT", help="the normal map")
    distance = parser.add_argument_group("ray distances (default: 2% of LOW's bounding-box diagonal each)")
    distance.add_argument("--front", type=float, default=None, metavar="D", help="rays start D above LOW")
    distance.add_argument("--rear", type=float, default=None, metavar="D", help="rays end D below LOW")
    distance.add_argument(
        "--cage",
        metavar="CAGE",
        default=None,
        help="rays start on this mesh (LOW's vertices pushed out; not with --front)",
    )
    add_mesh_options(parser)
    add_options(parser)
    parser.set_defaults(run=run)
    return parser


def add_mesh_options(parser):
    """``bake``'s mesh preparation (--unwrap, --decimate and the view it is for) and --gltf."""
    from .options import field_of_view

    fov, pixel_error, view_size = DECIMATE_VIEW["fov"], DECIMATE_VIEW["pixel_error"], int(DECIMATE_VIEW["size"])

    group = parser.add_argument_group("mesh preparation")
    group.add_argument(
        "--unwrap",
        action="store_true",
        help="give LOW new uv (xatlas, --padding texels around each chart) even if it has uv; "
        "automatic when it has none",
    )
    group.add_argument(
        "--decimate",
        metavar="N|auto",
        default=None,
        help="no LOW file: make LOW from HIGH with N triangles (quadric collapses, fast-simplification), "
        "or 'auto': the fewest whose error stays under --pixel-error at --view-distance; then unwrap it",
    )
    group.add_argument(
        "--view-distance",
        type=float,
        default=None,
        metavar="D",
        help="--decimate auto: camera distance (default HIGH's bounding-box diagonal)",
    )
    group.add_argument(
        "--fov",
        type=field_of_view,
        default=fov,
        metavar="DEG",
        help=f"--decimate auto: vertical field of view (default {fov:g}°)",
    )
    group.add_argument(
        "--pixel-error",
        type=float,
        default=pixel_error,
        metavar="PX",
        help=f"--decimate auto: geometric error allowed on a {view_size}-pixel-high image (default {pixel_error:g})",
    )
    group.add_argument(
        "--gltf",
        metavar="OUT.glb",
        default=None,
        help="also write LOW (as baked: tangents, uv) with the maps as a glTF 2.0 material "
        "(normalTexture, occlusionTexture; other maps listed in its extras), beside OUT",
    )


def check_mesh_options(args, inputs):
    """The usage errors of the mesh preparation and of --gltf, before any work."""
    from pathlib import Path

    from normaltools.errors import UsageError
    from normaltools.io import check_output_path, same_file

    no_low = args.low in (None, "-")
    if args.decimate is None and no_low:
        raise UsageError("give LOW HIGH OUT (or --decimate N|auto to make LOW from HIGH: HIGH OUT)")
    if args.decimate is not None:
        if not no_low:
            raise UsageError(f"--decimate makes LOW from HIGH: give HIGH OUT (or - for LOW), not LOW {args.low}")
        if args.cage is not None:
            raise UsageError("--cage needs LOW's vertices; it cannot go with --decimate")
        if args.decimate != "auto":
            try:
                count = int(args.decimate)
            except ValueError:
                count = 0
            if count <= 0:
                raise UsageError(f"--decimate takes a triangle count > 0 or 'auto', not {args.decimate!r}")
    elif args.view_distance is not None:
        raise UsageError("--view-distance applies to --decimate auto")
    for name in ("view_distance", "pixel_error"):
        value = getattr(args, name)
        if value is not None and not (value > 0 and value < float("inf")):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number, not {value}")
    if args.gltf is not None:
        if Path(args.gltf).suffix.lower() not in (".glb", ".gltf"):
            raise UsageError(f"{args.gltf}: --gltf writes glTF; use .glb or .gltf")
        if args.space == "object":
            raise UsageError(
                "--gltf needs a tangent-space map: glTF's normalTexture is tangent space (not --space object)"
            )
        if args.y == "directx":
            raise UsageError("--gltf needs --y opengl: glTF's normalTexture is green-up (OpenGL)")
        if Path(args.gltf).resolve().parent != Path(args.output).resolve().parent:
            raise UsageError(f"{args.gltf}: --gltf goes in OUT's folder, so that the map files it lists are beside it")
        if same_file(args.gltf, args.output) or Path(args.gltf).resolve() == Path(args.output).resolve():
            raise UsageError(f"{args.gltf}: --gltf is the same file as OUT")
        check_output_path(args.gltf, inputs=inputs + [args.output], overwrite=args.overwrite)


def prepare_meshes(args, report):
    """Read LOW, HIGH and the cage; give meshes without normals their format's normals; make LOW
    from HIGH (--decimate); unwrap LOW (--unwrap, or no uv); check each for the bake. Returns
    (low, high, cage); what was done goes to ``report``."""
    from normaltools.bake import check_bake_mesh, uv_overlaps
    from normaltools.frames import with_missing_normals
    from normaltools.io import read_mesh

    from .options import naming

    compute = {"backend": args.backend}
    meshes = {}
    for role, path in (("low", args.low), ("high", args.high), ("cage", args.cage)):
        if path is not None and path != "-":
            contents = read_mesh(path)
            with naming(path):
                meshes[role] = with_missing_normals(contents.mesh, contents.missing_normals, **compute)
    high = meshes["high"]
    if "low" in meshes and meshes["low"].uv is not None and not args.unwrap:
        with naming(args.low):  # LOW first, as it is named first
            check_bake_mesh(meshes["low"], "low")
    with naming(args.high):
        check_bake_mesh(high, "high")
    if args.decimate is not None:
        from normaltools.decimate import auto_triangle_count, decimate

        with naming(args.high):
            if args.decimate == "auto":
                count = auto_triangle_count(
                    high, view_distance=args.view_distance, fov=args.fov, pixel_error=args.pixel_error
                )
            else:
                count = int(args.decimate)
            low = decimate(high, count)
        report.append(f"LOW: HIGH decimated to {low.triangle_count:,} triangles")
        low_name = f"{args.high} (decimated)"
    else:
        low, low_name = meshes["low"], args.low
    if args.unwrap or low.uv is None:
        from normaltools.unwrap import unwrap

        if low.uv is None and not args.quiet and args.decimate is None:
            print(f"{args.low} has no uv: unwrapping it (xatlas, {args.padding} texels of padding)")
        with naming(low_name):
            low = unwrap(low, size=args.size, padding=args.padding)
        report.append(f"LOW unwrapped (xatlas): {low.vertex_count:,} vertices")
        low = with_missing_normals(low, "smooth", **compute)
        with naming(low_name):
            check_bake_mesh(low, "low")
    cage = meshes.get("cage")
    if cage is not None:
        with naming(args.cage):
            check_bake_mesh(cage, "cage")
    overlaps = uv_overlaps(low.uv, low.indices, args.size)
    report.append(
        f"{overlaps:,} texels where LOW's triangles overlap in uv (the lowest index wins)"
        if overlaps
        else "no uv overlaps"
    )
    return low, high, cage


def write_texture_set(args, low, result, *, transaction, inputs, written, files=None, extras=None):
    """--gltf: LOW as baked (its tangents) with the normal map (``result.normal``, or a
    ``BakeResult``'s ``normals``) and ``result.ao`` when the bake has one embedded, ``files`` (map
    name → path; OUT is always listed as "normal") relative to the glTF and ``extras`` in the
    material, staged in ``transaction``. Nothing without --gltf."""
    import os
    from pathlib import Path

    import numpy as np

    from normaltools.bake import mesh_with_tangents
    from normaltools.codec import encode_normals
    from normaltools.io.gltf import write_baked_gltf

    if getattr(args, "gltf", None) is None:  # bake-torus shares bake_and_write and has no --gltf
        return
    framed = getattr(result, "mesh", None)  # bake_maps' BakedMaps keeps the mesh its maps are in
    if framed is None:
        framed, _ = mesh_with_tangents(low, args.tangents, backend=args.backend)
    bits = 16 if args.bits in ("16", "half", "float") else 8  # PNG in the glTF: 8 or 16 bits
    normals = getattr(result, "normal", None)
    normals = result.normals if normals is None else normals
    normal = encode_normals(normals, encoding="rgb", bits=bits, backend=args.backend)
    textures = {"normal": normal}
    if getattr(result, "ao", None) is not None:
        textures["ao"] = np.clip(np.nan_to_num(np.asarray(result.ao, np.float32), nan=1.0), 0, 1)
    folder = Path(args.gltf).resolve().parent
    listed = {name: os.path.relpath(Path(path).resolve(), folder) for name, path in (files or {}).items()}
    listed.setdefault("normal", os.path.relpath(Path(args.output).resolve(), folder))
    write_baked_gltf(
        args.gltf,
        framed,
        textures=textures,
        files=listed,
        extras=dict(extras or {}),
        inputs=tuple(inputs) + (args.output,),
        overwrite=args.overwrite,
        transaction=transaction,
    )
    written.append(f"{args.gltf} (glTF: LOW with the maps)")


def check_outputs(args, inputs):
    """Every output checked before any work: formats, bits, existing files, inputs untouched."""
    from pathlib import Path

    import numpy as np

    from normaltools.errors import UsageError
    from normaltools.io import WRITABLE_DTYPES, check_output_path, same_file

    if args.padding < 0:
        raise UsageError(f"--padding must be 0 or more, not {args.padding}")
    if args.space == "object" and args.y != "opengl":
        raise UsageError("--y applies to tangent-space maps; an object-space map has no green convention")
    allowed = WRITABLE_DTYPES.get(Path(args.output).suffix.lower(), ())
    wanted = {"8": np.uint8, "16": np.uint16, "half": np.float16, "float": np.float32}[args.bits or "8"]
    if args.bits is not None and allowed and np.dtype(wanted).name not in allowed:
        raise UsageError(f"{args.output}: this format cannot store --bits {args.bits}; it holds {', '.join(allowed)}")
    bits = output_bits(args.output, wanted, inputs=inputs, overwrite=args.overwrite)
    if args.ao_distance is not None and not (np.isfinite(args.ao_distance) and args.ao_distance > 0):
        raise UsageError(f"--ao-distance must be a positive length, not {args.ao_distance}")
    if args.ao_seed < 0:
        raise UsageError(f"--ao-seed must be 0 or more, not {args.ao_seed}")
    if args.cavity_scale is not None and not (np.isfinite(args.cavity_scale) and args.cavity_scale > 0):
        raise UsageError(f"--cavity-scale must be a positive length, not {args.cavity_scale}")
    taken = [Path(args.output).resolve()] + ([Path(args.height_out).resolve()] if args.height_out else [])
    for name, path in map_outputs(args).items():
        if name == "height" and args.height_out is not None:
            continue  # checked below as --height-out
        if Path(path).resolve() in taken:
            raise UsageError(f"{path}: the {name} map would overwrite another output; rename OUT")
        taken.append(Path(path).resolve())
        dtype = "float32" if name in FLOAT_MAPS else _MAP_DTYPES[bits]
        output_bits(path, dtype, inputs=inputs + [args.output], overwrite=args.overwrite)
    if args.height_out is not None:
        height_allowed = WRITABLE_DTYPES.get(Path(args.height_out).suffix.lower(), ())
        if "float32" not in height_allowed:
            raise UsageError(f"{args.height_out}: --height-out is written as float; use .exr or .tif")
        if same_file(args.height_out, args.output) or Path(args.height_out).resolve() == Path(args.output).resolve():
            raise UsageError(f"{args.height_out}: --height-out is the same file as OUT")
        check_output_path(args.height_out, inputs=inputs + [args.output], overwrite=args.overwrite, dtype="float32")
    return bits


#: --bits → the dtype of the maps that follow OUT's format.
_MAP_DTYPES = {8: "uint8", 16: "uint16", "half": "float16", "float": "float32"}


def asked_maps(args) -> tuple[str, ...]:
    """The maps to bake: --maps (normal always: OUT), height where --height-out asks for it."""
    maps = ("normal",) + tuple(name for name in (args.maps or ()) if name != "normal")
    if args.height_out is not None and "height" not in maps:
        maps += ("height",)
    return maps


def map_outputs(args) -> dict:
    """Map name → its file, for every map but the normal map: ``NAME_<map>.EXT`` beside OUT (the
    float maps .exr), --height-out for height when given."""
    from pathlib import Path

    out = Path(args.output)
    paths = {}
    for name in asked_maps(args)[1:]:
        if name == "height" and args.height_out is not None:
            paths[name] = Path(args.height_out)
            continue
        suffix = ".exr" if name in FLOAT_MAPS else out.suffix
        paths[name] = out.with_name(f"{out.stem}_{name}{suffix}")
    return paths


def progress_bar(args, total_texels):
    """A tqdm progress callback on a terminal for bakes of a million rays or more, else None."""
    import sys

    if args.quiet or not sys.stderr.isatty() or total_texels < (1 << 20):
        return None, None
    from tqdm import tqdm

    bar = tqdm(total=total_texels, unit="ray", unit_scale=True, file=sys.stderr, leave=False)

    def update(done, total):
        bar.total = total
        bar.update(done - bar.n)

    return update, bar


def bake_and_write(args, low, high, *, cage=None, front=None, rear=None, inputs, bits, report, also=None):
    """Bake the asked maps (``asked_maps``), encode them and write OUT and every map file in one
    publication transaction. ``also(result, transaction, written)``, when given, stages further
    outputs made from the ``BakedMaps`` in the same transaction (the --gltf file)."""
    import time

    import numpy as np

    from normaltools.codec import encode_normals
    from normaltools.io import publication, write_image
    from normaltools.texture_set import OCCLUSION_MAPS, bake_maps

    maps = asked_maps(args)
    paths = map_outputs(args)
    passes = int(bool(set(maps) & {"ao", "bent"})) + int("thickness" in maps)
    update, bar = progress_bar(args, (args.size * args.supersample) ** 2 * (1 + passes))
    start = time.perf_counter()
    try:
        result = bake_maps(
            low,
            high,
            args.size,
            maps=maps,
            ao_rays=args.ao_rays,
            ao_distance=args.ao_distance,
            ao_seed=args.ao_seed,
            cavity_scale=args.cavity_scale,
            tangents=args.tangents,
            front=front,
            rear=rear,
            cage=cage,
            space=args.space,
            supersample=args.supersample,
            padding=args.padding,
            progress=update,
            backend=args.backend,
        )
    finally:
        if bar is not None:
            bar.close()
    elapsed = time.perf_counter() - start
    flip = args.space == "tangent" and args.y == "directx"

    def unit_vectors(normals):  # the normal map's encoding: rgb, --bits, --y
        normals = normals * np.array([1, -1, 1], np.float32) if flip else normals
        return encode_normals(normals, encoding="rgb", bits=bits, backend=args.backend)

    def encoded(name):
        values = result.get(name)
        if name in FLOAT_MAPS:
            return values.astype(np.float32)
        if name == "bent":
            return unit_vectors(values)
        if name == "world-normal":
            return encode_normals(values, encoding="rgb", bits=bits, backend=args.backend)
        return unit_interval(values, bits)

    pixels = unit_vectors(result.normal)
    written = [str(args.output)]
    with publication() as transaction:
        write_image(args.output, pixels, inputs=inputs, overwrite=args.overwrite, transaction=transaction)
        for name, path in paths.items():
            write_image(
                path,
                encoded(name),
                inputs=inputs + [args.output],
                attributes=None if name == "height" and args.maps is None else map_attributes(name, result),
                overwrite=args.overwrite,
                transaction=transaction,
            )
            written.append(f"{path} (hit distance)" if name == "height" and args.maps is None else str(path))
        if also is not None:
            also(result, transaction, written)
    if not args.quiet:
        covered = int(result.covered.sum())
        report.append(
            f"{args.size}×{args.size} {args.space}-space ({args.tangents}), "
            f"{covered:,} covered texels, {result.missed_count:,} missed"
        )
        print("; ".join(report))
        if args.maps is not None:  # one line per map: what it covers and what it took
            rays = result.seconds.get("rays", 0.0)
            print(f"  shared: {rays:.2f} s (tangents, raster, BVH, the bake rays); {elapsed:.2f} s in all")
            for name in maps:
                extra = ""
                if name in OCCLUSION_MAPS:
                    extra = f", {result.ao_rays} rays to {result.ao_distance:.4g} (seed {result.ao_seed})"
                    extra += " cast with ao's" if name == "bent" and "ao" in maps else ""
                print(
                    f"  {name}: {covered:,} covered, {result.missed_count:,} missed{extra}, "
                    f"{result.seconds.get(name, 0.0):.2f} s"
                )
        print("wrote " + ", ".join(written))
    return 0


def map_extras(result) -> dict:
    """What a reader of the maps needs, as JSON for the glTF material's extras: position's box,
    the AO rays' distance, count and seed, cavity's scale, id's group names (where baked)."""
    extras = {}
    if result.position is not None and result.position_box is not None:
        lower, upper = result.position_box
        extras["position_box"] = {"min": lower.tolist(), "max": upper.tolist()}
    if result.ao_distance is not None:
        extras["ao"] = {"distance": result.ao_distance, "rays": result.ao_rays, "seed": result.ao_seed}
    if result.cavity_scale is not None:
        extras["cavity_scale"] = result.cavity_scale
    if result.id is not None and result.group_names:
        extras["id_groups"] = list(result.group_names)
    return extras


def unit_interval(values, bits):
    """Values in [0, 1] (a scalar map, or id's colours) stored as ``bits``: unorm integers
    (round to nearest) or floats as they are."""
    import numpy as np

    values = np.clip(np.asarray(values, np.float32), 0.0, 1.0)
    if bits in ("half", "float"):
        return values.astype(np.float16 if bits == "half" else np.float32)
    top = 255 if bits == 8 else 65535
    return np.rint(values * top).astype(np.uint8 if bits == 8 else np.uint16)


def map_attributes(name, result) -> dict:
    """The file metadata of a map: what it is and what it needs to be read (position's box, the
    AO distance, rays and seed, cavity's scale, id's group names)."""
    attributes = {"normaltools:map": name, "normaltools:meaning": BAKE_MAPS[name]}
    if name == "position":
        lower, upper = result.position_box
        attributes["normaltools:box_min"] = " ".join(f"{value!r}" for value in lower.tolist())
        attributes["normaltools:box_max"] = " ".join(f"{value!r}" for value in upper.tolist())
    if name in ("ao", "bent", "thickness"):
        attributes["normaltools:ao_distance"] = repr(result.ao_distance)
        attributes["normaltools:ao_rays"] = str(result.ao_rays)
        attributes["normaltools:ao_seed"] = str(result.ao_seed)
    if name == "cavity":
        attributes["normaltools:cavity_scale"] = repr(result.cavity_scale)
    if name == "curvature":
        attributes["normaltools:units"] = "1/length, positive where convex (a sphere of radius R: +1/R)"
    if name == "id" and result.group_names:
        attributes["normaltools:groups"] = "; ".join(f"{g}={n}" for g, n in enumerate(result.group_names))
    return attributes


def run(args) -> int:
    from normaltools.errors import UsageError

    if args.cage is not None and args.front is not None:
        raise UsageError("give --cage or --front, not both (--rear applies to both)")
    inputs = [path for path in (args.low, args.high, args.cage) if path not in (None, "-")]
    check_mesh_options(args, inputs)
    bits = check_outputs(args, inputs)
    report = []
    low, high, cage = prepare_meshes(args, report)
    report.insert(0, f"low {low.triangle_count:,} triangles, high {high.triangle_count:,} triangles")

    def also(result, transaction, written):  # --gltf: staged with the maps, which it lists
        files = {name: str(path) for name, path in map_outputs(args).items()}
        write_texture_set(
            args,
            low,
            result,
            transaction=transaction,
            inputs=inputs,
            written=written,
            files=files,
            extras=map_extras(result),
        )

    return bake_and_write(
        args,
        low,
        high,
        cage=cage,
        front=args.front,
        rear=args.rear,
        inputs=inputs,
        bits=bits,
        report=report,
        also=also if args.gltf is not None else None,
    )
