"""Fuse texture images and map the fused regions onto a mesh (SPEC stages 1-6).

Writes into the output folder: fused.png, atlas.png, textured.obj (+ .mtl and
.png), textured.glb and mapping.json (the mapping report).

Examples:
  texfuse map --primitive torus a.png b.png -o out/
  texfuse map --mesh model.obj a.png b.png c.png -o out/ --charts triangles --tol 3
  texfuse map --primitive sphere --size subdivisions=4 a.png b.png -o out/ --mapping uv --projection spherical
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import TexfuseError
from .fuse import add_fusion_arguments, fusion_kwargs

PRIMITIVES = ("sphere", "torus", "cube", "plane", "cylinder")


def add_mapping_arguments(parser) -> None:
    """The options of stages 5-6 (shared by ``map`` and ``run``)."""
    g = parser.add_argument_group("mapping")
    g.add_argument("--mapping", default="segments", choices=("segments", "uv"),
                   help="segments onto compatible charts (default, the paper's method) or plain UVs")
    g.add_argument("--charts", default="planar", choices=("planar", "triangles"),
                   help="charts grown over near-planar faces (default) or one per triangle")
    g.add_argument("--chart-angle", type=float, default=30.0, metavar="DEG",
                   help="planar charts: largest angle to the seed face's normal (default 30)")
    g.add_argument("--texel-scale", default="auto", metavar="auto|cover|S",
                   help="world units per texel side (default auto: typical charts fit typical segments)")
    g.add_argument("--tol", type=float, default=2.0, help="area-ratio tolerance of a segment-chart pair (default 2)")
    g.add_argument("--projection", default="auto", choices=("auto", "mesh", "spherical", "cylindrical", "box"),
                   help="--mapping uv: the mesh's own UVs (auto: when present, else box) or a projection")
    g.add_argument("--padding", type=int, default=4, metavar="TEXELS", help="atlas padding around tiles (default 4)")
    g.add_argument("--outside-color", type=int, nargs=3, default=None, metavar=("R", "G", "B"),
                   help="colour of tile texels outside their segment (default: the fused texture around it)")


def mapping_kwargs(args) -> dict:
    """The ``texfuse.map_texture`` keyword arguments from parsed options."""
    scale = args.texel_scale
    if scale not in ("auto", "cover"):
        try:
            scale = float(scale)
        except ValueError:
            raise TexfuseError(f"--texel-scale must be auto, cover or a positive number, got {scale!r}") from None
    return dict(mapping=args.mapping, charts=args.charts, chart_angle=args.chart_angle, texel_scale=scale,
                tol=args.tol, projection=args.projection, padding=args.padding,
                outside_color=None if args.outside_color is None else tuple(args.outside_color))


def parse_primitive_size(items) -> dict:
    """``["radius=2", "subdivisions=4"]`` -> ``{"radius": 2.0, "subdivisions": 4}``."""
    size = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or not key or number is None:
            raise TexfuseError(f"--size '{item}' must be NAME=NUMBER, for example radius=2")
        size[key] = int(number) if number.is_integer() and key in (
            "subdivisions", "major_sections", "minor_sections", "segments", "sections") else number
    return size


def add_mesh_arguments(parser) -> None:
    """--mesh or --primitive (with --size), shared by ``map`` and ``run``."""
    g = parser.add_mutually_exclusive_group(required=True)
    g.add_argument("--mesh", type=Path, help="the object: OBJ, PLY, STL, OFF or GLB")
    g.add_argument("--primitive", choices=PRIMITIVES, help="a built-in object instead of --mesh")
    parser.add_argument("--size", action="append", metavar="NAME=NUMBER",
                        help="a size of the primitive, e.g. radius=2 (repeatable)")


def load_object(args):
    """The Mesh of --mesh or --primitive."""
    from ..mesh import load_mesh, primitive

    if args.mesh is not None:
        if args.size:
            raise TexfuseError("--size goes with --primitive, not --mesh")
        return load_mesh(args.mesh)
    return primitive(args.primitive, **parse_primitive_size(args.size))


def add_arguments(parser) -> None:
    add_mesh_arguments(parser)
    parser.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                        help="texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size")
    parser.add_argument("-o", "--output", type=Path, required=True, metavar="DIR",
                        help="output folder (made when missing)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    add_mapping_arguments(parser)
    add_fusion_arguments(parser)


def run(args) -> int:
    from .. import fuse, load_images, map_texture
    from .._io import save_image, save_text
    from ..export import export_glb, export_obj
    from ..fusion import check_fuse_params
    from ..mapping import check_parameters
    from ._progress import CliProgress

    out = args.output
    if out.exists() and not out.is_dir():
        raise TexfuseError(f"output folder '{out}' is a file")
    if not out.parent.is_dir() and not out.exists():
        raise TexfuseError(f"output folder '{out}': its parent '{out.parent}' does not exist")
    kwargs = mapping_kwargs(args)
    check_parameters(**kwargs)
    check_fuse_params(fusion_kwargs(args))  # both before any loading
    progress = CliProgress(quiet=args.quiet or args.json)
    with progress.stage("load"):
        mesh = load_object(args)
        images = load_images(args.images, resize=args.resize, allow_single=args.allow_single)
    result = fuse(images, progress=progress, **fusion_kwargs(args))
    textured, report = map_texture(mesh, result, progress=progress, **kwargs)
    out.mkdir(exist_ok=True)
    with progress.stage("write"):
        files = {
            "fused": save_image(out / "fused.png", result.fused),
            "atlas": save_image(out / "atlas.png", textured.texture),
            "obj": export_obj(textured, out / "textured.obj"),
            "glb": export_glb(textured, out / "textured.glb"),
        }
        files["report"] = out / "mapping.json"
        summary = {
            "mesh": str(args.mesh) if args.mesh is not None else f"primitive:{args.primitive}",
            "inputs": [str(p) for p in args.images],
            "faces": int(len(textured.faces)),
            "regions": result.count,
            "files": {k: str(v) for k, v in files.items()},
            "fusion_timings": {k: round(v, 4) for k, v in result.timings.items()},
            "mapping": report.to_dict(),
        }
        save_text(files["report"], json.dumps(summary, indent=1) + "\n", "mapping report")
    if args.json:
        brief = {k: v for k, v in summary.items() if k != "mapping"}
        brief.update({k: summary["mapping"][k] for k in ("segments", "charts", "matched_count", "assignment",
                                                         "atlas_size", "skipped_faces_total", "texel_scale")})
        json.dump(brief, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif not args.quiet:
        d = summary["mapping"]
        what = (f"{d['matched_count']} of {d['segments']} segments on {d['charts']} charts"
                if d["mapping"] == "segments" else f"whole texture, {d['projection']} UVs")
        progress.console.print(f"texfuse: {what}; {summary['faces']} faces; wrote {out}/")
    return 0
