"""The whole job on built-in data: three differently focused captures of a photograph on a torus, two lights.

Example:
  texfuse demo -o demo-out/

Writes the same folder as ``texfuse run`` (open demo-out/report.html).
"""

from __future__ import annotations

from ..params import PRIMITIVES
from .run import add_output_arguments, finish

DEMO_SIZE = 512
#: the output folder when -o is not given
DEMO_OUTPUT = "demo-out"


def add_arguments(parser) -> None:
    add_output_arguments(parser, f"output folder (default {DEMO_OUTPUT})")
    parser.add_argument("--primitive", default="torus", metavar="{" + ",".join(PRIMITIVES) + "}",
                        help="the built-in object (default torus)")


def run(args) -> int:
    from ..data import demo_images
    from ..outputs import check_output_folder
    from ..params import MeshParams
    from ..pipeline import load_object, run as run_pipeline
    from ._progress import CliProgress

    output = args.output if args.output is not None else DEMO_OUTPUT
    mesh_params = MeshParams(primitive=args.primitive)
    check_output_folder(output, bool(args.overwrite))
    progress = CliProgress(quiet=args.quiet or args.json)
    with progress.stage("make demo data"):
        images = demo_images(DEMO_SIZE, 3)
        mesh = load_object(mesh_params)
    result = run_pipeline(images, mesh, output, overwrite=bool(args.overwrite),
                          input_names=[f"astronaut, sharp in band {k + 1} of 3" for k in range(3)],
                          mesh_name=f"primitive {args.primitive}", progress=progress, compile_ahead=True)
    return finish(result, args, progress)
