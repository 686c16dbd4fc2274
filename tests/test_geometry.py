"""texfuse.geometry: the usable-face check, corner normals against the reference, the vector check."""

import numpy as np
import pytest

import naive_raster as nr
from texfuse import TexfuseError
from texfuse.geometry import check_vector, corner_normals, face_normals, smooth_normals, usable_faces, weld


def test_usable_faces_hand_worked():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [np.nan, 0, 0], [0, 1, 0]])
    f = np.array([[0, 1, 2],   # ok
                  [0, 1, 3],   # collinear: zero area
                  [0, 1, 4],   # NaN corner
                  [2, 0, 1],   # the first face again, turned
                  [0, 1, 5],   # the first face again: vertex 5 welds with vertex 2
                  [1, 3, 2]])  # ok
    ok, counts = usable_faces(v, f)
    assert ok.tolist() == [True, False, False, False, False, True]
    assert counts == {"non_finite": 1, "zero_area": 1, "duplicate": 2}


def test_usable_faces_of_a_mesh_with_none():
    v = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [3, 3, 3.0]])
    ok, counts = usable_faces(v, [[0, 1, 2], [1, 2, 3]])
    assert not ok.any() and counts["zero_area"] == 2


def test_usable_faces_checks_its_input():
    with pytest.raises(TexfuseError, match="out of range"):
        usable_faces(np.zeros((3, 3)), [[0, 1, 3]])
    with pytest.raises(TexfuseError, match=r"\(V, 3\)"):
        usable_faces(np.zeros((3, 2)), [[0, 1, 2]])


@pytest.mark.parametrize("crease", [0.0, 10.0, 30.0, 60.0, 179.0, 180.0])
def test_corner_normals_match_the_reference(crease):
    rng = np.random.default_rng(3)
    v = np.round(rng.normal(size=(40, 3)), 1)
    v = np.concatenate([v, v[:15]])  # duplicated positions weld
    f = rng.integers(0, 55, size=(120, 3))
    got, ok = corner_normals(v, f, "smooth", crease)
    ref = nr.naive_corner_normals(v, f, crease)
    assert np.allclose(got[ok], ref[ok], atol=1e-12)
    assert np.all(got[~ok] == 0)
    if crease >= 180:
        return  # rows are then the vertices (test_crease_180_is_the_plain_average_exactly)
    # corners at a crease (rows after the vertex rows) share a row exactly where their normals are equal
    cross, face_n, face_ok, _ = face_normals(v, f)
    normals, index = smooth_normals(v, f, cross, face_n, face_ok, crease)
    position = weld(v)[0][f][face_ok].ravel()
    rows = index[face_ok].ravel()
    position, rows = position[rows >= len(v)], rows[rows >= len(v)]
    assert len(rows) > 0
    for g in np.unique(position):
        here = rows[position == g]
        assert len(np.unique(here)) == len(np.unique(normals[here], axis=0))


def test_crease_180_is_the_plain_average_exactly():
    rng = np.random.default_rng(4)
    v = rng.normal(size=(30, 3))
    f = rng.integers(0, 30, size=(80, 3))
    cross, face_n, ok, _ = face_normals(v, f)
    plain, index = smooth_normals(v, f, cross, face_n, ok, 180.0)
    assert index is f and plain.shape == (30, 3)
    _, ref = nr.naive_normals(v, f)
    assert np.allclose(plain, ref)
    group, _ = weld(v)
    assert np.array_equal(plain, plain[np.unique(group, return_index=True)[1]][group])


def test_check_vector():
    assert check_vector([1, 2, 3], "x").tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(TexfuseError, match=r"camera `eye` must be 3 finite numbers, got \[1\.0, nan, 0\.0\]"):
        check_vector(np.array([1.0, np.nan, 0.0]), "camera `eye`")
    with pytest.raises(TexfuseError, match="must be 2 numbers, got 'ab'"):
        check_vector("ab", "`p`", 2)


def test_a_mesh_without_creases_keeps_the_vertex_rows():
    import trimesh

    s = trimesh.creation.icosphere(subdivisions=3)
    v, f = np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64)
    cross, face_n, ok, _ = face_normals(v, f)
    normals, index = smooth_normals(v, f, cross, face_n, ok, 30.0)
    plain, _ = smooth_normals(v, f, cross, face_n, ok, 180.0)
    assert index is f and np.array_equal(normals, plain)
    box = trimesh.creation.box()
    v, f = np.asarray(box.vertices), np.asarray(box.faces, dtype=np.int64)
    cross, face_n, ok, _ = face_normals(v, f)
    normals, index = smooth_normals(v, f, cross, face_n, ok, 30.0)
    assert len(normals) == 8 + 24 and np.all(index >= 8)  # every corner at a crease: 3 normals per corner


def test_the_geometry_functions_check_their_input():
    v = np.eye(3)
    with pytest.raises(TexfuseError, match="out of range"):
        face_normals(v, [[0, 1, 5]])
    with pytest.raises(TexfuseError, match="uvs"):
        face_normals(v, [[0, 1, 2]], np.zeros((2, 3, 2)))
    cross, face_n, ok, _ = face_normals(v, [[0, 1, 2]])
    with pytest.raises(TexfuseError, match="face_ok"):
        smooth_normals(v, [[0, 1, 2]], cross, face_n, ok[:0], 30.0)
    with pytest.raises(TexfuseError, match="crease_angle"):
        smooth_normals(v, [[0, 1, 2]], cross, face_n, ok, -1.0)
    with pytest.raises(TexfuseError, match="shading"):
        corner_normals(v, [[0, 1, 2]], "phong")
    with pytest.raises(TexfuseError, match=r"\(V, 3\)"):
        weld(np.zeros((4, 2)))
