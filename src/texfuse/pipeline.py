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
from .progress import ensure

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
    from ._io import save_image, save_text
    from .export import export_glb, export_obj
    from .fusion import check_fuse_params
    from .lights import parse_light
    from .mapping import check_parameters
    from .pictures import decision_picture, segmentation_picture
    from .raster import parse_size, render_per_light
    from .region_fusion import region_table, table_csv
    from .report import panel_figure, report_html, report_json, versions

    fusion, mapping, render = dict(fusion or {}), dict(mapping or {}), dict(render or {})
    render.setdefault("size", (768, 768))
    check_fuse_params(**fusion)
    check_parameters(**mapping)
    parse_size(render["size"])
    lights = [parse_light(x) if isinstance(x, str) else x for x in lights]
    output = check_output_folder(output, overwrite)
    if input_names is None:
        input_names = [str(p) if isinstance(p, (str, os.PathLike)) else f"input {k}" for k, p in enumerate(images)]
    progress = ensure(progress)
    timings = {}
    t_start = time.perf_counter()

    with staged_folder(output) as tmp:
        result = fuse(images, progress=progress, **fusion)
        timings.update({f"fusion: {k}": v for k, v in result.timings.items() if k != "total"})
        sources = [_as_rgb(im) for im in (images if not isinstance(images[0], (str, os.PathLike)) else _load(images))]

        t0 = time.perf_counter()
        with progress.stage("write fusion images"):
            files = {
                "intermediate": save_image(tmp / "intermediate.png", result.intermediate),
                "segmentation": save_image(tmp / "segmentation.png", segmentation_picture(result.labels, result.dams)),
                "decision": save_image(tmp / "decision.png", decision_picture(result.labels, result.choice)),
                "fused": save_image(tmp / "fused.png", result.fused),
                "regions": save_text(tmp / "regions.csv", table_csv(
                    region_table(result.labels, result.choice, result.contrast, result.entropy))),
            }
        timings["write fusion images"] = time.perf_counter() - t0

        textured, mreport = map_texture(mesh, result, progress=progress, **mapping)
        timings.update({f"mapping: {k}": v for k, v in mreport.timings.items()})
        t0 = time.perf_counter()
        with progress.stage("export"):
            files["atlas"] = save_image(tmp / "atlas.png", textured.texture)
            files["obj"] = export_obj(textured, tmp / "model.obj")
            files["mtl"], files["obj_texture"] = tmp / "model.mtl", tmp / "model.png"
            files["glb"] = export_glb(textured, tmp / "model.glb")
            files["mapping"] = save_text(tmp / "mapping.json", report_json(mreport.to_dict()))
        timings["export"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        with progress.stage("render", total=len(lights) + 2) as task:
            unlit_kwargs = dict(render, ambient=1.0, specular=0.0)
            from .raster import render as render_one

            renders = {"unlit": render_one(textured, None, [], **unlit_kwargs)}
            task.advance()
            for name, img in render_per_light(textured, None, lights, **render).items():
                renders[name] = img
                task.advance()
            for name, img in renders.items():
                key = name if name == "unlit" else f"render_{name}"
                files[key] = save_image(tmp / f"{key}.png", img)
        timings["render"] = time.perf_counter() - t0

        panels = [(f"Texture {k + 1}", im) for k, im in enumerate(sources)]
        panels += [("Fused image", result.fused), ("Mapped object", renders["unlit"])]
        panels += [(f"Light {k + 1} effect", renders[f"light{k + 1}"]) for k in range(len(lights))]
        if len(lights) > 1:
            panels.append(("All lights", renders["all"]))
        t0 = time.perf_counter()
        with progress.stage("report"):
            files["panel"] = save_image(tmp / "panel.png", panel_figure(panels))
            timings["report"] = time.perf_counter() - t0
            timings["total"] = time.perf_counter() - t_start
            report = {
                "texfuse": versions()["texfuse"],
                "inputs": list(input_names),
                "mesh": mesh_name or getattr(mesh, "name", ""),
                "image_size": [int(result.fused.shape[1]), int(result.fused.shape[0])],
                "parameters": {"fusion": dict(result.params), "mapping": dict(mreport.params),
                               "render": {k: v for k, v in render.items()},
                               "lights": [repr(x) for x in lights]},
                "versions": versions(),
                "timings": timings,
                "fusion": {"regions": result.count,
                           "regions_per_input": np.bincount(result.choice, minlength=len(sources)).tolist()},
                "mapping": {k: v for k, v in mreport.to_dict().items() if k not in ("tiles", "params", "timings")},
                "metrics": _metrics(sources, result.fused),
                "files": {k: Path(v).name for k, v in files.items()},
            }
            report["files"].update(report="report.json", html="report.html")
            save_text(tmp / "report.json", report_json(report))
            shown = [("panel", Path(files["panel"]).read_bytes())]
            shown += [(name, Path(files[key]).read_bytes()) for key, name in (
                ("segmentation", "segmentation: regions and dams"), ("decision", "decision map: input of each region"),
                ("atlas", "texture atlas"))]
            save_text(tmp / "report.html", report_html(report, shown))
    files = {k: output / Path(v).name for k, v in files.items()}
    files.update(report=output / "report.json", html=output / "report.html")
    return RunResult(output=output, files=files, report=report)


def _load(paths):
    from .images import load_images

    return load_images(paths, resize=True, allow_single=True)


def _as_rgb(image):
    from .images import as_image, to_rgb8

    return to_rgb8(as_image(image))


def _metrics(sources, fused) -> dict:
    """Fusion-quality metrics when ``texfuse.metrics`` exists (SPEC section 11), else empty."""
    try:
        from .metrics import fusion_metrics
    except ImportError:
        return {}
    return fusion_metrics(sources, fused)
