"""Fuse texture images into one (SPEC stages 1-4).

Example:
  texfuse fuse a.png b.png c.png -o fused.png --save-intermediates out/ --json
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import TexfuseError


def add_fusion_arguments(parser) -> None:
    """The options of every fusion stage (shared by ``fuse``, ``map`` and ``run``)."""
    g = parser.add_argument_group("fusion")
    g.add_argument("--resize", action="store_true", help="resize every image to the size of the first")
    g.add_argument("--allow-single", action="store_true", help="accept a single image (passed through)")
    g.add_argument("--pixel-rule", default="scan", choices=("scan", "max", "min", "mean"),
                   help="stage 1 pixel rule (default scan, the paper's variance fusion)")
    g.add_argument("--seed", default="max", choices=("max", "min"), help="seed and tie rule of the scan (default max)")
    g.add_argument("--seg-method", default="arrows", choices=("arrows", "marker"),
                   help="stage 2 segmentation (default arrows, the paper's watershed)")
    g.add_argument("--smooth-passes", type=int, default=2, metavar="N", help="3x3 mean filter passes (default 2)")
    g.add_argument("--seg-levels", type=int, default=20, metavar="N", help="gray-level reduction levels (default 20)")
    g.add_argument("--arrow-threshold", type=int, default=2, metavar="N",
                   help="a pixel receiving more arrows than this is a dam (default 2)")
    g.add_argument("--dam-width", type=int, default=1, metavar="N", help="3x3 dilations closing the dams (default 1)")
    g.add_argument("--min-region", type=int, default=None, metavar="PIXELS",
                   help="smaller regions are merged into their neighbours (default max(16, H*W/10000); 0: off)")
    g.add_argument("--glcm-levels", type=int, default=256, metavar="N", help="GLCM gray levels (default 256)")
    g.add_argument("--distances", type=float, nargs="+", default=[1.0], metavar="D",
                   help="GLCM pixel-pair distances (default 1)")
    g.add_argument("--angles", type=float, nargs="+", default=[0.0], metavar="RAD",
                   help="GLCM pixel-pair angles in radians (default 0: the right neighbour)")
    g.add_argument("--select", default="both", choices=("both", "contrast", "entropy"),
                   help="stage 4 region score (default both)")
    g.add_argument("--feather", type=float, default=0.0, metavar="SIGMA",
                   help="blend across region borders with this Gaussian sigma in pixels (default 0: off)")


def fusion_kwargs(args) -> dict:
    """The ``texfuse.fuse`` keyword arguments from parsed options."""
    return dict(pixel_rule=args.pixel_rule, seed=args.seed, seg_method=args.seg_method,
                smooth_passes=args.smooth_passes, seg_levels=args.seg_levels,
                arrow_threshold=args.arrow_threshold, dam_width=args.dam_width, min_region=args.min_region,
                glcm_levels=args.glcm_levels, distances=tuple(args.distances), angles=tuple(args.angles),
                select=args.select, feather=args.feather, allow_single=args.allow_single)


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="+", type=Path, metavar="IMAGE",
                        help="texture images of one surface (PNG, JPEG, TIFF, BMP), all the same size")
    parser.add_argument("-o", "--output", type=Path, required=True, help="the fused texture (.png, .jpg, .tif, .bmp)")
    parser.add_argument("--save-intermediates", type=Path, metavar="DIR",
                        help="also write the IF image, segmentation picture, decision map and regions.csv here")
    parser.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    add_fusion_arguments(parser)


def save_intermediates(result, folder: Path) -> dict:
    """Write the IF image, segmentation picture, decision map and region table into ``folder``."""
    from ..pipeline import write_intermediates

    folder.mkdir(parents=True, exist_ok=True)
    return {k: str(v) for k, v in write_intermediates(folder, result).items()}


def run(args) -> int:
    import numpy as np

    from .. import fuse, load_images
    from .._io import check_output_path, image_format, save_image
    from ..fusion import check_fuse_params
    from ._progress import CliProgress

    check_fuse_params(fusion_kwargs(args))
    output = check_output_path(args.output, "output")
    image_format(output, "output")
    if args.save_intermediates is not None and args.save_intermediates.exists() and not args.save_intermediates.is_dir():
        raise TexfuseError(f"--save-intermediates '{args.save_intermediates}' is a file, not a folder")
    progress = CliProgress(quiet=args.quiet or args.json)
    with progress.stage("load"):
        images = load_images(args.images, resize=args.resize, allow_single=args.allow_single)
    result = fuse(images, progress=progress, **fusion_kwargs(args))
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
        summary["intermediates"] = save_intermediates(result, args.save_intermediates)
    if args.json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    elif not args.quiet:
        per = ", ".join(f"{n} from {p.name}" for n, p in zip(summary["regions_per_input"], args.images))
        progress.console.print(f"texfuse: {result.count} regions ({per}); wrote {output}")
    return 0
