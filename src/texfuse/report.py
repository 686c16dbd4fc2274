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


#: the side of one panel picture, in pixels
PANEL_CELL = 320


def panel_label(k: int) -> str:
    """The label of panel ``k`` (from 0): a, b, ..., z, aa, ab, ..."""
    label = ""
    k += 1
    while k:
        k, r = divmod(k - 1, 26)
        label = chr(ord("a") + r) + label
    return label


def panel_figure(panels: list[tuple[str, np.ndarray]], title: str = "", columns: int = 4) -> np.ndarray:
    """Images side by side with titles, laid out like the paper's Fig. 11; (H, W, 3) uint8.

    ``panels`` is a list of (title, image); panels are labelled a), b), ... (``panel_label``)
    Each image is scaled (Lanczos) to fit a ``PANEL_CELL`` square under its
    title. Drawn with Pillow alone (no matplotlib), so it costs milliseconds.
    """
    from PIL import Image, ImageDraw, ImageFont

    n = len(panels)
    cols = max(1, min(columns, n))
    rows = max(1, (n + cols - 1) // cols)
    font = ImageFont.load_default(size=15)
    pad, caption = 10, 26
    top = 34 if title else 0
    cell_w, cell_h = PANEL_CELL + 2 * pad, PANEL_CELL + caption + 2 * pad
    sheet = Image.new("RGB", (cols * cell_w, top + rows * cell_h), "white")
    draw = ImageDraw.Draw(sheet)
    if title:
        draw.text((sheet.width / 2, 8), title, fill="black", font=ImageFont.load_default(size=18), anchor="ma")
    for k, (name, img) in enumerate(panels):
        r, c = divmod(k, cols)
        x0, y0 = c * cell_w, top + r * cell_h
        draw.text((x0 + cell_w / 2, y0 + pad), f"{panel_label(k)}) {name}", fill="black", font=font, anchor="ma")
        small = Image.fromarray(np.asarray(img)).convert("RGB")
        small.thumbnail((PANEL_CELL, PANEL_CELL), Image.Resampling.LANCZOS)
        sheet.paste(small, (x0 + (cell_w - small.width) // 2,
                            y0 + pad + caption + (PANEL_CELL - small.height) // 2))
    return np.asarray(sheet)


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

    from ._threads import map_tasks

    # Pillow decodes, resizes and encodes without the GIL: the thumbnails in threads (0.20 -> 0.14 s for the demo)
    figures = "".join(map_tasks(lambda item: figure(*item), images))
    sections = [
        ("Result", _table([("regions", r["fusion"]["regions"]),
                           ("regions per input", r["fusion"]["regions_per_input"]),
                           ("segments matched to charts", r["mapping"].get("matched_count")),
                           ("segments not mapped", sum(len(v) for v in r["mapping"].get("unmatched_segments", {}).values())),
                           ("charts without a segment", sum(len(v) for v in r["mapping"].get("unmatched_charts", {}).values())),
                           ("faces skipped", r["mapping"].get("skipped_faces_total")),
                           ("atlas size (w, h)", r["mapping"].get("atlas_size")),
                           ("charts by path (segment / cover / cover_fitted)", r["mapping"].get("chart_paths")),
                           ("texel scale / cover scale", r["mapping"].get("magnification"))])),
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
