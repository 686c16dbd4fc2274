"""Meshes: ``Mesh`` (geometry, maybe UVs), ``TexturedMesh`` (per-corner UVs + one texture).

Conventions (SPEC section 9): faces are counter-clockwise seen from the front;
UVs are per face corner, shape (F, 3, 2), origin at the bottom-left of the
texture as in OBJ and OpenGL.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import TexfuseError


def _array(value, dtype, name) -> np.ndarray:
    try:
        return np.ascontiguousarray(value, dtype=dtype)
    except (TypeError, ValueError):
        raise TexfuseError(f"`{name}` must be an array of numbers, got a {type(value).__name__}") from None


def _as_vertices(vertices, name="vertices") -> np.ndarray:
    v = _array(vertices, np.float64, name)
    if v.ndim != 2 or v.shape[1] != 3:
        raise TexfuseError(f"`{name}` must have shape (V, 3), got {v.shape}")
    return v


def _as_faces(faces, n_vertices: int, name="faces") -> np.ndarray:
    f = np.asarray(faces)
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3:
        raise TexfuseError(f"`{name}` must have shape (F, 3), got {f.shape}")
    if not np.issubdtype(f.dtype, np.integer):
        if f.dtype.kind not in "fb" or not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise TexfuseError(f"`{name}` must hold integer vertex indices")
        if f.size and np.abs(f).max() >= 2.0 ** 62:
            raise TexfuseError(f"`{name}` index out of range: there are {n_vertices} vertices")
    f = np.ascontiguousarray(f, dtype=np.int64)
    if f.size and (f.min() < 0 or f.max() >= n_vertices):
        raise TexfuseError(
            f"`{name}` index out of range: indices span {f.min()}..{f.max()} but there are {n_vertices} vertices")
    return f


def _as_uvs(uvs, n_faces: int, name="uvs") -> np.ndarray:
    uv = _array(uvs, np.float64, name)
    if uv.shape != (n_faces, 3, 2):
        raise TexfuseError(f"`{name}` (shape {uv.shape}) must have shape (F, 3, 2) = ({n_faces}, 3, 2)")
    return uv


def _as_normals(normals, n_faces: int, name="normals") -> np.ndarray:
    n = _array(normals, np.float64, name)
    if n.shape != (n_faces, 3, 3):
        raise TexfuseError(f"`{name}` (shape {n.shape}) must have shape (F, 3, 3) = ({n_faces}, 3, 3)")
    return n


def _as_texture(texture, name="texture") -> np.ndarray:
    """(h, w, 3) uint8: gray repeated, alpha dropped, uint16 divided by 257, other types rounded and clipped."""
    t = np.asarray(texture)
    if t.ndim == 2:
        t = np.repeat(t[:, :, None], 3, axis=2)
    if t.ndim != 3 or t.shape[2] not in (3, 4) or t.shape[0] < 1 or t.shape[1] < 1:
        raise TexfuseError(f"`{name}` must have shape (h, w, 3), got {t.shape}")
    if t.dtype == np.uint16:  # 16-bit colour: 65535 -> 255, as images are read (SPEC section 0)
        t = np.rint(t[:, :, :3] / 257.0).astype(np.uint8)
    elif t.dtype != np.uint8:
        if t.dtype.kind not in "biuf":
            raise TexfuseError(f"`{name}` must hold numbers, got dtype {t.dtype}")
        with np.errstate(invalid="ignore"):
            t = np.clip(np.rint(np.nan_to_num(t[:, :, :3].astype(np.float64))), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(t[:, :, :3])


def checked_arrays(mesh, what: str = "`textured_mesh`", need_uvs: bool = True) -> dict:
    """The arrays of a Mesh or TexturedMesh, checked again as when it was made.

    The fields of a mesh can be changed after it was made (``tm.faces[0, 0] = 10**9``,
    ``tm.vertices = tm.vertices[:, :2]``); every function that hands them to a
    kernel calls this first, so a changed mesh is a TexfuseError, never a crash.

    Returns
    -------
    dict
        ``vertices (V, 3) float64``, ``faces (F, 3) int64`` (indices in range),
        ``uvs (F, 3, 2) float64`` (None when absent and not ``need_uvs``),
        ``texture (h, w, 3) uint8`` (likewise), ``normals (F, 3, 3) float64`` or None.
        C-contiguous; the mesh's own arrays when they already are.
    """
    for name in ("vertices", "faces") + (("uvs", "texture") if need_uvs else ()):
        if getattr(mesh, name, None) is None:
            raise TexfuseError(f"{what} has no {name}: render needs a TexturedMesh (see texfuse.map_texture)")
    out = {"vertices": _as_vertices(mesh.vertices, what.strip("`") + ".vertices")}
    out["faces"] = _as_faces(mesh.faces, len(out["vertices"]), what.strip("`") + ".faces")
    n = len(out["faces"])
    uvs, texture, normals = (getattr(mesh, k, None) for k in ("uvs", "texture", "normals"))
    out["uvs"] = None if uvs is None else _as_uvs(uvs, n, what.strip("`") + ".uvs")
    out["texture"] = None if texture is None else _as_texture(texture, what.strip("`") + ".texture")
    out["normals"] = None if normals is None else _as_normals(normals, n, what.strip("`") + ".normals")
    return out


@dataclass(eq=False)  # arrays inside: compare fields yourself
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64, counter-clockwise seen from the front
    uvs : (F, 3, 2) float64 or None
        The file's own per-corner UVs, when it had them.
    texture : (h, w, 3) uint8 or None
        The file's own texture image, when it had one (uint16 is divided by 257).
    name : str
    normals : (F, 3, 3) float64 or None
        The file's own per-corner normals (OBJ ``vn``, glTF ``NORMAL``), when it had them.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    texture: np.ndarray | None = None
    name: str = ""
    normals: np.ndarray | None = None

    def __post_init__(self):
        self.vertices = _as_vertices(self.vertices)
        self.faces = _as_faces(self.faces, len(self.vertices))
        if self.uvs is not None:
            self.uvs = _as_uvs(self.uvs, len(self.faces))
        if self.texture is not None:
            self.texture = _as_texture(self.texture)
        if self.normals is not None:
            self.normals = _as_normals(self.normals, len(self.faces))


@dataclass(eq=False)  # arrays inside: compare fields yourself
class TexturedMesh:
    """A mesh with per-corner UVs and one texture (the atlas).

    Attributes
    ----------
    vertices : (V, 3) float64
    faces : (F, 3) int64
    uvs : (F, 3, 2) float64, origin at the bottom-left of ``texture``
    texture : (h, w, 3) uint8
        Gray is repeated, alpha dropped, uint16 divided by 257 and rounded.
    normals : (F, 3, 3) float64 or None
        Per-corner normals of the mesh's own (a file's ``vn`` / ``NORMAL``).
        When present, smooth shading and the exports use them instead of
        the normals computed with the crease angle.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray
    texture: np.ndarray
    normals: np.ndarray | None = None

    def __post_init__(self):
        self.vertices = _as_vertices(self.vertices)
        self.faces = _as_faces(self.faces, len(self.vertices))
        self.uvs = _as_uvs(self.uvs, len(self.faces))
        self.texture = _as_texture(self.texture)
        if self.normals is not None:
            self.normals = _as_normals(self.normals, len(self.faces))


# ---------------------------------------------------------------------------
# loading

#: file suffixes ``load_mesh`` reads (through trimesh)
MESH_FORMATS = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def load_mesh(path) -> Mesh:
    """Read a triangle mesh from an OBJ, PLY, STL, OFF or GLB file (through trimesh).

    Quads and polygons are triangulated (by trimesh, as fans); the file's own
    per-corner UVs and its texture image are kept when present. The faces are
    taken as they are in the file (``process=False``): nothing is merged or
    dropped here, so degenerate faces, duplicate faces and non-finite vertices
    reach the chart stage, which skips and counts them (SPEC stage 5). A GLB
    or glTF scene with several meshes is flattened into one, transforms applied.

    Parameters
    ----------
    path : str or Path
        The mesh file.

    Returns
    -------
    Mesh
        ``vertices (V, 3) float64``, ``faces (F, 3) int64``, ``uvs (F, 3, 2)``
        or None, ``texture (h, w, 3) uint8`` or None, ``name`` the file stem.

    Raises
    ------
    TexfuseError
        A missing file, an unknown suffix, a file trimesh cannot read, a point cloud, a mesh
        with no faces, or face indices out of range.

    Examples
    --------
    >>> import trimesh  # doctest: +SKIP
    >>> trimesh.creation.icosphere(subdivisions=2).export("ball.ply")  # doctest: +SKIP
    >>> load_mesh("ball.ply").faces.shape  # doctest: +SKIP
    (320, 3)
    """
    from pathlib import Path

    import trimesh

    path = Path(path)
    if not path.exists():
        raise TexfuseError(f"mesh '{path}' does not exist")
    if path.is_dir():
        raise TexfuseError(f"mesh '{path}' is a folder, not a file")
    suffix = path.suffix.lower()
    if suffix not in MESH_FORMATS:
        raise TexfuseError(f"mesh '{path}': unknown format '{path.suffix}' (use {', '.join(MESH_FORMATS)})")
    if suffix in (".glb", ".gltf"):
        return _load_gltf(path)
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise TexfuseError(f"mesh '{path}': cannot read it ({type(exc).__name__}: {exc})".splitlines()[0]) from None
    if isinstance(loaded, trimesh.Scene):
        meshes = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)] if loaded.geometry else []
        if not meshes:
            raise TexfuseError(f"mesh '{path}': no triangle faces in the file")
        loaded = meshes[0] if len(meshes) == 1 else trimesh.util.concatenate(meshes)
    if isinstance(loaded, trimesh.PointCloud) or not isinstance(loaded, trimesh.Trimesh):
        raise TexfuseError(f"mesh '{path}': a point cloud, not a mesh (it has no faces)")
    faces = np.asarray(loaded.faces)
    if faces.size == 0 or len(loaded.vertices) == 0:
        raise TexfuseError(f"mesh '{path}': no faces")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise TexfuseError(f"mesh '{path}': face index out of range (0..{len(vertices) - 1})")
    uvs, texture = _trimesh_uvs_texture(loaded, faces)
    normals = None
    if "vertex_normals" in loaded._cache:  # the file's own normals (OBJ vn); trimesh split vertices by them
        vn = np.asarray(loaded._cache["vertex_normals"], dtype=np.float64)
        if vn.shape == vertices.shape:
            normals = vn[faces]
    return Mesh(vertices, faces, uvs=uvs, texture=texture, name=path.stem, normals=normals)


def _trimesh_uvs_texture(tm, faces):
    """Per-corner UVs and the texture image of a trimesh, each or both None."""
    visual = getattr(tm, "visual", None)
    uv = getattr(visual, "uv", None)
    uvs = None
    if uv is not None and len(uv) == len(tm.vertices):
        uv = np.asarray(uv, dtype=np.float64)[:, :2]
        if np.all(np.isfinite(uv)):
            uvs = uv[faces]
    texture = None
    material = getattr(visual, "material", None)
    image = getattr(material, "baseColorTexture", None) or getattr(material, "image", None)
    if image is not None:
        texture = np.asarray(image.convert("RGB"))
    return uvs, texture


# ---------------------------------------------------------------------------
# glTF 2.0 (.gltf, .glb): read here, so that UVs of primitives without a material,
# the normals and the base-colour texture are kept, and compression is named

#: compression extensions texfuse cannot decode -> the decoder that can
COMPRESSIONS = {
    "KHR_draco_mesh_compression": "Draco (the DracoPy package, or gltf-transform's "
                                  "`gltf-transform copy IN OUT` from @gltf-transform/cli)",
    "EXT_meshopt_compression": "meshoptimizer (the meshoptimizer package / gltfpack, or "
                               "`gltf-transform copy IN OUT` from @gltf-transform/cli)",
    "KHR_meshopt_compression": "meshoptimizer (the meshoptimizer package / gltfpack, or "
                               "`gltf-transform copy IN OUT` from @gltf-transform/cli)",
}
_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16, 5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def _gltf_parts(path):
    """The JSON document and a function giving buffer i's bytes, from a .glb or a .gltf."""
    import base64
    import json
    import struct

    data = path.read_bytes()
    chunks = {}
    if data[:4] == b"glTF":
        if len(data) < 20:
            raise TexfuseError(f"mesh '{path}': a truncated GLB file")
        offset = 12
        while offset + 8 <= len(data):
            length, kind = struct.unpack_from("<I4s", data, offset)
            chunks.setdefault(kind, data[offset + 8:offset + 8 + length])
            offset += 8 + length
        text = chunks.get(b"JSON", b"")
    else:
        text = data
    try:
        doc = json.loads(text)
        if not isinstance(doc, dict):
            raise ValueError("not a JSON object")
    except (ValueError, UnicodeDecodeError) as exc:
        raise TexfuseError(f"mesh '{path}': not a readable glTF file ({exc})".splitlines()[0]) from None

    def buffer(i):
        spec = doc["buffers"][i]
        uri = spec.get("uri")
        if uri is None:  # the GLB's own binary chunk
            return chunks.get(b"BIN\0", b"")
        if uri.startswith("data:"):
            return base64.b64decode(uri.split(",", 1)[1])
        from urllib.parse import unquote

        target = (path.parent / unquote(uri)).resolve()
        if path.parent.resolve() not in target.parents:  # no reading outside the model's folder
            raise TexfuseError(f"mesh '{path}': buffer '{uri}' is outside the model's folder")
        if not target.is_file():
            raise TexfuseError(f"mesh '{path}': its buffer file '{uri}' does not exist")
        return target.read_bytes()

    return doc, buffer


def _gltf_accessor(doc, buffer, index, cache):
    """Accessor ``index`` as a (count, width) float64 array (normalised integers scaled, sparse applied)."""
    a = doc["accessors"][index]
    dtype = np.dtype(_COMPONENTS[a["componentType"]])
    width, count = _WIDTH[a["type"]], int(a["count"])
    if "bufferView" in a:
        view = doc["bufferViews"][a["bufferView"]]
        raw = cache.setdefault(view["buffer"], buffer(view["buffer"]))
        start = int(view.get("byteOffset", 0)) + int(a.get("byteOffset", 0))
        elem = dtype.itemsize * width
        stride = int(view.get("byteStride", 0)) or elem
        end = start + stride * (count - 1) + elem if count else start
        if end > len(raw) or end > int(view.get("byteOffset", 0)) + int(view["byteLength"]):
            raise ValueError(f"accessor {index} runs past its buffer")
        rows = np.lib.stride_tricks.as_strided(np.frombuffer(raw, np.uint8, end - start, start), (count, elem),
                                               (stride, 1), writeable=False)
        out = np.ascontiguousarray(rows).view(dtype).reshape(count, width).astype(np.float64)
    else:
        out = np.zeros((count, width))
    if a.get("normalized") and dtype.kind in "iu":
        info = np.iinfo(dtype)
        out = np.maximum(out / info.max, -1.0)
    sparse = a.get("sparse")
    if sparse:
        n = int(sparse["count"])
        iv = doc["bufferViews"][sparse["indices"]["bufferView"]]
        ib = cache.setdefault(iv["buffer"], buffer(iv["buffer"]))
        idt = np.dtype(_COMPONENTS[sparse["indices"]["componentType"]])
        istart = int(iv.get("byteOffset", 0)) + int(sparse["indices"].get("byteOffset", 0))
        idx = np.frombuffer(ib, idt, n, istart).astype(np.int64)
        vv = doc["bufferViews"][sparse["values"]["bufferView"]]
        vb = cache.setdefault(vv["buffer"], buffer(vv["buffer"]))
        vstart = int(vv.get("byteOffset", 0)) + int(sparse["values"].get("byteOffset", 0))
        values = np.frombuffer(vb, dtype, n * width, vstart).reshape(n, width).astype(np.float64)
        if a.get("normalized") and dtype.kind in "iu":
            values = np.maximum(values / np.iinfo(dtype).max, -1.0)
        out[idx] = values
    return out


def _node_matrix(node) -> np.ndarray:
    """The local transform of a glTF node: ``matrix`` (column-major) or translation x rotation x scale."""
    if "matrix" in node:
        return np.array(node["matrix"], dtype=np.float64).reshape(4, 4).T
    x, y, z, w = node.get("rotation", (0.0, 0.0, 0.0, 1.0))
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * np.array(node.get("scale", (1.0, 1.0, 1.0)), dtype=np.float64)
    m[:3, 3] = node.get("translation", (0.0, 0.0, 0.0))
    return m


def _gltf_image(doc, buffer, cache, material_index, path):
    """The base-colour image of a material as (h, w, 3) uint8, or None."""
    import io

    from PIL import Image

    try:
        info = doc["materials"][material_index]["pbrMetallicRoughness"]["baseColorTexture"]
        image = doc["images"][doc["textures"][info["index"]]["source"]]
    except (KeyError, IndexError, TypeError):
        return None
    if "bufferView" in image:
        view = doc["bufferViews"][image["bufferView"]]
        raw = cache.setdefault(view["buffer"], buffer(view["buffer"]))
        start = int(view.get("byteOffset", 0))
        data = raw[start:start + int(view["byteLength"])]
    elif "uri" in image:
        uri = image["uri"]
        if uri.startswith("data:"):
            import base64

            data = base64.b64decode(uri.split(",", 1)[1])
        else:
            from urllib.parse import unquote

            target = (path.parent / unquote(uri)).resolve()
            if path.parent.resolve() not in target.parents or not target.is_file():
                return None
            data = target.read_bytes()
    else:
        return None
    try:
        with Image.open(io.BytesIO(data)) as im:
            return _as_texture(np.asarray(im.convert("RGB")))
    except Exception:  # an unreadable image: the mesh loads without it
        return None


def _load_gltf(path) -> "Mesh":
    """A glTF 2.0 scene as one Mesh: every triangle primitive, node transforms applied (see ``load_mesh``)."""
    import logging

    log = logging.getLogger("texfuse")
    doc, buffer = _gltf_parts(path)
    used = set(doc.get("extensionsUsed", [])) | set(doc.get("extensionsRequired", []))
    for mesh in doc.get("meshes", []):
        for prim in mesh.get("primitives", []):
            used |= set(prim.get("extensions", {}))
    for view in doc.get("bufferViews", []):
        used |= set(view.get("extensions", {}))
    for ext, decoder in COMPRESSIONS.items():
        if ext in used:
            raise TexfuseError(f"mesh '{path}' is compressed with {ext}, which texfuse cannot decode: "
                               f"decompress it with {decoder}")
    # the meshes to read, with their world transforms
    todo = []
    scenes = doc.get("scenes") or []
    if scenes:
        stack = [(n, np.eye(4)) for n in scenes[int(doc.get("scene", 0))].get("nodes", [])]
        seen = set()
        while stack:
            n, parent = stack.pop(0)
            if n in seen:  # a node graph must be a tree; ignore cycles
                continue
            seen.add(n)
            node = doc["nodes"][n]
            world = parent @ _node_matrix(node)
            if "mesh" in node:
                todo.append((node["mesh"], world))
            stack.extend((c, world) for c in node.get("children", []))
    else:
        todo = [(i, np.eye(4)) for i in range(len(doc.get("meshes", [])))]
    cache, parts = {}, []
    try:
        for mesh_index, world in todo:
            for prim in doc["meshes"][mesh_index].get("primitives", []):
                mode = prim.get("mode", 4)
                attrs = prim.get("attributes", {})
                if mode not in (4, 5, 6) or "POSITION" not in attrs:
                    continue  # points and lines have no faces
                pos = _gltf_accessor(doc, buffer, attrs["POSITION"], cache)[:, :3]
                if "indices" in prim:
                    idx = _gltf_accessor(doc, buffer, prim["indices"], cache)[:, 0].astype(np.int64)
                else:
                    idx = np.arange(len(pos), dtype=np.int64)
                if mode == 4:
                    tri = idx[:len(idx) // 3 * 3].reshape(-1, 3)
                elif mode == 5:  # strip: every other triangle turned round
                    k = np.arange(max(len(idx) - 2, 0))
                    tri = np.stack([idx[k], idx[k + 1 + k % 2], idx[k + 2 - k % 2]], axis=1)
                else:  # fan
                    k = np.arange(1, max(len(idx) - 1, 1))
                    tri = np.stack([np.full(len(k), idx[0]), idx[k], idx[k + 1]], axis=1) if len(idx) >= 3 \
                        else np.zeros((0, 3), np.int64)
                if tri.size and (tri.min() < 0 or tri.max() >= len(pos)):
                    raise TexfuseError(f"mesh '{path}': face index out of range (0..{len(pos) - 1})")
                linear = world[:3, :3]
                pos = pos @ linear.T + world[:3, 3]
                if np.linalg.det(linear) < 0:  # a mirroring transform turns the faces' winding round
                    tri = tri[:, ::-1]
                normal = uv = None
                if "NORMAL" in attrs:
                    with np.errstate(all="ignore"):
                        normal = _gltf_accessor(doc, buffer, attrs["NORMAL"], cache)[:, :3] @ np.linalg.inv(linear)
                if "TEXCOORD_0" in attrs:
                    t = _gltf_accessor(doc, buffer, attrs["TEXCOORD_0"], cache)[:, :2]
                    uv = np.column_stack([t[:, 0], 1.0 - t[:, 1]])  # glTF's v runs down; ours up
                texture = _gltf_image(doc, buffer, cache, prim["material"], path) if "material" in prim else None
                parts.append((pos, tri, normal, uv, texture))
    except TexfuseError:
        raise
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise TexfuseError(f"mesh '{path}': a broken glTF file ({type(exc).__name__}: {exc})".splitlines()[0]) \
            from None
    parts = [p for p in parts if len(p[1])]
    if not parts:
        raise TexfuseError(f"mesh '{path}': no triangle faces in the file")
    offsets = np.cumsum([0] + [len(p[0]) for p in parts])
    vertices = np.concatenate([p[0] for p in parts])
    faces = np.concatenate([p[1] + o for p, o in zip(parts, offsets)])
    uvs = normals = texture = None
    if all(p[3] is not None for p in parts):
        uvs = np.concatenate([p[3][p[1]] for p in parts])
        if not np.all(np.isfinite(uvs)):
            uvs = None
    elif any(p[3] is not None for p in parts):
        log.warning("mesh %s: some primitives have no TEXCOORD_0; its UVs are not used", path)
    if all(p[2] is not None for p in parts):
        normals = np.concatenate([p[2][p[1]] for p in parts])
    textures = [p[4] for p in parts if p[4] is not None]
    if textures:
        texture = textures[0]
        if any(t.shape != texture.shape or not np.array_equal(t, texture) for t in textures[1:]):
            log.warning("mesh %s: several base-colour textures; only the first is used", path)
    return Mesh(vertices, faces, uvs=uvs, texture=texture, name=path.stem, normals=normals)


# ---------------------------------------------------------------------------
# built-in primitives

def _grid(nu: int, nv: int):
    """Faces (2 nu nv, 3) of an (nv + 1) x (nu + 1) vertex grid, counter-clockwise in (u, v)."""
    i, j = np.meshgrid(np.arange(nv), np.arange(nu), indexing="ij")
    a = (i * (nu + 1) + j).ravel()
    b, c, d = a + 1, a + nu + 2, a + nu + 1
    return np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)


def _plane(size=2.0, segments=1):
    """A square in z = 0, side ``size``, ``segments`` x ``segments`` quads, normal +z, with UVs 0..1."""
    n = int(segments)
    t = np.linspace(0.0, 1.0, n + 1)
    u, v = np.meshgrid(t, t)
    uv = np.stack([u.ravel(), v.ravel()], 1)
    vertices = np.column_stack([(uv - 0.5) * float(size), np.zeros(len(uv))])
    faces = _grid(n, n)
    return vertices, faces, uv[faces]


def _torus(major_radius, minor_radius, major_sections, minor_sections):
    """A torus around z, made as ``trimesh.creation.torus`` makes it, without importing trimesh.

    The same vertices, bit for bit, in the same order, and the same faces
    (``tests/test_mesh.py`` compares them): vertex ``i * N + j`` is at angle
    ``2 pi i / M`` around z and ``2 pi j / N`` around the tube, and each
    (i, j) cell is two triangles. Importing trimesh would cost the demo's
    start-up 0.3-0.4 s.
    """
    M, N = int(major_sections), int(minor_sections)
    phi = np.linspace(0, 2 * np.pi, N + 1)[:N]
    radius = minor_radius * np.cos(phi) + major_radius
    height = minor_radius * np.sin(phi)
    theta = np.linspace(0, 2 * np.pi, M + 1)[:M]
    vertices = np.column_stack([(np.cos(theta)[:, None] * radius).ravel(),
                                (np.sin(theta)[:, None] * radius).ravel(), np.tile(height, M)])
    i, j = np.arange(M)[:, None], np.arange(N)[None, :]
    a, a1 = i * N + j, i * N + (j + 1) % N  # this ring, and the next point around the tube
    b, b1 = (i + 1) % M * N + j, (i + 1) % M * N + (j + 1) % N  # the same on the next ring
    faces = np.stack([np.stack([a, b, a1], -1), np.stack([a1, b, b1], -1)], 2).reshape(-1, 3)
    return vertices, faces.astype(np.int64)


#: a primitive with more faces than this is refused (about 2 GB of mesh arrays)
MAX_PRIMITIVE_FACES = 20_000_000


def primitive(name: str, **size) -> Mesh:
    """A built-in mesh: ``sphere``, ``torus``, ``cube``, ``plane``, ``cylinder``.

    All are centred on the origin, outward-facing (counter-clockwise seen from
    outside) and closed except the plane. Only the plane has UVs (0..1 over
    the square); the others get theirs from ``map_texture``.

    Parameters
    ----------
    name : str
        One of ``"sphere"``, ``"torus"``, ``"cube"``, ``"plane"``, ``"cylinder"``.
    **size
        sphere: ``radius=1.0, subdivisions=3`` (icosphere, 20 * 4**subdivisions faces);
        torus: ``major_radius=1.0, minor_radius=0.35, major_sections=64, minor_sections=32``;
        cube: ``size=2.0`` (edge length; 12 faces);
        plane: ``size=2.0, segments=1`` (in z = 0, normal +z);
        cylinder: ``radius=1.0, height=2.0, sections=32`` (axis z).

    Returns
    -------
    Mesh

    Examples
    --------
    >>> primitive("cube").faces.shape
    (12, 3)
    >>> primitive("sphere", subdivisions=1).faces.shape
    (80, 3)
    """
    defaults = {
        "sphere": {"radius": 1.0, "subdivisions": 3},
        "torus": {"major_radius": 1.0, "minor_radius": 0.35, "major_sections": 64, "minor_sections": 32},
        "cube": {"size": 2.0},
        "plane": {"size": 2.0, "segments": 1},
        "cylinder": {"radius": 1.0, "height": 2.0, "sections": 32},
    }
    if name not in defaults:
        raise TexfuseError(f"`primitive` name '{name}' is unknown (use {', '.join(defaults)})")
    unknown = sorted(set(size) - set(defaults[name]))
    if unknown:
        raise TexfuseError(f"`primitive` '{name}' has no size parameter {', '.join(unknown)} "
                           f"(it takes {', '.join(defaults[name])})")
    p = {**defaults[name], **size}
    for key, value in p.items():
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            raise TexfuseError(f"`{key}` of primitive '{name}' must be a number, got {value!r}")
        integer = key in ("subdivisions", "major_sections", "minor_sections", "segments", "sections")
        low = (0 if key == "subdivisions" else 3 if "sections" in key else 1) if integer else 0.0
        if not np.isfinite(value) or value < low or (not integer and value == 0) or (integer and value != int(value)):
            raise TexfuseError(f"`{key}` of primitive '{name}' must be {'an integer >= ' + str(low) if integer else 'a positive number'}, got {value!r}")
    if name == "sphere" and p["subdivisions"] > 8:
        raise TexfuseError(f"`subdivisions` of primitive 'sphere' must be at most 8, got {p['subdivisions']}")
    faces = {"sphere": lambda: 20 * 4 ** int(p["subdivisions"]),
             "torus": lambda: 2 * int(p["major_sections"]) * int(p["minor_sections"]),
             "cylinder": lambda: 4 * int(p["sections"]),
             "plane": lambda: 2 * int(p["segments"]) ** 2, "cube": lambda: 12}[name]()
    if faces > MAX_PRIMITIVE_FACES:
        sizes = ", ".join(f"{k}={v}" for k, v in size.items())
        raise TexfuseError(f"primitive '{name}' with {sizes} would have {faces} faces, more than "
                           f"{MAX_PRIMITIVE_FACES}; use smaller sizes")
    if name == "torus":
        vertices, faces = _torus(float(p["major_radius"]), float(p["minor_radius"]),
                                 p["major_sections"], p["minor_sections"])
        return Mesh(vertices, faces, name=name)
    if name == "plane":
        vertices, faces, uvs = _plane(p["size"], int(p["segments"]))
        return Mesh(vertices, faces, uvs=uvs, name="plane")
    import trimesh.creation as creation

    if name == "sphere":
        tm = creation.icosphere(subdivisions=int(p["subdivisions"]), radius=float(p["radius"]))
    elif name == "cube":
        tm = creation.box(extents=(float(p["size"]),) * 3)
    else:
        tm = creation.cylinder(radius=float(p["radius"]), height=float(p["height"]), sections=int(p["sections"]))
    return Mesh(np.asarray(tm.vertices, dtype=np.float64), np.asarray(tm.faces), name=name)
