"""texfuse.render against OpenGL: moderngl on Mesa llvmpipe through EGL.

Skipped, with the reason, where no EGL context can be made (no libEGL, no Mesa
driver, moderngl not installed).
"""

import numpy as np
import pytest
import skimage.data

import naive_raster as nr
from texfuse import Camera, DirectionalLight, PointLight, TexturedMesh, render


@pytest.fixture(scope="module")
def peer():
    try:
        from _gl_peer import GLPeer

        return GLPeer()
    except Exception as exc:  # ImportError, or moderngl's "cannot create context"
        pytest.skip(f"OpenGL peer unavailable: {type(exc).__name__}: {exc}")


TEX = np.ascontiguousarray(skimage.data.astronaut()[::2, ::2])  # 256 x 256 photo
LIGHTS = [DirectionalLight((1, -1, -1)), DirectionalLight((-1, -0.5, -0.3), color=(0.6, 0.7, 1), intensity=0.5),
          PointLight((0, 2, 3), color=(1, 0.8, 0.6), intensity=0.6)]
SIZE = (200, 160)


def _scenes():
    sphere = nr.icosphere(3, TEX)
    torus = nr.torus(TEX)
    plane = nr.plane(TEX, n=4, uv_scale=1.3)
    return {
        "icosphere": (sphere, Camera.frame(sphere, aspect=SIZE[0] / SIZE[1]), "repeat"),
        "torus": (torus, Camera.frame(torus, direction=(0.4, 1.0, 1.2), aspect=SIZE[0] / SIZE[1]), "repeat"),
        "plane": (plane, Camera.frame(plane, direction=(0.3, 1, 1.2), aspect=SIZE[0] / SIZE[1]), "clamp"),
    }


SCENES = _scenes()


@pytest.mark.parametrize("scene", list(SCENES))
@pytest.mark.parametrize("shading", ["flat", "smooth"])
@pytest.mark.parametrize("sampling", ["nearest", "bilinear"])
def test_matches_llvmpipe(peer, scene, shading, sampling):
    mesh, cam, wrap = SCENES[scene]
    kw = dict(sampling=sampling, wrap=wrap, specular=0.3 if shading == "smooth" else 0.0, ambient=0.1)
    ours, depth = render(mesh, cam, LIGHTS, size=SIZE, shading=shading, return_depth=True, **kw)
    theirs, covered = peer.render(mesh, cam, LIGHTS, SIZE, shading=shading, **kw)
    _assert_agree(ours, depth, theirs, covered)


def _assert_agree(ours, depth, theirs, covered):
    """texfuse's image (and depth) and the peer's (and coverage) agree as the peer tests require."""
    drawn = np.isfinite(depth)
    assert drawn.sum() > 0.1 * drawn.size
    # coverage: both fill rules are top-left with 8 sub-pixel bits; edges may differ a little
    assert np.mean(drawn != covered) < 0.002, np.sum(drawn != covered)
    both = drawn & covered
    diff = np.abs(ours.astype(int) - theirs.astype(int))[both]
    assert np.mean(diff.max(axis=1) <= 2) >= 0.995
    assert diff.mean() < 0.5
    assert np.array_equal(ours[~drawn & ~covered], theirs[~drawn & ~covered])


def test_backface_culling_matches_llvmpipe(peer):
    mesh, cam, wrap = SCENES["torus"]
    ours, depth = render(mesh, cam, LIGHTS[:1], size=SIZE, cull_backfaces=True, return_depth=True)
    _, covered = peer.render(mesh, cam, LIGHTS[:1], SIZE, cull_backfaces=True)
    assert np.mean(np.isfinite(depth) != covered) < 0.002


def _glb_scene(path):
    """A GLB as the GL peer draws it: the file's positions, normals, UVs (v flipped back) and texture."""
    import io

    from PIL import Image

    g = nr.read_glb(path)
    idx = g["indices"]
    uv = np.column_stack([g["texcoord"][:, 0], 1.0 - g["texcoord"][:, 1]])
    texture = np.asarray(Image.open(io.BytesIO(g["png"])).convert("RGB"))
    return TexturedMesh(g["position"], idx, uv[idx], texture), g["normal"][idx]


@pytest.mark.parametrize("scene", ["torus", "coarse torus", "cube"])
@pytest.mark.parametrize("shading", ["smooth", "flat"])
def test_exported_glb_drawn_by_llvmpipe_matches_render(peer, tmp_path, scene, shading):
    from texfuse.export import export_glb
    from texfuse.mesh import primitive

    if scene == "torus":
        mesh, cam, _ = SCENES["torus"]
    elif scene == "coarse torus":  # 60 degrees between tube faces: creased at 30
        mesh = nr.torus(TEX, sections=12, tube=6)
        cam = Camera.frame(mesh, direction=(0.4, 1.0, 1.2), aspect=SIZE[0] / SIZE[1])
    else:
        c = primitive("cube")
        mesh = TexturedMesh(c.vertices, c.faces, c.vertices[c.faces][:, :, :2] * 0.5 + 0.5, TEX)
        cam = Camera.frame(mesh, direction=(0.7, 1.0, 1.3), aspect=SIZE[0] / SIZE[1])
    kw = dict(sampling="bilinear", wrap="clamp", specular=0.3, ambient=0.1)
    ours, depth = render(mesh, cam, LIGHTS, size=SIZE, shading=shading, return_depth=True, **kw)
    drawn_mesh, file_normals = _glb_scene(export_glb(mesh, tmp_path / "m.glb", shading=shading))
    theirs, covered = peer.render(drawn_mesh, cam, LIGHTS, SIZE, normals=file_normals, **kw)
    _assert_agree(ours, depth, theirs, covered)
    if scene == "cube" and shading == "smooth":  # crease 30: the cube's faces are flat in both
        flat, _ = peer.render(drawn_mesh, cam, LIGHTS, SIZE, shading="flat", **kw)
        both = np.isfinite(depth) & covered
        assert np.mean(np.abs(flat.astype(int) - theirs.astype(int)).max(axis=2)[both] <= 2) >= 0.995
