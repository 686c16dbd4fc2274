"""Score a fused image against its sources (SPEC section 11 metrics).

Examples:
  texfuse metrics a.png b.png --fused fused.png
  texfuse metrics a.png b.png c.png --fused fused.png --reference truth.png --json

Prints EN, SF, SD, AG of the fused image and MI, QMI, Q^AB/F of the sources
and the fused image (all on BT.601 gray), and PSNR and SSIM against the
reference (on colour) when one is given.
"""

from __future__ import annotations

from pathlib import Path

#: (key, label, meaning) in the order the table lists them
ROWS = (
    ("EN", "EN", "entropy of the fused image, bits"),
    ("SF", "SF", "spatial frequency"),
    ("SD", "SD", "standard deviation"),
    ("AG", "AG", "average gradient"),
    ("MI", "MI", "fusion mutual information, bits"),
    ("QMI", "QMI", "normalised mutual information (0..2)"),
    ("QABF", "Q^AB/F", "edge preservation (ceiling 0.9748)"),
    ("PSNR", "PSNR", "against the reference, dB"),
    ("SSIM", "SSIM", "against the reference"),
)


def add_arguments(parser) -> None:
    parser.add_argument("sources", nargs="+", type=Path, metavar="SOURCE",
                        help="the source images that were fused (at least two, all the same size)")
    parser.add_argument("--fused", type=Path, required=True, help="the fused image to score")
    parser.add_argument("--reference", type=Path, help="a ground-truth image: adds PSNR and SSIM")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON on stdout")


def _load_one(path: Path, role: str, size):
    """One image by path, checked to have the sources' (height, width)."""
    from ..errors import TexfuseError
    from ..images import load_images

    try:
        image = load_images([path], allow_single=True)[0]
    except TexfuseError as exc:  # "image 'x' ...": say which option gave it
        raise TexfuseError(f"{role}: {exc}") from None
    if size is not None and image.shape[:2] != size:
        raise TexfuseError(f"{role} '{path}' is {image.shape[1]}x{image.shape[0]}, "
                           f"the first source is {size[1]}x{size[0]}")
    return image


def run(args) -> int:
    from ..errors import TexfuseError
    from ..metrics import fusion_metrics
    from . import emit_json

    if len(args.sources) < 2:
        raise TexfuseError(f"metrics needs at least two source images, got {len(args.sources)}: "
                           f"{', '.join(map(str, args.sources))}")
    sources = [_load_one(args.sources[0], "source", None)]
    size = sources[0].shape[:2]
    sources += [_load_one(path, "source", size) for path in args.sources[1:]]
    fused = _load_one(args.fused, "--fused", size)
    reference = None if args.reference is None else _load_one(args.reference, "--reference", size)
    values = fusion_metrics(sources, fused, reference=reference)
    if args.json:
        out = {"sources": [str(p) for p in args.sources], "fused": str(args.fused),
               "reference": None if args.reference is None else str(args.reference),
               "size": [int(size[1]), int(size[0])],
               "metrics": values}
        emit_json(out, written=False)  # inf and NaN (no edge anywhere) as null, as in report.json
        return 0
    if args.quiet:
        return 0
    rows = [(label, f"{values[key]:.4f}", meaning) for key, label, meaning in ROWS if key in values]
    try:
        from rich.console import Console
        from rich.table import Table
    except ImportError:  # pragma: no cover - rich is a dependency
        for label, value, meaning in rows:
            print(f"{label:<8} {value:>12}  {meaning}")
        return 0
    table = Table(title=f"{args.fused} ({len(sources)} sources, {size[1]}x{size[0]})")
    for name, justify in (("metric", "left"), ("value", "right"), ("meaning", "left")):
        table.add_column(name, justify=justify)
    for row in rows:
        table.add_row(*row)
    Console(soft_wrap=True).print(table)
    return 0
