"""``run()``: the whole job, from texture images and a mesh to an output folder (SPEC section 8).

The folder is written under a temporary name beside ``output`` and renamed
into place at the end (``texfuse.outputs``), so an interrupted run leaves no
half-written folder and no file is ever lost.
"""

from __future__ import annotations

import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._io import atomic_path, save_image, save_images, save_text
from .config import DEFAULT_LIGHTS, RUN_SIZE, Job
from .errors import TexfuseError
from .outputs import check_output_folder, staged_folder
from .params import FusionParams, MappingParams, MeshParams, RenderParams
from .progress import ensure, timed
from .report import versions

log = logging.getLogger("texfuse")

__all__ = ["run", "run_job", "RunResult", "DEFAULT_LIGHTS", "load_object", "check_mesh"]


@dataclass
class RunResult:
    """What ``run`` made: the output folder, its files and the report (as written to report.json)."""

    output: Path
    files: dict
    report: dict


def run(images, mesh, output, *, fusion=None, mapping=None, render=None, lights=DEFAULT_LIGHTS,
        overwrite: bool = False, renders: bool = True, input_names=None, mesh_name: str = "", protect=(),
        progress=None, compile_ahead: bool = False) -> RunResult:
    """Fuse ``images``, map the result onto ``mesh``, render it, and write everything to ``output``.

    Parameters
    ----------
    images : sequence of (H, W[, 3]) arrays or image paths
        The texture captures (``texfuse.fuse``).
    mesh : Mesh
        The object (``texfuse.load_mesh`` or ``texfuse.primitive``).
    output : str or Path
        The output folder; it must not exist unless ``overwrite``.
    fusion, mapping, render : FusionParams, MappingParams, RenderParams or dict, optional
        The parameters of ``fuse``, ``map_texture`` and ``render`` (dicts of
        their keyword arguments; ``size`` defaults to 768 x 768 here).
    lights : sequence of lights or light specs (``"dir:1,-1,-1"``)
        One render per light, and one with all.
    overwrite : bool
        Replace an existing ``output`` folder that texfuse wrote (only once
        the new one is complete; see ``texfuse.outputs``).
    renders : bool
        False: stop after the model files (``texfuse map``): no renders, no panel of them.
    input_names, mesh_name : optional
        Names for the report; paths are used when images are given as paths.
    protect : sequence of paths
        Files the output folder must not hold (the mesh file, the config); image paths are added.
    progress : optional
        A ``texfuse.progress`` object.
    compile_ahead : bool
        On a first run (an empty numba cache), compile the kernels of the
        steps after the fusion in a second process while this one checks the
        mesh (its kernels compile here), reads the inputs and fuses
        (``texfuse._ahead``): the command line's ``run``, ``map`` and ``demo`` do.
        Such a run logs one INFO line (``texfuse._ahead.FIRST_RUN``) once its
        inputs have passed their checks, so that the user knows why it is slow.

    Returns
    -------
    RunResult
        The folder holds intermediate.png, segmentation.png, decision.png,
        fused.png, regions.csv, atlas.png, model.obj + model.mtl + model.png,
        model.glb, mapping.json, unlit.png, render_light1.png, ...,
        render_all.png, panel.png, report.json and report.html.

    Raises
    ------
    TexfuseError
        Any bad parameter, mesh or output folder, before the slow work starts.
    """
    from . import fuse, map_texture
    from ._ahead import FIRST_RUN, compile_ahead as ahead
    from .fusion import check_fuse_params, read_inputs
    from .images import as_image, check_count, to_rgb8
    from .lights import parse_light
    from .mesh import Mesh

    # everything is checked before the slow work
    fusion = FusionParams.coerce(fusion, "`fusion`")
    mapping = MappingParams.coerce(mapping, "`mapping`")
    render = RenderParams.coerce(dict({"size": RUN_SIZE}, **(render or {})) if not isinstance(render, RenderParams)
                                 else render, "`render`")
    check_fuse_params(fusion)
    lights = [parse_light(x) if isinstance(x, str) else x for x in lights]
    # a first run compiles the steps after the fusion in a second process from here on (``texfuse._ahead``)
    with ahead(mesh, mapping, render, lights, renders, enabled=compile_ahead and isinstance(mesh, Mesh)) as helper:
        check_mesh(mesh, mapping, mesh_name)
        paths = [p for p in images if isinstance(p, (str, os.PathLike))]
        output = check_output_folder(output, overwrite, protect=[*protect, *paths])
        if paths and len(paths) == len(images):
            input_names = input_names or [str(p) for p in images]
        images = read_inputs(images, fusion)
        check_count(len(images), fusion.allow_single)
        if helper is not None:  # said once the inputs have passed their checks
            log.info(FIRST_RUN)
        input_names = input_names or [f"input {k}" for k in range(len(images))]
        progress = ensure(progress)
        timings = {}
        t_start = time.perf_counter()

        with staged_folder(output, overwrite) as tmp:
            result = fuse(images, names=input_names, progress=progress, **fusion.kwargs())
            timings.update({f"fusion: {k}": v for k, v in result.timings.items() if k != "total"})
            files = write_fusion(tmp, result, progress, timings)
            sources = [to_rgb8(as_image(im)) for im in images]
            # the metrics before the mapping: on a first run, the compile-ahead process (texfuse._ahead)
            # gets to them last, so this one compiles them when it has fused first
            with timed(progress, timings, "metrics"):
                metrics = _metrics(sources, result.fused)
            textured, mreport = map_texture(mesh, result, progress=progress, **mapping.kwargs())
            timings.update({f"mapping: {k}": v for k, v in mreport.timings.items()})
            files.update(write_model(tmp, textured, mreport, render, progress, timings))
            shown, covered = render_all(textured, lights, render, progress, timings) if renders else ({}, None)
            files.update(zip(shown, save_images((tmp / f"{name}.png", img) for name, img in shown.items())))
            timings["total"] = time.perf_counter() - t_start
            report = {
                "texfuse": versions()["texfuse"],
                "inputs": list(input_names),
                "mesh": mesh_name or getattr(mesh, "name", ""),
                "image_size": [int(result.fused.shape[1]), int(result.fused.shape[0])],
                "parameters": {"fusion": dict(result.params), "mapping": dict(mreport.params),
                               "render": render.asdict(), "lights": [repr(x) for x in lights]},
                "versions": versions(),
                "timings": timings,
                "fusion": {"regions": result.count, "mode": fusion.mode,
                           "regions_per_input": np.bincount(result.choice, minlength=len(sources)).tolist(),
                           "transforms": np.asarray(result.transforms).tolist(), "registration": result.registration,
                           "quality": result.quality},
                "mapping": {k: v for k, v in mreport.to_dict().items() if k not in ("tiles", "params", "timings")},
                "metrics": metrics,
                "notes": [] if covered is None or covered else [
                    "the object covers no pixel of the renders (check the mesh's coordinates and size)"],
            }
            files.update(write_report(tmp, report, sources, result, shown, len(lights), files, progress))
        return RunResult(output=output, files={k: output / Path(v).name for k, v in files.items()}, report=report)


def run_job(job: Job, *, renders: bool = True, protect=(), progress=None, compile_ahead: bool = False) -> RunResult:
    """``run`` with the options of a :class:`texfuse.config.Job` (the CLI's ``run``, ``map`` and ``batch``).

    The mesh is loaded and checked before the images are read, and both before any fusion.
    """
    from .images import load_images

    if not job.images:
        raise TexfuseError("no images given: fusion needs at least two (as arguments or images = [...] in the config)")
    if job.output is None:
        raise TexfuseError("no output folder: give -o/--output DIR (or output = \"DIR\" in the config)")
    if job.mesh.mesh is None and job.mesh.primitive is None:
        raise TexfuseError("no object given: use --mesh FILE or --primitive NAME (mesh = / primitive = in the config)")
    from .outputs import referenced_files

    protect = [*protect, *job.images, job.mesh.mesh, *(referenced_files(job.mesh.mesh) if job.mesh.mesh else ())]
    check_output_folder(job.output, job.overwrite, protect=protect)  # before loading anything
    progress = ensure(progress)
    with progress.stage("load"):
        mesh = load_object(job.mesh)
        check_mesh(mesh, job.mapping, job.mesh.mesh)
        images = load_images(job.images, resize=job.fusion.resize, allow_single=job.fusion.allow_single,
                             max_pixels=job.fusion.max_pixels)
    return run(images, mesh, job.output, fusion=job.fusion, mapping=job.mapping, render=job.render,
               lights=job.lights, overwrite=job.overwrite, renders=renders, input_names=[str(p) for p in job.images],
               mesh_name=str(job.mesh.mesh or f"primitive {job.mesh.primitive}"), protect=protect, progress=progress,
               compile_ahead=compile_ahead)


def load_object(mesh: MeshParams):
    """The Mesh a :class:`~texfuse.params.MeshParams` names: a file, or a primitive with its sizes."""
    from .config import parse_primitive_size
    from .mesh import load_mesh, primitive

    if mesh.mesh is not None:
        return load_mesh(mesh.mesh)
    if mesh.primitive is None:
        raise TexfuseError("no object given: use --mesh FILE or --primitive NAME")
    return primitive(mesh.primitive, **parse_primitive_size(mesh.primitive_size))


def check_mesh(mesh, mapping: MappingParams | None = None, name=None) -> None:
    """Refuse, before any fusion, a mesh ``map_texture`` cannot use: no usable face, too large, or UVs it lacks.

    ``name`` (the file) names the mesh in the message.
    """
    from .camera import check_extent
    from .geometry import MAX_MODEL_COORDINATE, usable_faces
    from .mesh import Mesh, checked_arrays

    if not isinstance(mesh, Mesh):
        raise TexfuseError(f"`mesh` must be a texfuse Mesh, got {type(mesh).__name__}")
    label = f"mesh '{name}'" if name else f"mesh {mesh.name!r}"
    arrays = checked_arrays(mesh, label, need_uvs=False)
    vertices, faces = arrays["vertices"], arrays["faces"]
    if len(faces) == 0:
        raise TexfuseError(f"{label} has no faces")
    ok, skipped = usable_faces(vertices, faces)
    if not ok.any():
        words = {"non_finite": "with non-finite vertices", "zero_area": "with zero area",
                 "duplicate": "repeating an earlier face"}
        reasons = ", ".join(f"{n} {words.get(reason, reason)}" for reason, n in skipped.items() if n)
        raise TexfuseError(f"{label} has no usable face ({len(faces)} faces: {reasons})")
    try:
        check_extent(vertices, limit=MAX_MODEL_COORDINATE, to="export")  # model.glb holds float32 positions
    except TexfuseError as exc:
        raise TexfuseError(f"{label}: {exc}") from None
    mapping = MappingParams.coerce(mapping)
    if mapping.mapping == "uv" and mapping.projection == "mesh" and getattr(mesh, "uvs", None) is None:
        raise TexfuseError(f"`projection` 'mesh': {label} has no UVs of its own (use --projection auto or box)")


def write_intermediates(folder: Path, result, fused: bool = False) -> dict:
    """The IF image, segmentation picture, decision map and regions.csv of a FusionResult (and fused.png).

    The PNGs are encoded at once on the shared pool.
    """
    from .pictures import decision_picture, segmentation_picture
    from .region_fusion import region_table, table_csv

    pictures = {"intermediate": result.intermediate,
                "segmentation": segmentation_picture(result.labels, result.dams),
                "decision": decision_picture(result.labels, result.choice)}
    if fused:
        pictures["fused"] = result.fused
    files = dict(zip(pictures, save_images((folder / f"{k}.png", v) for k, v in pictures.items())))
    files["regions"] = save_text(folder / "regions.csv", table_csv(
        region_table(result.labels, result.choice, result.contrast, result.entropy)))
    if fused:
        files["fused"] = files.pop("fused")  # listed last, as before
    return files


#: the files ``write_intermediates`` writes
INTERMEDIATE_FILES = ("intermediate.png", "segmentation.png", "decision.png", "regions.csv")


def write_fusion(folder: Path, result, progress=None, timings=None) -> dict:
    """The image side's files: the intermediates (``write_intermediates``) and fused.png."""
    with timed(progress, {} if timings is None else timings, "write fusion images"):
        return write_intermediates(folder, result, fused=True)


def write_model(folder: Path, textured, mapping_report, render: RenderParams | None = None, progress=None,
                timings=None) -> dict:
    """The atlas, model.obj (+ .mtl, .png), model.glb and mapping.json.

    The models carry the normals ``render`` shades with (``render.shading``, ``render.crease_angle``).
    """
    from .export import export_glb, export_obj, png_bytes
    from .report import report_json

    normals = {} if render is None else dict(shading=render.shading, crease_angle=render.crease_angle)
    with timed(progress, {} if timings is None else timings, "export"):
        png = png_bytes(textured.texture)  # atlas.png, model.png and the GLB's image: encoded once
        with atomic_path(folder / "atlas.png", "output image") as tmp:
            tmp.write_bytes(png)
        return {
            "atlas": folder / "atlas.png",
            "obj": export_obj(textured, folder / "model.obj", texture_png=png, **normals),
            "mtl": folder / "model.mtl",
            "obj_texture": folder / "model.png",
            "glb": export_glb(textured, folder / "model.glb", texture_png=png, **normals),
            "mapping": save_text(folder / "mapping.json", report_json(mapping_report.to_dict())),
        }


def render_all(textured, lights, render: RenderParams, progress=None, timings=None) -> tuple[dict, int]:
    """The unlit object, one render per light and one with all, and the number of pixels the object covers.

    Returns ``({"unlit", "render_light1", ..., "render_all"}, covered)``.
    """
    from .raster import render_per_light

    with timed(progress, {} if timings is None else timings, "render"):
        images, depth = render_per_light(textured, None, lights, unlit=True, return_depth=True, **render.kwargs())
    renders = {(name if name == "unlit" else f"render_{name}"): img for name, img in images.items()}
    return renders, int(np.isfinite(depth).sum())


def write_report(folder: Path, report: dict, sources, result, renders, n_lights: int, files: dict,
                 progress=None) -> dict:
    """panel.png (paper Fig. 11), report.json and the self-contained report.html."""
    from .report import panel_figure, report_html, report_json

    with timed(progress, report["timings"], "report"):
        panels = [(f"Texture {k + 1}", im) for k, im in enumerate(sources)]
        panels.append(("Fused image", result.fused))
        if renders:
            panels.append(("Mapped object", renders["unlit"]))
            panels += [(f"Light {k + 1} effect", renders[f"render_light{k + 1}"]) for k in range(n_lights)]
            if n_lights > 1:
                panels.append(("All lights", renders["render_all"]))
        out = {"panel": save_image(folder / "panel.png", panel_figure(panels))}
        names = {**files, **out}
        report["files"] = {k: Path(v).name for k, v in names.items()}
        report["files"].update(report="report.json", html="report.html")
        shown = [(caption, folder / Path(names[key]).name) for key, caption in (
            ("panel", "panel"), ("segmentation", "segmentation: regions and dams"),
            ("decision", "decision map: input of each region"), ("atlas", "texture atlas"))]
        out["report"] = save_text(folder / "report.json", report_json(report))
        out["html"] = save_text(folder / "report.html", report_html(report, shown))
    return out


def _metrics(sources, fused) -> dict:
    """Fusion-quality metrics (SPEC section 11)."""
    from .metrics import fusion_metrics

    return fusion_metrics(sources, fused)
