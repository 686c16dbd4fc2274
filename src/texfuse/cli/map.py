"""Fuse texture images and map the fused regions onto a mesh (SPEC stages 1-6), without rendering.

Writes the folder of ``texfuse run`` without the renders: the fusion
intermediates, fused.png, atlas.png, model.obj (+ .mtl and .png), model.glb,
mapping.json, panel.png, report.json and report.html.

Examples:
  texfuse map --primitive torus a.png b.png -o out/
  texfuse map --mesh model.obj a.png b.png c.png -o out/ --charts triangles --tol 3
  texfuse map --primitive sphere --primitive-size subdivisions=4 a.png b.png -o out/ --mapping uv --projection spherical
"""

from __future__ import annotations

import logging

from ..params import FusionParams, MappingParams, MeshParams, RenderParams
from ._params import add_stage_options, given_options
from .run import OPTIONS, add_output_arguments, finish

log = logging.getLogger("texfuse")

#: the render options that shape the exported model (its normals)
EXPORT_OPTIONS = ("shading", "crease_angle")


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="+", metavar="IMAGE",
                        help="texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size")
    add_output_arguments(parser)
    group = add_stage_options(parser, "mesh", MeshParams)
    group.add_argument("--size", action="append", dest="old_size", metavar="NAME=NUMBER",
                       help="deprecated: the old name of --primitive-size (removed in the next release)")
    add_stage_options(parser, "fusion", FusionParams)
    add_stage_options(parser, "mapping", MappingParams)
    add_stage_options(parser, "model normals", RenderParams, only=EXPORT_OPTIONS)


def run(args) -> int:
    from ..config import job_from_options
    from ..pipeline import run_job
    from ._progress import CliProgress

    if args.old_size:
        log.warning("map: --size is deprecated; use --primitive-size")
        args.primitive_size = (args.primitive_size or []) + args.old_size
    job = job_from_options(given_options(args, OPTIONS))
    progress = CliProgress(quiet=args.quiet or args.json)
    result = run_job(job, renders=False, progress=progress, compile_ahead=True)
    return finish(result, args, progress)
