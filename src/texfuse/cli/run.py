"""The whole job: fuse images, map them onto a mesh, render under lights, write a report folder.

Examples:
  texfuse run a.png b.png c.png --primitive torus -o out/
  texfuse run a.png b.png --mesh model.obj -o out/ --light dir:1,-1,-1 --light point:0,2,3
  texfuse run --config run.toml --overwrite

OUT/ gets intermediate.png, segmentation.png, decision.png, fused.png,
regions.csv, atlas.png, model.obj (+ .mtl, .png), model.glb, mapping.json,
unlit.png, render_light1.png ... render_all.png, panel.png, report.json and
report.html. Every option can also be set in a TOML file (--config): keys are
option names (min_region = 50), at the top level or in the section of their
group ([fusion], [mapping], [render], [mesh]); the command line overrides it.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import TexfuseError
from ..pipeline import DEFAULT_LIGHTS
from .fuse import add_fusion_arguments, fusion_kwargs
from .map import PRIMITIVES, add_mapping_arguments, mapping_kwargs, parse_primitive_size
from .render import add_shading_arguments


def add_render_arguments(parser) -> None:
    """The options of stage 7 for ``run`` (in the [render] section of a config file)."""
    g = parser.add_argument_group("render")
    g.add_argument("--light", action="append", default=None, metavar="SPEC",
                   help="a light, repeatable: dir:X,Y,Z or point:X,Y,Z, optional :color=R,G,B :intensity=I "
                        f"(default {' and '.join(DEFAULT_LIGHTS)})")
    g.add_argument("--size", default="768x768", metavar="WxH", help="render size (default 768x768)")
    g.add_argument("--background", type=int, nargs=3, default=[0, 0, 0], metavar=("R", "G", "B"),
                   help="background colour 0..255 (default 0 0 0)")
    add_shading_arguments(g)


def render_kwargs(args) -> dict:
    return dict(size=args.size, shading=args.shading, sampling=args.sampling, wrap=args.wrap,
                ambient=args.ambient, specular=args.specular, shininess=args.shininess,
                background=tuple(args.background), cull_backfaces=args.cull, ssaa=args.ssaa)


def add_output_arguments(parser) -> None:
    parser.add_argument("-o", "--output", type=Path, default=None, metavar="DIR", help="output folder (required)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output folder")
    parser.add_argument("--json", action="store_true", help="print report.json's summary on stdout")


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="*", type=Path, metavar="IMAGE",
                        help="texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size")
    add_output_arguments(parser)
    parser.add_argument("--config", type=Path, metavar="TOML", help="read options from this TOML file")
    g = parser.add_argument_group("mesh")
    g.add_argument("--mesh", type=Path, help="the object: OBJ, PLY, STL, OFF or GLB")
    g.add_argument("--primitive", choices=PRIMITIVES, help="a built-in object instead of --mesh")
    g.add_argument("--primitive-size", action="append", metavar="NAME=NUMBER",
                   help="a size of the primitive, e.g. radius=2 (repeatable)")
    add_fusion_arguments(parser)
    add_mapping_arguments(parser)
    add_render_arguments(parser)


def finish(result, args, progress) -> int:
    """Print the summary of a run (``--json`` or one line)."""
    r = result.report
    if args.json:
        summary = {k: r[k] for k in ("inputs", "mesh", "fusion", "timings", "metrics")}
        summary["mapping"] = {k: r["mapping"][k] for k in ("matched_count", "segments", "charts", "skipped_faces_total")}
        summary["output"] = str(result.output)
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif not args.quiet:
        progress.console.print(
            f"texfuse: {r['fusion']['regions']} regions, {r['mapping']['matched_count']} mapped onto "
            f"{r['mapping']['charts']} charts; {r['timings']['total']:.1f} s; wrote {result.output}/ "
            f"(open {result.output / 'report.html'})")
    return 0


def run(args) -> int:
    from .. import load_images, load_mesh, primitive
    from ..pipeline import check_output_folder
    from ..pipeline import run as run_pipeline
    from ._progress import CliProgress

    if args.output is None:
        raise TexfuseError("no output folder: give -o/--output DIR (or output = \"DIR\" in the config)")
    if not args.images:
        raise TexfuseError("no images given: fusion needs at least two (as arguments or images = [...] in the config)")
    if (args.mesh is None) == (args.primitive is None):
        raise TexfuseError("give exactly one of --mesh FILE or --primitive NAME")
    if args.mesh is not None and args.primitive_size:
        raise TexfuseError("--primitive-size goes with --primitive, not --mesh")
    check_output_folder(args.output, args.overwrite)  # before loading anything (run_pipeline checks again)
    progress = CliProgress(quiet=args.quiet or args.json)
    with progress.stage("load"):
        mesh = load_mesh(args.mesh) if args.mesh is not None else primitive(
            args.primitive, **parse_primitive_size(args.primitive_size))
        images = load_images(args.images, resize=args.resize, allow_single=args.allow_single)
    result = run_pipeline(images, mesh, args.output, fusion=fusion_kwargs(args), mapping=mapping_kwargs(args),
                          render=render_kwargs(args), lights=args.light or list(DEFAULT_LIGHTS),
                          overwrite=args.overwrite, input_names=[str(p) for p in args.images],
                          mesh_name=str(args.mesh or args.primitive), progress=progress)
    return finish(result, args, progress)

