"""Fuse texture images into one (SPEC stages 1-4).

Example:
  texfuse fuse a.png b.png c.png -o fused.png --save-intermediates out/ --json
"""

from __future__ import annotations

import os
from pathlib import Path

from ..errors import TexfuseError
from ..params import FusionParams
from ._params import add_stage_options, given_options, specs_of


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                        help="texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the fused texture (.png, .jpg, .tif, .bmp)")
    parser.add_argument("--save-intermediates", type=Path, metavar="DIR",
                        help="also write the IF image, segmentation picture, decision map and regions.csv here")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    add_stage_options(parser, "fusion", FusionParams)


def fusion_params(args) -> FusionParams:
    """The FusionParams of the command line (errors name the option)."""
    return FusionParams(**given_options(args, specs_of(FusionParams)))


def _check_intermediates_folder(folder: Path, inputs, output: Path) -> list[Path]:
    """The files --save-intermediates will write, checked before the fusion.

    A writable folder; no input and not the fused ``output`` among them.
    """
    from .._io import check_output_path
    from ..outputs import refuse_overwriting_inputs, same_path
    from ..pipeline import INTERMEDIATE_FILES

    if folder.exists() and not folder.is_dir():
        raise TexfuseError(f"--save-intermediates '{folder}' is a file, not a folder")
    parent = folder if folder.exists() else folder.parent
    if not parent.exists():
        raise TexfuseError(f"--save-intermediates '{folder}': its parent '{parent}' does not exist")
    targets = [folder / name for name in INTERMEDIATE_FILES]
    for t in targets:
        refuse_overwriting_inputs(t, inputs, "--save-intermediates file")
        if same_path(t, output):
            raise TexfuseError(f"--save-intermediates file '{t}' is the output (-o); choose another name or folder")
        if folder.exists():
            check_output_path(t, "--save-intermediates file")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise TexfuseError(f"--save-intermediates '{folder}': '{parent}' is not writable")
    return targets


def run(args) -> int:
    import numpy as np

    from .. import fuse, load_images
    from .._io import check_output_path, image_format, save_image
    from ..fusion import check_fuse_params
    from ..outputs import refuse_overwriting_inputs
    from ..pipeline import write_intermediates
    from . import emit_json
    from ._progress import CliProgress

    params = fusion_params(args)
    check_fuse_params(params)
    output = check_output_path(args.output, "output")
    image_format(output, "output")
    refuse_overwriting_inputs(output, args.images)
    if args.save_intermediates is not None:
        _check_intermediates_folder(args.save_intermediates, args.images, output)
    progress = CliProgress(quiet=args.quiet or args.json)
    with progress.stage("load"):
        images = load_images(args.images, resize=params.resize, allow_single=params.allow_single,
                             max_pixels=params.max_pixels)
    result = fuse(images, progress=progress, **params.kwargs())
    save_image(output, result.fused)
    summary = {
        "output": str(output),
        "inputs": [str(p) for p in args.images],
        "size": [int(result.fused.shape[1]), int(result.fused.shape[0])],
        "regions": result.count,
        "regions_per_input": np.bincount(result.choice, minlength=len(images)).tolist(),
        "timings": {k: round(v, 4) for k, v in result.timings.items()},
        "params": result.params,
    }
    if args.save_intermediates is not None:
        args.save_intermediates.mkdir(exist_ok=True)
        summary["intermediates"] = {k: str(v) for k, v in write_intermediates(args.save_intermediates,
                                                                               result).items()}
    if args.json:
        emit_json(summary)
    elif not args.quiet:
        per = ", ".join(f"{n} from {p.name}" for n, p in zip(summary["regions_per_input"], args.images))
        progress.console.print(f"texfuse: {result.count} regions ({per}); wrote {output}")
    return 0
