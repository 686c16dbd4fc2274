"""The run's report: ``panel.png`` (paper Fig. 11), ``report.json`` and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
import io
import json
import platform
from pathlib import Path

import numpy as np


def versions() -> dict:
    """Versions of Python, texfuse and the libraries that computed the result."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for name in ("texfuse", "numpy", "scipy", "numba", "scikit-image", "trimesh", "pillow", "matplotlib"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def panel_figure(panels: list[tuple[str, np.ndarray]], title: str = "", columns: int = 4) -> np.ndarray:
    """Images side by side with titles, laid out like the paper's Fig. 11; (H, W, 3) uint8.

    ``panels`` is a list of (title, image); panels are labelled a), b), ...
    """
    from matplotlib.figure import Figure  # no pyplot, no backend switch: the library leaves matplotlib alone

    from PIL import Image

    n = len(panels)
    cols = min(columns, n)
    rows = (n + cols - 1) // cols
    fig = Figure(figsize=(3.2 * cols, 3.4 * rows + (0.4 if title else 0)), dpi=100)
    for k, (name, img) in enumerate(panels):
        ax = fig.add_subplot(rows, cols, k + 1)
        small = Image.fromarray(np.asarray(img))
        small.thumbnail((320, 320), Image.Resampling.LANCZOS)  # the panel's own size: no resampling in matplotlib
        ax.imshow(np.asarray(small), cmap="gray" if small.mode == "L" else None, interpolation="nearest")
        ax.set_title(f"{chr(ord('a') + k)}) {name}", fontsize=10)
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=12)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    return np.asarray(Image.open(io.BytesIO(buf.getvalue())).convert("RGB"))


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return value.item()
    if hasattr(value, "__fspath__"):
        return str(value)
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def report_json(report: dict) -> str:
    """``report`` as indented JSON (NumPy values and paths converted)."""
    return json.dumps(_jsonable(report), indent=2) + "\n"


#: pictures in report.html are at most this many pixels a side (the full-size file is linked)
THUMBNAIL = 480


def _thumbnail_uri(image) -> str:
    """A data URI of a PNG of ``image`` (a path or an array) at most ``THUMBNAIL`` pixels a side."""
    from PIL import Image

    im = Image.open(image) if not isinstance(image, np.ndarray) else Image.fromarray(image)
    with im:
        im = im.convert("RGB")
        im.thumbnail((THUMBNAIL, THUMBNAIL), Image.Resampling.LANCZOS)
        buf = io.BytesIO()
        im.save(buf, format="PNG", compress_level=6)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def _table(rows) -> str:
    cells = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>" for k, v in rows)
    return f"<table>{cells}</table>"


def report_html(report: dict, images: list) -> str:
    """A self-contained HTML page: the images inline (data URIs), the report's tables; no network request.

    ``images`` is a list of (caption, image path or array). Each picture is
    shown at most ``THUMBNAIL`` pixels a side, linked to its full-size file
    next to the page when it is a path, so the page stays small.
    """
    r = _jsonable(report)

    def figure(name, img):
        tag = f'<img src="{_thumbnail_uri(img)}" alt="{html.escape(name)}">'
        if not isinstance(img, np.ndarray):
            tag = f'<a href="{html.escape(Path(img).name)}">{tag}</a>'
        return f"<figure>{tag}<figcaption>{html.escape(name)}</figcaption></figure>"

    figures = "".join(figure(name, img) for name, img in images)
    sections = [
        ("Result", _table([("regions", r["fusion"]["regions"]),
                           ("regions per input", r["fusion"]["regions_per_input"]),
                           ("segments matched to charts", r["mapping"].get("matched_count")),
                           ("segments not mapped", sum(len(v) for v in r["mapping"].get("unmatched_segments", {}).values())),
                           ("charts without a segment", sum(len(v) for v in r["mapping"].get("unmatched_charts", {}).values())),
                           ("faces skipped", r["mapping"].get("skipped_faces_total")),
                           ("atlas size (w, h)", r["mapping"].get("atlas_size"))])),
        ("Times (s)", _table([(k, f"{v:.3f}") for k, v in r["timings"].items()])),
    ]
    if r.get("notes"):
        sections.insert(0, ("Notes", "<ul>" + "".join(f"<li>{html.escape(str(n))}</li>" for n in r["notes"])
                            + "</ul>"))
    if r.get("metrics"):
        sections.append(("Fusion quality", _table([(k, f"{v:.4f}" if isinstance(v, float) else v)
                                                    for k, v in r["metrics"].items()])))
    for group in ("fusion", "mapping", "render"):
        sections.append((f"Parameters: {group}", _table(sorted(r["parameters"][group].items()))))
    sections.append(("Inputs", _table([(f"input {k}", p) for k, p in enumerate(r["inputs"])] + [("mesh", r["mesh"])])))
    sections.append(("Versions", _table(r["versions"].items())))
    body = "".join(f"<h2>{html.escape(t)}</h2>{content}" for t, content in sections)
    style = ("body{font-family:sans-serif;margin:2em;max-width:1200px}figure{display:inline-block;margin:.5em;"
             "text-align:center}img{max-width:360px;max-height:360px;border:1px solid #ccc}"
             "table{border-collapse:collapse}th,td{border:1px solid #ddd;padding:.2em .6em;text-align:left}"
             "th{background:#f4f4f4}")
    return ("<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>texfuse report</title>"
            f"<style>{style}</style></head><body><h1>texfuse report</h1>{figures}{body}</body></html>\n")
