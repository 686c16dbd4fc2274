"""The helpers of the shading kernel on hand-worked cases: texture sampling, surface normal, light sum."""

import numba
import numpy as np
import pytest

from texfuse._kernels import raster as K


# The helpers have no Python wrapper (kernels call them, Python never does): the tests call them from
# kernels of their own.
@numba.njit
def sample_texture(tex, u, v, bilinear, repeat):
    return K.sample_texture(tex, u, v, bilinear, repeat)


@numba.njit
def surface_normal(face, b0, b1, b2, smooth, normals, normal_index, face_normals):
    return K.surface_normal(face, b0, b1, b2, smooth, normals, normal_index, face_normals)


@numba.njit
def light_sum(image, n, p, to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, specular, shininess):
    return K.light_sum(image, n, p, to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, specular, shininess)

# 2 x 2 texels, row 0 on top: texel (row, col) centres at u = (col + 0.5) / 2, v = 1 - (row + 0.5) / 2
TEX = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)


def texel(row, col):
    return TEX[row, col] / 255.0


@pytest.mark.parametrize("bilinear", [False, True])
@pytest.mark.parametrize("repeat", [False, True])
def test_texel_centres(bilinear, repeat):
    for row in range(2):
        for col in range(2):
            u, v = (col + 0.5) / 2, 1 - (row + 0.5) / 2
            assert np.allclose(sample_texture(TEX, u, v, bilinear, repeat), texel(row, col))


def test_nearest_wraps_or_clamps():
    assert np.allclose(sample_texture(TEX, 1.25, -0.25, False, True), texel(0, 0))  # = (0.25, 0.75)
    assert np.allclose(sample_texture(TEX, -5.0, 7.0, False, False), texel(0, 0))  # clamped to the corner
    assert np.allclose(sample_texture(TEX, 0.75, -3.0, False, False), texel(1, 1))


def test_bilinear_between_texels_and_at_the_edge():
    assert np.allclose(sample_texture(TEX, 0.5, 0.75, True, False), (texel(0, 0) + texel(0, 1)) / 2)
    assert np.allclose(sample_texture(TEX, 0.5, 0.5, True, False), TEX.reshape(4, 3).mean(0) / 255.0)
    # u = 0 lies half way between column 0 and the column before it: column 1 (repeat) or column 0 again (clamp)
    assert np.allclose(sample_texture(TEX, 0.0, 0.75, True, True), (texel(0, 1) + texel(0, 0)) / 2)
    assert np.allclose(sample_texture(TEX, 0.0, 0.75, True, False), texel(0, 0))


def test_surface_normal():
    normals = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0]])
    normal_index = np.array([[0, 1, 2], [0, 3, 2]])
    face_n = np.array([[0.0, 0, 1], [0, 1, 0]])
    third = 1 / 3
    assert np.allclose(surface_normal(0, third, third, third, True, normals, normal_index, face_n),
                       np.ones(3) / np.sqrt(3))  # interpolated, renormalised
    assert np.allclose(surface_normal(1, 0.5, 0.5, 0.0, True, normals, normal_index, face_n), face_n[1])  # cancel
    assert np.allclose(surface_normal(0, 1.0, 0.0, 0.0, False, normals, normal_index, face_n), face_n[0])  # flat


def lights(dir_l=(), dir_c=(), pt_pos=(), pt_c=(), pt_att=()):
    return [np.array(a, np.float64).reshape(-1, 3) for a in (dir_l, dir_c, pt_pos, pt_c, pt_att)]


def test_light_sum_directional_and_ambient():
    dir_l, dir_c, pt_pos, pt_c, pt_att = lights([[0, 0, 1], [0, 0, -1]], [[0.5, 0.6, 0.7], [1, 1, 1]])
    ambient = np.array([[0.1, 0.2, 0.3], [0.0, 0.0, 0.0]])
    member = np.array([[True, True], [False, True]])
    args = ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, 0.0, 32.0
    n, p, e = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    diffuse, spec = light_sum(0, n, p, e, *args)  # the light behind the surface adds nothing
    assert np.allclose(diffuse, (0.6, 0.8, 1.0)) and spec == (0.0, 0.0, 0.0)
    diffuse, spec = light_sum(1, n, p, e, *args)  # image 1 has only the light behind
    assert diffuse == (0.0, 0.0, 0.0) and spec == (0.0, 0.0, 0.0)


def test_light_sum_point_light_and_specular():
    dir_l, dir_c, pt_pos, pt_c, pt_att = lights(pt_pos=[[0, 0, 2]], pt_c=[[1, 1, 1]], pt_att=[[1, 0.5, 0.25]])
    ambient, member = np.zeros((1, 3)), np.ones((1, 1), np.bool_)
    n, p, to_eye = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    diffuse, spec = light_sum(0, n, p, to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, 0.5, 8.0)
    att = 1 / (1 + 0.5 * 2 + 0.25 * 4)  # at distance 2
    assert np.allclose(diffuse, att) and np.allclose(spec, 0.5 * att)  # N = L = H
    diffuse, spec = light_sum(0, n, (0.0, 0.0, 2.0), to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att,
                              0.5, 8.0)  # at the light: it does not reach the point
    assert diffuse == (0.0, 0.0, 0.0) and spec == (0.0, 0.0, 0.0)


def test_light_sum_next_to_a_light_whose_fall_off_underflows():
    # attenuation (0, 0, 1) at 1e-160 from the light: 1 / d^2 overflows; the light is saturated, not inf or nan
    dir_l, dir_c, pt_pos, pt_c, pt_att = lights(pt_pos=[[0, 0, 1e-160]], pt_c=[[1, 0, 0.5]], pt_att=[[0, 0, 1]])
    ambient, member = np.zeros((1, 3)), np.ones((1, 1), np.bool_)
    n, p, to_eye = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    diffuse, spec = light_sum(0, n, p, to_eye, ambient, member, dir_l, dir_c, pt_pos, pt_c, pt_att, 0.5, 8.0)
    assert np.all(np.isfinite(diffuse)) and np.all(np.isfinite(spec))
    assert diffuse[0] >= 1e299 and diffuse[1] == 0.0 and spec[1] == 0.0
