"""Stage 5: charts and their features, against hand-made meshes and a slow reference."""

import numpy as np
import pytest
import trimesh

from naive_mapping import naive_chart_borders, naive_planar_charts
from texfuse import TexfuseError
from texfuse.charts import chart_borders, compute_charts
from texfuse.mesh import Mesh, primitive


def test_cube_has_six_planar_charts():
    charts = compute_charts(primitive("cube", size=2.0))
    assert charts.count == 6
    assert np.allclose(charts.area, 4.0)
    assert np.array_equal(charts.face_count, [2] * 6)
    # normals are the six axis directions, each once
    assert np.allclose(np.sort(charts.normal, axis=0), np.sort(np.vstack([np.eye(3), -np.eye(3)]), axis=0))
    assert np.allclose(np.abs(charts.normal).sum(axis=1), 1.0)
    for n, ext in zip(charts.normal, charts.extents):
        # extent 0 along the normal, 2 along the other two axes
        assert np.allclose(ext, 2.0 * (1 - np.abs(n)))
        assert np.allclose(charts.origin[charts.normal.tolist().index(n.tolist())], n)
    assert np.allclose(charts.elongation, 1.0)
    assert np.allclose(charts.footprint_min, -1.0) and np.allclose(charts.footprint_max, 1.0)
    assert charts.skipped == {"non_finite": 0, "zero_area": 0, "duplicate": 0}


def test_cube_with_split_vertices_welds():
    tm = trimesh.creation.box(extents=(2, 2, 2))
    v = tm.vertices[tm.faces].reshape(-1, 3)  # 36 vertices, none shared (as in STL)
    charts = compute_charts(Mesh(v, np.arange(36).reshape(12, 3)))
    assert charts.count == 6 and np.allclose(charts.area, 4.0)


def test_triangles_mode():
    charts = compute_charts(primitive("cube"), method="triangles")
    assert charts.count == 12 and np.allclose(charts.area, 2.0)
    assert np.array_equal(charts.face_chart, np.arange(12))


def test_frame_is_right_handed_and_principal_axis():
    # a 4 x 1 rectangle, tilted: elongation 4, e1 along the long side
    rot = trimesh.transformations.rotation_matrix(0.7, [1, 2, 3])[:3, :3]
    corners = np.array([[0, 0, 0], [4, 0, 0], [4, 1, 0], [0, 1, 0]], float) @ rot.T + [1, 2, 3]
    mesh = Mesh(corners, [[0, 1, 2], [0, 2, 3]])
    charts = compute_charts(mesh)
    assert charts.count == 1
    assert charts.area[0] == pytest.approx(4.0)
    assert charts.elongation[0] == pytest.approx(4.0)
    assert np.allclose(charts.normal[0], rot @ [0, 0, 1])
    assert abs(charts.e1[0] @ (rot @ [1, 0, 0])) == pytest.approx(1.0)
    assert np.allclose(np.cross(charts.e1[0], charts.e2[0]), charts.normal[0])
    assert np.allclose(charts.origin[0], rot @ [2, 0.5, 0] + [1, 2, 3])
    assert np.allclose(np.sort(np.abs(charts.footprint_max[0])), [0.5, 2.0])
    assert np.allclose(charts.footprint(corners, np.zeros(4, int))[:, 0] ** 2, 4.0)


def test_angle_limits():
    sphere = primitive("sphere", subdivisions=2)
    assert compute_charts(sphere, chart_angle=180).count == 1
    assert compute_charts(sphere, chart_angle=0).count == len(sphere.faces)
    a, b = compute_charts(sphere, chart_angle=20).count, compute_charts(sphere, chart_angle=45).count
    assert a > b > 1


@pytest.mark.parametrize("angle", [10.0, 30.0, 60.0])
@pytest.mark.parametrize("name", ["torus", "cylinder", "noisy"])
def test_planar_matches_naive(name, angle):
    if name == "noisy":
        mesh = primitive("sphere", subdivisions=2)
        rng = np.random.default_rng(1)
        mesh = Mesh(mesh.vertices + rng.normal(0, 0.03, mesh.vertices.shape), mesh.faces)
    else:
        mesh = primitive(name, **({"major_sections": 24, "minor_sections": 12} if name == "torus" else {}))
    charts = compute_charts(mesh, chart_angle=angle)
    expected, count = naive_planar_charts(mesh.vertices, mesh.faces, np.ones(len(mesh.faces), bool), angle)
    assert charts.count == count
    assert np.array_equal(charts.face_chart, expected)
    # features agree with per-chart sums
    for c in range(0, count, max(1, count // 7)):
        f = mesh.faces[expected == c]
        tri = mesh.vertices[f]
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        assert charts.area[c] == pytest.approx(0.5 * np.linalg.norm(cross, axis=1).sum())
        n = cross.sum(axis=0)
        assert np.allclose(charts.normal[c], n / np.linalg.norm(n))
        assert np.allclose(charts.extents[c], np.ptp(tri.reshape(-1, 3), axis=0))
        assert charts.face_count[c] == len(f)
        assert np.all(charts.normal[c] @ (cross / np.linalg.norm(cross, axis=1)[:, None]).T
                      >= np.cos(np.deg2rad(2 * angle)) - 1e-9)


def test_non_manifold_edge_keeps_faces_connected():
    # three faces on one edge (a "book" of three pages), and a face touching only at a vertex
    v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, 0, 2], [1, 0, 2]], float)
    faces = [[0, 1, 2], [1, 0, 3], [0, 1, 4], [1, 5, 6]]
    charts = compute_charts(Mesh(v, faces), chart_angle=180)
    assert charts.face_chart.tolist() == [0, 0, 0, 1]
    expected, count = naive_planar_charts(v, np.array(faces), np.ones(4, bool), 180)
    assert np.array_equal(charts.face_chart, expected)


def test_bad_faces_are_skipped_and_counted():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [np.nan, 0, 0], [1, 1, 0], [0, 0, np.inf]], float)
    faces = np.array([[0, 1, 2],   # good
                      [0, 1, 3],   # collinear: zero area
                      [0, 1, 4],   # NaN vertex
                      [1, 5, 2],   # good, shares an edge with face 0
                      [2, 0, 1],   # duplicate of face 0 (rotated)
                      [0, 2, 1],   # duplicate of face 0 (flipped)
                      [0, 0, 1],   # repeated index: zero area
                      [6, 1, 2]])  # inf vertex
    v_before, f_before = v.copy(), faces.copy()
    mesh = Mesh(v, faces)
    charts = compute_charts(mesh)
    assert charts.skipped == {"non_finite": 2, "zero_area": 2, "duplicate": 2}
    assert charts.skipped_faces == 6
    assert np.array_equal(charts.face_chart, [0, -1, -1, 0, -1, -1, -1, -1])
    assert charts.area[0] == pytest.approx(1.0)
    assert np.array_equal(mesh.vertices, v_before, equal_nan=True) and np.array_equal(mesh.faces, f_before)


def test_empty_and_all_bad():
    empty = compute_charts(Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)))
    assert empty.count == 0 and empty.skipped_faces == 0
    bad = compute_charts(Mesh(np.zeros((3, 3)), [[0, 1, 2]]))
    assert bad.count == 0 and bad.skipped == {"non_finite": 0, "zero_area": 1, "duplicate": 0}


def test_input_not_modified():
    mesh = primitive("torus")
    v, f = mesh.vertices.copy(), mesh.faces.copy()
    compute_charts(mesh)
    assert np.array_equal(mesh.vertices, v) and np.array_equal(mesh.faces, f)


@pytest.mark.parametrize("kwargs, message", [
    ({"method": "quads"}, r"`charts` must be one of planar, triangles, got 'quads'"),
    ({"chart_angle": -1}, r"`chart_angle` must be a finite number in 0\.\.180, got -1"),
    ({"chart_angle": 200}, r"`chart_angle` must be a finite number in 0\.\.180, got 200"),
    ({"chart_angle": "wide"}, r"`chart_angle` must be a finite number in 0\.\.180, got 'wide'")])
def test_bad_parameters(kwargs, message):
    with pytest.raises(TexfuseError, match=message):
        compute_charts(primitive("cube"), **kwargs)


@pytest.mark.parametrize("name", ["cube", "torus", "noisy", "split", "book"])
def test_chart_borders_match_naive(name):
    if name == "noisy":
        mesh = primitive("sphere", subdivisions=2)
        rng = np.random.default_rng(2)
        mesh = Mesh(mesh.vertices + rng.normal(0, 0.05, mesh.vertices.shape), mesh.faces)
    elif name == "split":  # every face on vertices of its own (as in STL): welding finds the edges
        tm = trimesh.creation.box(extents=(2, 2, 2))
        mesh = Mesh(tm.vertices[tm.faces].reshape(-1, 3), np.arange(36).reshape(12, 3))
    elif name == "book":  # three faces on one edge, and a skipped face
        v = np.array([[0, 0, 0], [0, 0, 1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [2, 0, 0]], float)
        mesh = Mesh(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4], [0, 2, 5]])
    else:
        mesh = primitive(name, **({"major_sections": 16, "minor_sections": 8} if name == "torus" else {}))
    charts = compute_charts(mesh, chart_angle=20)
    f, k, g = chart_borders(charts)
    got = set(zip(f.tolist(), k.tolist(), g.tolist()))
    expected = naive_chart_borders(mesh.vertices, mesh.faces, charts.face_chart)
    assert len(got) == len(f)  # no edge twice
    assert got <= expected
    # one partner for every bounding (face, corner); all of them on a two-face edge
    assert {(a, b) for a, b, _ in got} == {(a, b) for a, b, _ in expected}
    if name != "book":
        assert got == expected
    if name == "cube":
        assert len(got) == 24  # 12 edges, from both sides


def _edge_adjacency_reference(welded_faces, valid):
    """The plain numpy adjacency (two stable argsorts), for the kernels' check."""
    n_faces = welded_faces.shape[0]
    ids = np.flatnonzero(valid)
    f = welded_faces[ids]
    a, b = f[:, [0, 1, 2]].ravel(), f[:, [1, 2, 0]].ravel()
    key = np.minimum(a, b) * (int(welded_faces.max(initial=0)) + 1) + np.maximum(a, b)
    order = np.argsort(key, kind="stable")
    key = key[order]
    owner, corner = ids[order // 3], order % 3
    same = np.flatnonzero(key[1:] == key[:-1])
    src, dst = owner[same], owner[same + 1]
    keep = src != dst
    same, src, dst = same[keep], src[keep], dst[keep]
    s = np.concatenate([src, dst])
    order = np.argsort(s, kind="stable")
    nbr_ptr = np.zeros(n_faces + 1, dtype=np.int64)
    np.cumsum(np.bincount(s, minlength=n_faces), out=nbr_ptr[1:])
    return (nbr_ptr, np.concatenate([dst, src])[order],
            np.concatenate([corner[same], corner[same + 1]])[order])


@pytest.mark.parametrize("seed", [0, 1])
def test_edge_adjacency_equals_the_sorting_reference(seed):
    """Non-manifold edges (many faces on few vertices), repeated faces and invalid faces: the same CSR."""
    from texfuse.charts import edge_adjacency

    rng = np.random.default_rng(seed)
    faces = rng.integers(0, 25, (600, 3))
    valid = rng.random(600) < 0.8
    for v in (np.ones(600, bool), valid):
        got, want = edge_adjacency(faces, v), _edge_adjacency_reference(faces, v)
        assert all(g.dtype == np.int64 and np.array_equal(g, w) for g, w in zip(got, want))


def test_repeated_faces_are_the_later_copies():
    """Faces with the same welded vertex triple as an earlier valid face (any order) are skipped, the
    first kept, as a sort of the sorted triples finds them; a fan around one vertex stays cheap."""
    from texfuse.geometry import group_rows

    rng = np.random.default_rng(2)
    vertices = rng.normal(size=(12, 3))
    faces = rng.integers(0, 12, (800, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    charts = compute_charts(Mesh(vertices, faces), "triangles")
    first = np.zeros(len(faces), bool)
    first[group_rows(np.sort(faces, axis=1))[1]] = True
    assert charts.skipped["duplicate"] == (~first).sum() > 100
    assert np.array_equal(charts.face_chart >= 0, first)
    n = 200_000  # a fan: every face and edge on vertex 0
    angle = np.linspace(0, 2 * np.pi, n, endpoint=False)
    fan = np.vstack([[0.0, 0.0, 1.0], np.stack([np.cos(angle), np.sin(angle), np.zeros(n)], axis=1)])
    tri = np.stack([np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n], axis=1)
    charts = compute_charts(Mesh(fan, tri), "planar", 90.0)
    assert charts.skipped_faces == 0 and charts.face_count.sum() == n


def test_face_geometry_equals_numpy_reference():
    """The kernel's corners, cross products, areas and masks are numpy's, bit for bit, on odd input too."""
    from texfuse.geometry import face_geometry

    rng = np.random.default_rng(0)
    vertices = rng.normal(size=(500, 3)) * rng.choice([1e-3, 1.0, 1e3, 1e200], size=(500, 3))
    vertices[rng.integers(0, 500, 10)] = np.nan
    vertices[rng.integers(0, 500, 10), 1] = np.inf
    vertices[1] = vertices[0] + 1e-9
    faces = rng.integers(0, 500, (4000, 3))
    faces[:50, 1] = faces[:50, 0]
    faces[50:100] = [0, 1, 2]
    with np.errstate(invalid="ignore", over="ignore"):
        corners = vertices[faces]
        non_finite = ~np.all(np.isfinite(corners), axis=(1, 2))
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        cross[non_finite] = 0.0
        twice = np.linalg.norm(cross, axis=1)
        edges = corners - np.roll(corners, 1, axis=1)
        longest2 = np.max(np.einsum("fij,fij->fi", edges, edges), axis=1)
        longest2[non_finite] = 0.0
    zero_area = ~non_finite & ((twice == 0.0) | (twice <= 1e-12 * longest2))
    want = (corners, cross, 0.5 * twice, non_finite, zero_area)
    got = face_geometry(vertices, faces)
    assert non_finite.any() and zero_area.any() and (~non_finite & ~zero_area).any()
    assert all(g.dtype == w.dtype and g.shape == w.shape and (g.view(np.uint8) == w.view(np.uint8)).all()
               for g, w in zip(got, want))


def test_footprint_equals_einsum_reference():
    """The footprint kernel gives numpy's dot products bit for bit."""
    charts = compute_charts(primitive("sphere", subdivisions=3), chart_angle=20)
    rng = np.random.default_rng(4)
    points = rng.normal(size=(3000, 3)) * 10
    chart = rng.integers(0, charts.count, 3000)
    d = points - charts.origin[chart]
    want = np.stack([np.einsum("ij,ij->i", d, charts.e1[chart]), np.einsum("ij,ij->i", d, charts.e2[chart])], axis=1)
    got = charts.footprint(points, chart)
    assert got.shape == want.shape and (got.view(np.uint8) == want.view(np.uint8)).all()
