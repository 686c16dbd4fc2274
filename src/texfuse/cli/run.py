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
group ([mesh], [fusion], [mapping], [render]); paths are relative to the
file's folder; the command line overrides it.
"""

from __future__ import annotations

from pathlib import Path

from ..config import DEFAULT_LIGHTS, RUN_OPTIONS, RUN_SIZE, job_from_options, read_config
from ..params import FusionParams, MappingParams, MeshParams, RenderParams
from ._params import add_run_option, add_stage_options, given_options, specs_of


def add_output_arguments(parser, output_help: str = "output folder (required)") -> None:
    """-o/--output DIR, --overwrite and --json (``run``, ``map``, ``demo``)."""
    parser.add_argument("-o", "--output", default=None, metavar="DIR", help=output_help)
    add_run_option(parser, "overwrite")
    parser.add_argument("--json", action="store_true", help="print report.json's summary on stdout")


def add_arguments(parser) -> None:
    parser.add_argument("images", nargs="*", metavar="IMAGE", help=RUN_OPTIONS["images"][1].help)
    add_output_arguments(parser, "output folder (required, or output = in the --config file)")
    parser.add_argument("--config", type=Path, metavar="TOML", help="read options from this TOML file")
    add_stage_options(parser, "mesh", MeshParams)
    add_stage_options(parser, "fusion", FusionParams)
    add_stage_options(parser, "mapping", MappingParams)
    group = add_stage_options(parser, "render", RenderParams, defaults={"size": RUN_SIZE})
    add_run_option(group, "light", " and ".join(DEFAULT_LIGHTS))


#: the options ``run`` reads, by name
OPTIONS = specs_of(MeshParams, FusionParams, MappingParams, RenderParams, extra=("images", "output", "overwrite",
                                                                                 "light"))


def job_of(args, options=None):
    """The Job of the command line, over the config file's options when --config is given."""
    opts = dict(options or {})
    if getattr(args, "config", None) is not None:
        opts.update(read_config(args.config))
    opts.update(given_options(args, OPTIONS))
    return job_from_options(opts)


def finish(result, args, progress) -> int:
    """Print the summary of a run (``--json`` or one line)."""
    from . import emit_json

    r = result.report
    if args.json:
        summary = {k: r[k] for k in ("inputs", "mesh", "fusion", "timings", "metrics", "notes")}
        summary["mapping"] = {k: r["mapping"][k] for k in ("matched_count", "segments", "charts", "skipped_faces_total")}
        summary["output"] = str(result.output)
        emit_json(summary)
    elif not args.quiet:
        what = (f"{r['mapping']['matched_count']} mapped onto {r['mapping']['charts']} charts"
                if r["mapping"]["mapping"] == "segments" else f"whole texture, {r['mapping']['projection']} UVs")
        shown = (f"(open {result.output / 'report.html'})" if "html" in result.files else "")
        progress.console.print(f"texfuse: {r['fusion']['regions']} regions, {what}; {r['timings']['total']:.1f} s; "
                               f"wrote {result.output}/ {shown}".rstrip())
        for note in r.get("notes", []):
            progress.console.print(f"texfuse: note: {note}")
    return 0


def run(args) -> int:
    from ..pipeline import run_job
    from ._progress import CliProgress

    job = job_of(args)
    progress = CliProgress(quiet=args.quiet or args.json)
    result = run_job(job, protect=[args.config], progress=progress, compile_ahead=True)
    return finish(result, args, progress)
