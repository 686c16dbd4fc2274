"""texfuse.camera: look-at and gluPerspective matrices, auto-framing, bad input."""

import numpy as np
import pytest
import trimesh

from texfuse import Camera, TexfuseError
from texfuse.camera import frame_camera


def test_view_matrix_hand_worked():
    cam = Camera(eye=(0, 0, 5), target=(0, 0, 0))
    assert np.allclose(cam.view_matrix() @ [0, 0, 0, 1], [0, 0, -5, 1])
    # looking down -x from +x: world +z is the camera's right... seen from +x, right is -z
    cam = Camera(eye=(3, 0, 0), target=(0, 0, 0))
    v = cam.view_matrix()
    assert np.allclose(v @ [0, 0, -1, 1], [1, 0, -3, 1])
    assert np.allclose(v @ [0, 1, 0, 1], [0, 1, -3, 1])
    assert np.allclose(v[:3, :3] @ v[:3, :3].T, np.eye(3))  # a rotation
    assert np.isclose(np.linalg.det(v[:3, :3]), 1.0)  # right-handed


def test_projection_is_glu_perspective():
    cam = Camera(eye=(0, 0, 1), target=(0, 0, 0), fov_y_deg=60, near=0.5, far=20)
    p = cam.projection_matrix(2.0)
    f = 1 / np.tan(np.radians(30))
    expected = np.array([[f / 2, 0, 0, 0], [0, f, 0, 0],
                         [0, 0, 20.5 / -19.5, 2 * 20 * 0.5 / -19.5], [0, 0, -1, 0]])
    assert np.allclose(p, expected)
    # near maps to z_ndc = -1, far to +1; clip w is the distance along the axis
    for d, z in ((0.5, -1.0), (20.0, 1.0)):
        c = p @ [0, 0, -d, 1]
        assert np.isclose(c[2] / c[3], z) and np.isclose(c[3], d)


@pytest.mark.parametrize("aspect", [0.5, 1.0, 2.5])
@pytest.mark.parametrize("direction", [(1, 0.8, 2), (0, 1, 0), (0, 0, -1), (-3, 0.1, 0.2)])
def test_frame_puts_every_vertex_in_view(aspect, direction):
    mesh = trimesh.creation.torus(major_radius=2.0, minor_radius=0.5)
    v = np.asarray(mesh.vertices) + [10, -3, 4]
    cam = Camera.frame(v, direction=direction, aspect=aspect)
    clip = np.c_[v, np.ones(len(v))] @ (cam.projection_matrix(aspect) @ cam.view_matrix()).T
    ndc = clip[:, :3] / clip[:, 3:]
    assert np.all(np.abs(ndc) < 1)  # inside the view volume, between near and far
    assert np.abs(ndc[:, :2]).max() > 0.3  # and not tiny (the bounding sphere fits the view)
    assert np.allclose(cam.target, (v.min(0) + v.max(0)) / 2)


def test_frame_camera_alias_and_nan_vertices():
    v = np.array([[0, 0, 0], [1, 1, 1], [np.nan, 0, 0]], float)
    assert np.allclose(frame_camera(v).target, [0.5, 0.5, 0.5])


@pytest.mark.parametrize("kwargs, match", [
    (dict(eye=(1, 2, 3), target=(1, 2, 3)), "equals `target`"),
    (dict(eye=(0, 5, 0), target=(0, 0, 0)), "parallel"),
    (dict(eye=(0, 0, 1), target=(0, 0, 0), up=(0, 0, 0)), "up"),
    (dict(eye=(0, 0, 1), target=(0, 0, 0), fov_y_deg=0), "fov"),
    (dict(eye=(0, 0, 1), target=(0, 0, 0), fov_y_deg=180), "fov"),
    (dict(eye=(0, 0, 1), target=(0, 0, 0), near=0), "near"),
    (dict(eye=(0, 0, 1), target=(0, 0, 0), near=2, far=1), "near"),
    (dict(eye=(0, 0, np.nan), target=(0, 0, 0)), "eye"),
    (dict(eye=(0, 0), target=(0, 0, 0)), "eye"),
])
def test_bad_cameras(kwargs, match):
    with pytest.raises(TexfuseError, match=match):
        Camera(**kwargs)


def test_frame_bad_input():
    with pytest.raises(TexfuseError, match="no finite vertices"):
        Camera.frame(np.zeros((0, 3)))
    with pytest.raises(TexfuseError, match="direction"):
        Camera.frame(np.ones((3, 3)), direction=(0, 0, 0))
    with pytest.raises(TexfuseError, match="aspect"):
        Camera.frame(np.eye(3), aspect=0)


def test_inputs_not_modified():
    eye = np.array([0.0, 0.0, 3.0])
    v = np.random.default_rng(1).normal(size=(20, 3))
    v0 = v.copy()
    cam = Camera(eye, (0, 0, 0))
    cam.eye[0] = 1.0  # the camera holds its own copy
    Camera.frame(v)
    assert eye[0] == 0.0 and np.array_equal(v, v0)


@pytest.mark.parametrize("offset, scale", [(1e8, 1.0), (0.0, 1e-8), (0.0, 1e-10), (-4e6, 3e-4)])
def test_frame_is_relative_to_the_mesh(offset, scale):
    v = np.asarray(trimesh.creation.icosphere(subdivisions=1).vertices) * scale + [offset, 0, 0]
    cam = Camera.frame(v)
    unit = Camera.frame(np.asarray(trimesh.creation.icosphere(subdivisions=1).vertices))
    assert np.linalg.norm(cam.eye - cam.target) == pytest.approx(scale * np.linalg.norm(unit.eye - unit.target),
                                                                   rel=1e-6)
    assert cam.near == pytest.approx(scale * unit.near, rel=1e-6) and cam.far == pytest.approx(scale * unit.far,
                                                                                                rel=1e-6)


def test_messages_print_numbers_as_numbers():
    with pytest.raises(TexfuseError, match=r"got 0\.0$"):
        Camera((0, 0, 1), (0, 0, 0), fov_y_deg=np.float64(0.0))
    with pytest.raises(TexfuseError, match=r"got \[1\.0, 2\.0\]$"):
        Camera(np.array([1.0, 2.0]), (0, 0, 0))
    with pytest.raises(TexfuseError, match="too far out"):
        Camera((0, 0, 1e200), (0, 0, 0))
