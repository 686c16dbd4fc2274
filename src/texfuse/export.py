"""Exporters of the textured mesh: OBJ + MTL + PNG, and binary glTF (GLB).

Both take a :class:`~texfuse.mesh.TexturedMesh` (per-corner UVs, origin at the
bottom-left of its one texture, SPEC section 9) and write every file
atomically. OBJ stores v as it is; glTF stores v down from the top, so
:func:`_gltf_uv` flips it, in this one place.

Both carry the normals ``texfuse.render`` shades with (SPEC section 12): for
``shading="smooth"`` the mesh's own normals when it has them, else the welded
corner normals with ``crease_angle`` (vertices split where a crease is); for
``"flat"`` each face's normal on vertices of its own.
"""

from __future__ import annotations

import io
import json
import struct
from pathlib import Path

import numpy as np

from ._io import atomic_path, check_output_path, save_text
from .errors import TexfuseError
from .geometry import MAX_MODEL_COORDINATE, corner_normals, group_rows
from .mesh import TexturedMesh, checked_arrays
from .params import RenderParams

MATERIAL = "texfuse_atlas"
#: zlib level of the PNG textures
PNG_LEVEL = 1


class _Arrays:
    """The checked arrays of a TexturedMesh, with the normals the export writes."""

    def __init__(self, arrays, normals):
        self.vertices, self.faces, self.uvs = arrays["vertices"], arrays["faces"], arrays["uvs"]
        self.texture, self.normals = arrays["texture"], normals


def _check(textured, shading, crease_angle) -> _Arrays:
    """Check the mesh (at every call: it may have changed since it was made) and compute its normals."""
    if not isinstance(textured, TexturedMesh):
        raise TexfuseError(f"`textured_mesh` must be a texfuse TexturedMesh, got {type(textured).__name__}")
    p = RenderParams(shading=shading, crease_angle=crease_angle)
    arrays = checked_arrays(textured)
    if len(arrays["faces"]) == 0:
        raise TexfuseError("`textured_mesh` has no faces to export")
    if not (np.all(np.isfinite(arrays["vertices"])) and np.all(np.isfinite(arrays["uvs"]))):
        raise TexfuseError("`textured_mesh` has non-finite vertices or UVs; map_texture drops such faces")
    normals, _ = corner_normals(arrays["vertices"], arrays["faces"], p.shading, p.crease_angle, arrays["normals"])
    # corners that are not drawn (faces without area) or whose own normal is 0: any unit vector, as
    # glTF requires unit normals; nothing is drawn there
    zero = ~np.any(normals != 0.0, axis=2)
    normals[zero] = (0.0, 0.0, 1.0)
    return _Arrays(arrays, normals)


def _unique_rows(rows):
    """Unique rows of ``rows (N, k)`` in lexicographic order and, for each row, its index among them."""
    inverse, first = group_rows(rows)
    return rows[first], inverse


def _corner_table(textured):
    """Unique (vertex, u, v, normal) corners: (N,) vertex ids, (N, 2) UVs, (N, 3) normals, (F, 3) indices."""
    table = np.column_stack([textured.faces.reshape(-1).astype(np.float64), textured.uvs.reshape(-1, 2),
                             textured.normals.reshape(-1, 3)])
    unique, inverse = _unique_rows(table)
    return unique[:, 0].astype(np.int64), unique[:, 1:3], unique[:, 3:], inverse.reshape(-1, 3)


def png_bytes(image) -> bytes:
    """PNG encoding of an (h, w, 3) uint8 image; zlib level 1 (several times faster than 6, files ~20 % larger).

    The texture's file of both exporters: encode it once and pass it as
    their ``texture_png`` when writing several files of one texture.
    """
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=PNG_LEVEL)
    return buf.getvalue()


def _rows(fmt: str, array) -> str:
    """``fmt`` (one line, with a trailing newline) applied to every row of a 2-D array."""
    array = np.asarray(array)
    return (fmt * len(array)) % tuple(array.ravel().tolist()) if len(array) else ""


def export_obj(textured_mesh, path, shading="smooth", crease_angle=30.0, texture_png: bytes | None = None) -> Path:
    """Write ``path`` (.obj), its .mtl and the texture as .png beside it.

    Parameters
    ----------
    textured_mesh : TexturedMesh
    path : str or Path
        The OBJ file; the MTL and PNG take its name with ``.mtl`` and
        ``.png`` suffixes.
    shading : {"smooth", "flat"}
    crease_angle : float, degrees in 0..180
        The normals written (``vn``) are the ones ``render`` shades with
        under these options (see the module docstring).
    texture_png : bytes, optional
        ``png_bytes(textured_mesh.texture)``, when the caller has it already.

    Returns
    -------
    Path
        The OBJ path.

    Notes
    -----
    One ``v`` per vertex, one ``vt`` per distinct UV, one ``vn`` per distinct
    normal, faces ``f v/vt/vn`` (1-based), one material whose ``map_Kd`` is
    the PNG. The PNG and MTL are written before the OBJ, each atomically.
    """
    textured = _check(textured_mesh, shading, crease_angle)
    path = check_output_path(path, "OBJ file")
    if path.suffix.lower() != ".obj":
        raise TexfuseError(f"OBJ file '{path}' must end in .obj (its .mtl and .png are written beside it)")
    mtl, png = path.with_suffix(".mtl"), path.with_suffix(".png")
    for p in (mtl, png):
        check_output_path(p, "OBJ companion file")

    uv, uv_index = _unique_rows(textured.uvs.reshape(-1, 2))
    vn, vn_index = _unique_rows(textured.normals.reshape(-1, 3))
    f = np.empty((len(textured.faces), 9), dtype=np.int64)
    f[:, 0::3] = textured.faces + 1
    f[:, 1::3] = uv_index.reshape(-1, 3) + 1
    f[:, 2::3] = vn_index.reshape(-1, 3) + 1
    text = "".join([
        f"# texfuse textured mesh: {len(textured.vertices)} vertices, {len(textured.faces)} faces\n",
        f"mtllib {mtl.name}\no texfuse\n",
        _rows("v %.9g %.9g %.9g\n", textured.vertices),
        _rows("vt %.9g %.9g\n", uv),
        _rows("vn %.9g %.9g %.9g\n", vn),
        f"usemtl {MATERIAL}\ns off\n",
        _rows("f %d/%d/%d %d/%d/%d %d/%d/%d\n", f),
    ])

    with atomic_path(png, "OBJ texture") as tmp:
        tmp.write_bytes(png_bytes(textured.texture) if texture_png is None else texture_png)
    save_text(mtl, f"newmtl {MATERIAL}\nKa 1 1 1\nKd 1 1 1\nKs 0 0 0\nd 1\nillum 1\nmap_Kd {png.name}\n", "MTL file")
    save_text(path, text, "OBJ file")
    return path


def _gltf_uv(uv):
    """glTF TEXCOORD_0 from OBJ/OpenGL UVs: v counts down from the top."""
    return np.column_stack([uv[:, 0], 1.0 - uv[:, 1]])


def export_glb(textured_mesh, path, shading="smooth", crease_angle=30.0, texture_png: bytes | None = None) -> Path:
    """Write a binary glTF 2.0 file (one mesh, one material, the texture embedded as PNG).

    Parameters
    ----------
    textured_mesh : TexturedMesh
    path : str or Path
    shading : {"smooth", "flat"}
    crease_angle : float, degrees in 0..180
        The normals written (``NORMAL``) are the ones ``render`` shades
        with under these options (see the module docstring).
    texture_png : bytes, optional
        ``png_bytes(textured_mesh.texture)``, when the caller has it already.

    Returns
    -------
    Path

    Notes
    -----
    Vertices are split where a vertex has different UVs or normals at
    different corners (glTF attributes are per vertex). Positions, normals
    and UVs are float32, indices uint32. The sampler is linear without mipmaps, with clamp-to-edge wrap,
    so atlas tiles do not bleed into each other. The file passes the Khronos
    glTF validator (``tests/test_export.py``).
    """
    textured = _check(textured_mesh, shading, crease_angle)
    path = check_output_path(path, "GLB file")
    vid, uv, nrm, indices = _corner_table(textured)
    for what, a in (("coordinates", textured.vertices), ("UVs", uv)):
        largest = float(np.abs(a).max())
        if largest > MAX_MODEL_COORDINATE:
            raise TexfuseError(f"`textured_mesh`'s {what} are too large for glTF's float32: the largest is "
                               f"{largest:.3g}")
    position = textured.vertices[vid].astype(np.float32)
    normal = nrm.astype(np.float32)
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)  # unit in float32 too
    texcoord = _gltf_uv(uv).astype(np.float32)
    index = indices.reshape(-1).astype(np.uint32)
    png = png_bytes(textured.texture) if texture_png is None else texture_png

    blobs, views = [], []
    offset = 0
    for data, target in ((position.tobytes(), 34962), (normal.tobytes(), 34962), (texcoord.tobytes(), 34962),
                         (index.tobytes(), 34963), (png, None)):
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        views.append(view)
        pad = (-len(data)) % 4
        blobs.append(data + b"\0" * pad)
        offset += len(data) + pad
    binary = b"".join(blobs)

    gltf = {
        "asset": {"version": "2.0", "generator": "texfuse"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "texfuse"}],
        "meshes": [{"name": "texfuse", "primitives": [{
            "attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "indices": 3, "material": 0,
            "mode": 4}]}],
        "materials": [{"name": MATERIAL, "pbrMetallicRoughness": {
            "baseColorTexture": {"index": 0}, "metallicFactor": 0.0, "roughnessFactor": 1.0}}],
        "textures": [{"sampler": 0, "source": 0}],
        "samplers": [{"magFilter": 9729, "minFilter": 9729, "wrapS": 33071, "wrapT": 33071}],
        "images": [{"bufferView": 4, "mimeType": "image/png"}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": len(position), "type": "VEC3",
             "min": position.min(axis=0).tolist(), "max": position.max(axis=0).tolist()},
            {"bufferView": 1, "componentType": 5126, "count": len(normal), "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": len(texcoord), "type": "VEC2"},
            {"bufferView": 3, "componentType": 5125, "count": len(index), "type": "SCALAR"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": len(binary)}],
    }
    text = json.dumps(gltf, separators=(",", ":")).encode("utf-8")
    text += b" " * ((-len(text)) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    with atomic_path(path, "GLB file") as tmp:
        with open(tmp, "wb") as fh:
            fh.write(struct.pack("<4sII", b"glTF", 2, total))
            fh.write(struct.pack("<I4s", len(text), b"JSON") + text)
            fh.write(struct.pack("<I4s", len(binary), b"BIN\0") + binary)
    return path
