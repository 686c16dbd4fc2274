"""``run()``: the whole job, from texture images and a mesh to an output folder (SPEC section 8).

The folder is written under a temporary name beside ``output`` and renamed
into place at the end, so an interrupted run leaves no half-written folder.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import TexfuseError
from ._io import save_image, save_text
from .progress import ensure, timed
from .report import versions

#: default lights of a run: key light from the upper left front, fill light from the right
DEFAULT_LIGHTS = ("dir:-1,-1,-1", "point:3,1,3:intensity=0.8")


@dataclass
class RunResult:
    """What ``run`` made: the output folder, its files and the report (as written to report.json)."""

    output: Path
    files: dict
    report: dict


def check_output_folder(output, overwrite: bool = False) -> Path:
    """Refuse an existing output folder (unless ``overwrite``), a file, or a missing parent."""
    output = Path(output)
    if output.exists() and not output.is_dir():
        raise TexfuseError(f"output folder '{output}' is a file")
    if output.exists() and not overwrite:
        raise TexfuseError(f"output folder '{output}' exists (use overwrite=True / --overwrite to replace it)")
    parent = output.parent if str(output.parent) else Path(".")
    if not parent.is_dir():
        raise TexfuseError(f"output folder '{output}': its parent '{parent}' does not exist")
    if not os.access(parent, os.W_OK):
        raise TexfuseError(f"output folder '{output}': its parent '{parent}' is not writable")
    return output


@contextlib.contextmanager
def staged_folder(output: Path):
    """Yield a temporary folder beside ``output``; on success it replaces ``output``, else it is removed."""
    tmp = Path(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".part", dir=output.parent))
    try:
        yield tmp
        if output.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{output.name}.", suffix=".old", dir=output.parent))
            os.replace(output, old / output.name)
            os.replace(tmp, output)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, output)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def run(images, mesh, output, *, fusion: dict | None = None, mapping: dict | None = None,
        render: dict | None = None, lights=DEFAULT_LIGHTS, overwrite: bool = False,
        input_names=None, mesh_name: str = "", progress=None) -> RunResult:
    """Fuse ``images``, map the result onto ``mesh``, render it, and write everything to ``output``.

    Parameters
    ----------
    images : sequence of (H, W[, 3]) arrays or image paths
        The texture captures (``texfuse.fuse``).
    mesh : Mesh
        The object (``texfuse.load_mesh`` or ``texfuse.primitive``).
    output : str or Path
        The output folder; it must not exist unless ``overwrite``.
    fusion, mapping, render : dict, optional
        Keyword arguments of ``fuse``, ``map_texture`` and ``render``
        (``size`` defaults to 768 x 768 here).
    lights : sequence of lights or light specs (``"dir:1,-1,-1"``)
        One render per light, and one with all.
    overwrite : bool
        Replace an existing ``output`` folder (only once the new one is complete).
    input_names, mesh_name : optional
        Names for the report; paths are used when images are given as paths.
    progress : optional
        A ``texfuse.progress`` object.

    Returns
    -------
    RunResult
        The folder holds intermediate.png, segmentation.png, decision.png,
        fused.png, regions.csv, atlas.png, model.obj + model.mtl + model.png,
        model.glb, mapping.json, unlit.png, render_light1.png, ...,
        render_all.png, panel.png, report.json and report.html.
    """
    from . import fuse, map_texture
    from .fusion import check_fuse_params
    from .images import as_image, load_images, to_rgb8
    from .lights import parse_light
    from .mapping import check_parameters
    from .raster import parse_size

    fusion, mapping, render = dict(fusion or {}), dict(mapping or {}), dict(render or {})
    render.setdefault("size", (768, 768))
    check_fuse_params(fusion)
    check_parameters(**mapping)
    parse_size(render["size"])
    lights = [parse_light(x) if isinstance(x, str) else x for x in lights]
    output = check_output_folder(output, overwrite)
    if all(isinstance(p, (str, os.PathLike)) for p in images):
        input_names = input_names or [str(p) for p in images]
        images = load_images(images, allow_single=fusion.get("allow_single", False))
    input_names = input_names or [f"input {k}" for k in range(len(images))]
    progress = ensure(progress)
    timings = {}
    t_start = time.perf_counter()

    with staged_folder(output) as tmp:
        result = fuse(images, progress=progress, **fusion)
        timings.update({f"fusion: {k}": v for k, v in result.timings.items() if k != "total"})
        files = write_fusion(tmp, result, progress, timings)
        textured, mreport = map_texture(mesh, result, progress=progress, **mapping)
        timings.update({f"mapping: {k}": v for k, v in mreport.timings.items()})
        files.update(write_model(tmp, textured, mreport, progress, timings))
        renders = render_all(textured, lights, render, progress, timings)
        files.update({name: save_image(tmp / f"{name}.png", img) for name, img in renders.items()})
        sources = [to_rgb8(as_image(im)) for im in images]
        with timed(progress, timings, "metrics"):
            metrics = _metrics(sources, result.fused)
        timings["total"] = time.perf_counter() - t_start
        report = {
            "texfuse": versions()["texfuse"],
            "inputs": list(input_names),
            "mesh": mesh_name or getattr(mesh, "name", ""),
            "image_size": [int(result.fused.shape[1]), int(result.fused.shape[0])],
            "parameters": {"fusion": dict(result.params), "mapping": dict(mreport.params),
                           "render": dict(render), "lights": [repr(x) for x in lights]},
            "versions": versions(),
            "timings": timings,
            "fusion": {"regions": result.count,
                       "regions_per_input": np.bincount(result.choice, minlength=len(sources)).tolist()},
            "mapping": {k: v for k, v in mreport.to_dict().items() if k not in ("tiles", "params", "timings")},
            "metrics": metrics,
        }
        files.update(write_report(tmp, report, sources, result, renders, len(lights), files, progress))
    return RunResult(output=output, files={k: output / Path(v).name for k, v in files.items()}, report=report)


def write_intermediates(folder: Path, result) -> dict:
    """The IF image, segmentation picture, decision map and regions.csv of a FusionResult."""
    from .pictures import decision_picture, segmentation_picture
    from .region_fusion import region_table, table_csv

    return {
        "intermediate": save_image(folder / "intermediate.png", result.intermediate),
        "segmentation": save_image(folder / "segmentation.png", segmentation_picture(result.labels, result.dams)),
        "decision": save_image(folder / "decision.png", decision_picture(result.labels, result.choice)),
        "regions": save_text(folder / "regions.csv", table_csv(
            region_table(result.labels, result.choice, result.contrast, result.entropy))),
    }


def write_fusion(folder: Path, result, progress=None, timings=None) -> dict:
    """The image side's files: the intermediates (``write_intermediates``) and fused.png."""
    with timed(progress, {} if timings is None else timings, "write fusion images"):
        files = write_intermediates(folder, result)
        files["fused"] = save_image(folder / "fused.png", result.fused)
        return files


def write_model(folder: Path, textured, mapping_report, progress=None, timings=None) -> dict:
    """The atlas, model.obj (+ .mtl, .png), model.glb and mapping.json."""
    from .export import export_glb, export_obj
    from .report import report_json

    with timed(progress, {} if timings is None else timings, "export"):
        return {
            "atlas": save_image(folder / "atlas.png", textured.texture),
            "obj": export_obj(textured, folder / "model.obj"),
            "mtl": folder / "model.mtl",
            "obj_texture": folder / "model.png",
            "glb": export_glb(textured, folder / "model.glb"),
            "mapping": save_text(folder / "mapping.json", report_json(mapping_report.to_dict())),
        }


def render_all(textured, lights, render: dict, progress=None, timings=None) -> dict:
    """The unlit object, one render per light and one with all: {"unlit", "render_light1", ..., "render_all"}."""
    from .raster import render as render_one
    from .raster import render_per_light

    with timed(progress, {} if timings is None else timings, "render", total=len(lights) + 2) as task:
        renders = {"unlit": render_one(textured, None, [], **dict(render, ambient=1.0, specular=0.0))}
        task.advance()
        for name, img in render_per_light(textured, None, lights, **render).items():
            renders[f"render_{name}"] = img
            task.advance()
    return renders


def write_report(folder: Path, report: dict, sources, result, renders, n_lights: int, files: dict,
                 progress=None) -> dict:
    """panel.png (paper Fig. 11), report.json and the self-contained report.html."""
    from .report import panel_figure, report_html, report_json

    with timed(progress, report["timings"], "report"):
        panels = [(f"Texture {k + 1}", im) for k, im in enumerate(sources)]
        panels += [("Fused image", result.fused), ("Mapped object", renders["unlit"])]
        panels += [(f"Light {k + 1} effect", renders[f"render_light{k + 1}"]) for k in range(n_lights)]
        if n_lights > 1:
            panels.append(("All lights", renders["render_all"]))
        out = {"panel": save_image(folder / "panel.png", panel_figure(panels))}
        names = {**files, **out}
        report["files"] = {k: Path(v).name for k, v in names.items()}
        report["files"].update(report="report.json", html="report.html")
        shown = [(caption, Path(names[key]).read_bytes()) for key, caption in (
            ("panel", "panel"), ("segmentation", "segmentation: regions and dams"),
            ("decision", "decision map: input of each region"), ("atlas", "texture atlas"))]
        out["report"] = save_text(folder / "report.json", report_json(report))
        out["html"] = save_text(folder / "report.html", report_html(report, shown))
    return out


def _metrics(sources, fused) -> dict:
    """Fusion-quality metrics when ``texfuse.metrics`` exists (SPEC section 11), else empty."""
    try:
        from .metrics import fusion_metrics
    except ImportError:
        return {}
    return fusion_metrics(sources, fused)
