"""Stage 6: segment features, matching, atlas and UVs."""

import itertools
import json
import re

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from skimage import data, segmentation

from naive_mapping import naive_box_uvs, naive_greedy, naive_segment_features, naive_tile
from texfuse import TexfuseError
from texfuse.charts import compute_charts
from texfuse.fusion import FusionResult
from texfuse.mapping import map_texture, match_segments, segment_features
from texfuse.mesh import Mesh, primitive


def fusion_of(image, labels):
    """A FusionResult made by hand: two inputs, input 0 chosen everywhere."""
    labels = labels.astype(np.int32)
    r = int(labels.max()) + 1
    rng = np.random.default_rng(0)
    return FusionResult(intermediate=image, source_map=np.zeros(labels.shape, np.int64), labels=labels,
                        dams=np.zeros(labels.shape, bool), choice=np.zeros(r, np.int64),
                        contrast=rng.random((2, r)), entropy=rng.random((2, r)), fused=image)


@pytest.fixture(scope="module")
def astronaut():
    image = data.astronaut()[::2, ::2].copy()
    labels = segmentation.slic(image, n_segments=120, start_label=0, compactness=20)
    return fusion_of(image, labels)


def grid_fusion(h=64, w=96, rows=4, cols=6):
    """Rectangular regions of a smooth colour ramp: every region a known box."""
    image = np.zeros((h, w, 3), np.uint8)
    image[..., 0] = np.linspace(0, 255, w)[None, :]
    image[..., 1] = np.linspace(0, 255, h)[:, None]
    image[..., 2] = 128
    labels = (np.arange(h)[:, None] * rows // h) * cols + (np.arange(w)[None, :] * cols // w)
    return fusion_of(image, labels)


# --- segment features -------------------------------------------------------

def test_segment_features_match_naive(astronaut):
    segs = segment_features(astronaut.labels)
    ref = naive_segment_features(astronaut.labels)
    assert segs.count == len(ref)
    for r, e in enumerate(ref):
        assert segs.area[r] == e["area"]
        assert tuple(segs.bbox[r]) == e["bbox"]
        assert np.allclose(segs.centroid[r], e["centroid"])
        assert segs.elongation[r] == pytest.approx(e["elongation"], rel=1e-6)
        if e["elongation"] > 1.01:  # the axis is defined
            d = (segs.angle[r] - e["angle"] + np.pi / 2) % np.pi - np.pi / 2
            assert abs(d) < 1e-6


def test_segment_features_hand_worked():
    labels = np.zeros((4, 8), np.int32)
    labels[1, 1:7] = 1  # a 1 x 6 bar: axis 0 (horizontal)
    labels[0, 7] = 2
    labels[1:, 7] = 3   # a 3 x 1 bar: vertical
    segs = segment_features(labels)
    assert segs.area.tolist() == [32 - 6 - 4, 6, 1, 3]
    assert segs.bbox[1].tolist() == [1, 1, 2, 7]
    assert np.allclose(segs.centroid[1], [4.0, 1.5])
    assert segs.angle[1] == pytest.approx(0.0)
    assert segs.angle[3] == pytest.approx(np.pi / 2)
    # variances (35/12 + 1/12) / (1/12) for the 6-pixel bar
    assert segs.elongation[1] == pytest.approx(6.0)
    assert segs.elongation[2] == pytest.approx(1.0)


# --- matching ----------------------------------------------------------------

def _brute_force(seg, chart, seg_e, chart_e, tol):
    """Best (count, -cost) over all one-to-one assignments of a tiny instance."""
    best = (0, 0.0)
    n_s, n_c = len(seg), len(chart)
    for k in range(min(n_s, n_c), 0, -1):
        for ss in itertools.combinations(range(n_s), k):
            for cc in itertools.permutations(range(n_c), k):
                r = chart[list(cc)] / seg[list(ss)]
                if np.all(np.abs(np.log(r)) <= np.log(tol) + 1e-12):
                    cost = np.sum(np.abs(np.log(r)) + 0.25 * np.abs(np.log(chart_e[list(cc)] / seg_e[list(ss)])))
                    if best[0] < k or (best[0] == k and cost < -best[1]):
                        best = (k, -cost)
        if best[0] == k:
            return best
    return best


@pytest.mark.parametrize("seed", range(6))
def test_exact_matching_is_optimal(seed):
    rng = np.random.default_rng(seed)
    seg = np.exp(rng.normal(0, 1.2, 5))
    chart = np.exp(rng.normal(0, 1.2, 4))
    seg_e, chart_e = 1 + rng.random(5) * 3, 1 + rng.random(4) * 3
    s, c, method = match_segments(seg, seg_e, chart, chart_e, tol=2.0)
    assert method == "exact"
    assert len(set(s)) == len(s) and len(set(c)) == len(c)
    ratio = chart[c] / seg[s]
    assert np.all((ratio >= 0.5 - 1e-12) & (ratio <= 2.0 + 1e-12))
    count, neg_cost = _brute_force(seg, chart, seg_e, chart_e, 2.0)
    assert len(s) == count
    cost = np.sum(np.abs(np.log(ratio)) + 0.25 * np.abs(np.log(chart_e[c] / seg_e[s])))
    assert cost == pytest.approx(-neg_cost)


def test_exact_matching_count_is_maximal_on_larger_inputs():
    rng = np.random.default_rng(7)
    seg, chart = np.exp(rng.normal(0, 1.5, 60)), np.exp(rng.normal(0, 1.5, 45))
    s, c, _ = match_segments(seg, np.ones(60), chart, np.ones(45), tol=1.5)
    ok = np.abs(np.log(chart[None, :] / seg[:, None])) <= np.log(1.5)
    best = (maximum_bipartite_matching(csr_matrix(ok), perm_type="column") >= 0).sum()
    assert len(s) == best
    assert np.all(ok[s, c])


def _cost_matrices():
    """Square, wide and tall cost matrices: random floats, few integer levels (many ties), constants,
    and matching-like ones where incompatible pairs all carry one large price."""
    rng = np.random.default_rng(42)
    for n, m in [(1, 1), (1, 5), (5, 1), (2, 2), (3, 7), (7, 3), (6, 6), (12, 9), (9, 30), (40, 40)]:
        yield rng.random((n, m))
        yield rng.integers(0, 3, (n, m)).astype(float)
        yield np.full((n, m), 2.5)
        cost = rng.random((n, m)) * 3
        cost[rng.random((n, m)) < 0.6] = (min(n, m) + 1) * 4.0
        yield cost
        yield -rng.integers(-5, 5, (n, m)).astype(float)  # negative entries too


def test_linear_sum_assignment_equals_scipys():
    from scipy.optimize import linear_sum_assignment as scipy_lsa

    from texfuse.matching import linear_sum_assignment

    for k, cost in enumerate(_cost_matrices()):
        rows, cols = linear_sum_assignment(cost)
        want_rows, want_cols = scipy_lsa(cost)
        assert rows.dtype == cols.dtype == np.int64
        np.testing.assert_array_equal(rows, want_rows, err_msg=f"case {k} {cost.shape}")
        np.testing.assert_array_equal(cols, want_cols, err_msg=f"case {k} {cost.shape}")
    # optimal against brute force, negative costs included
    rng = np.random.default_rng(5)
    for n, m in [(4, 3), (3, 4), (5, 5), (2, 5), (5, 1)] * 6:
        cost = np.round(rng.normal(0, 2, (n, m)), 1)
        rows, cols = linear_sum_assignment(cost)
        assert len(set(rows)) == len(set(cols)) == min(n, m) and list(rows) == sorted(rows)
        if n <= m:
            best = min(sum(cost[i, p[i]] for i in range(n)) for p in itertools.permutations(range(m), n))
        else:
            best = min(sum(cost[p[j], j] for j in range(m)) for p in itertools.permutations(range(n), m))
        assert cost[rows, cols].sum() == pytest.approx(best, abs=1e-9)
    assert [len(a) for a in linear_sum_assignment(np.zeros((0, 4)))] == [0, 0]
    with pytest.raises(TexfuseError, match="finite"):
        linear_sum_assignment(np.array([[1.0, np.inf]]))


@pytest.mark.parametrize("seed", range(4))
def test_greedy_matches_naive(seed):
    rng = np.random.default_rng(seed)
    seg, chart = np.exp(rng.normal(0, 1, 300)), np.exp(rng.normal(0, 1, 200))
    chart[:20] = chart[20]  # ties in chart area
    s, c, method = match_segments(seg, np.ones(300), chart, np.ones(200), tol=1.3, exact_limit=0)
    assert method == "greedy"
    expected = naive_greedy(chart, seg, 1.3)
    assert sorted(expected) == s.tolist()
    assert len(set(c)) == len(c)
    assert np.all(np.abs(np.log(chart[c] / seg[s])) <= np.log(1.3) + 1e-12)
    # the same nearest distances (which of two equally near charts may differ)
    for a, b in zip(s, c):
        assert abs(np.log(chart[b] / seg[a])) == pytest.approx(abs(np.log(chart[expected[a]] / seg[a])))


def test_greedy_edge_cases():
    s, c, _ = match_segments(np.array([1.0]), np.ones(1), np.array([100.0]), np.ones(1), 2.0, exact_limit=0)
    assert len(s) == 0
    s, c, _ = match_segments(np.ones(5), np.ones(5), np.ones(3), np.ones(3), 2.0, exact_limit=0)
    assert len(s) == 3 and sorted(c) == [0, 1, 2]


# --- the atlas and UVs --------------------------------------------------------

def _texel_coords(uvs, shape):
    """(..., 2) atlas texel coordinates (x right, y down, continuous) of UVs."""
    h, w = shape[:2]
    return np.stack([uvs[..., 0] * w, (1 - uvs[..., 1]) * h], axis=-1)


def _signed_area(p):
    """Signed area, counter-clockwise positive with y up, of (N, 3, 2) triangles in (x, y-down)."""
    a, b, c = p[:, 0], p[:, 1], p[:, 2]
    return -0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


@pytest.mark.parametrize("name", ["cube", "cylinder", "torus"])
def test_matched_charts_lie_in_their_tiles(astronaut, name):
    mesh = primitive(name)
    textured, report = map_texture(mesh, astronaut, padding=5)
    charts = compute_charts(mesh)
    assert len(report.matched) > 0
    tex = _texel_coords(textured.uvs, textured.texture.shape)
    tiles = report.tiles
    # tile 0 (the fused texture) is empty: the charts without a segment have cover tiles of their own
    assert tiles[0].tolist()[:2] == [-1, -1] and tiles[0, 4:6].tolist() == [0, 0]
    bbox = segment_features(astronaut.labels).bbox
    for seg, chart, r, c, h, w, sr, sc in tiles[1:]:
        p = tex[charts.face_chart == chart].reshape(-1, 2)
        assert np.all((p[:, 0] >= c - 1e-9) & (p[:, 0] <= c + w + 1e-9))
        assert np.all((p[:, 1] >= r - 1e-9) & (p[:, 1] <= r + h + 1e-9))
        if seg < 0:  # a cover tile: charts without a segment (its lowest chart above)
            continue
        # the segment's bounding box patch is inside the window, the footprint too
        bb = bbox[seg]
        assert sr <= bb[0] and sc <= bb[1] and sr + h >= bb[2] and sc + w >= bb[3]
    # every matched pair within the tolerance, one to one
    for seg, chart, ratio in report.matched:
        assert 0.5 <= ratio <= 2.0
    assert len({m[0] for m in report.matched}) == len({m[1] for m in report.matched}) == len(report.matched)


@pytest.mark.parametrize("pad_from_texture", [False, True])
def test_fill_atlas_matches_naive(astronaut, pad_from_texture):
    from texfuse.atlas import AtlasLayout, fill_atlas

    _, report = map_texture(primitive("torus"), astronaut, padding=5)
    t = report.tiles
    layout = AtlasLayout(window=np.ascontiguousarray(t[:, [6, 7, 4, 5]]), dest=np.ascontiguousarray(t[:, 2:4]),
                         shape=report.atlas_size, pad=5, tile_segment=t[:, 0].copy(), tile_chart=t[:, 1].copy(),
                         face_tile=np.zeros(0, np.int64), x=np.zeros((0, 3)), y=np.zeros((0, 3)))
    for outside in (None, np.array([255, 0, 255], np.uint8)):
        atlas = fill_atlas(astronaut.fused, astronaut.labels.astype(np.int32), layout, outside, pad_from_texture)
        assert t[0, 4] == t[0, 5] == 0 and len(t) > 1 + len(report.matched)  # tile 0 empty, cover tiles
        for seg, chart, r, c, h, w, sr, sc in t[1:]:
            expected = naive_tile(astronaut.fused, astronaut.labels, (sr, sc, h, w), seg, outside, 5,
                                  pad_from_texture)
            assert np.array_equal(atlas[r - 5:r + h + 5, c - 5:c + w + 5], expected)


def test_tiles_hold_the_fused_texels_with_padding(astronaut):
    textured, report = map_texture(primitive("torus"), astronaut, padding=4, seam_blend=0)
    atlas, pad = textured.texture, 4
    for seg, chart, r, c, h, w, sr, sc in report.tiles:
        got = atlas[r - pad:r + h + pad, c - pad:c + w + pad]
        expected = naive_tile(astronaut.fused, astronaut.labels, (sr, sc, h, w), seg, None, pad)
        assert np.array_equal(got, expected)
    # padded tiles do not overlap
    used = np.zeros(atlas.shape[:2], int)
    for seg, chart, r, c, h, w, sr, sc in report.tiles:
        used[r - pad:r + h + pad, c - pad:c + w + pad] += 1
    assert used.max() == 1


def test_outside_color(astronaut):
    textured, report = map_texture(primitive("cylinder"), astronaut, outside_color=(255, 0, 255))
    for seg, chart, r, c, h, w, sr, sc in report.tiles[1:]:
        got = textured.texture[r - 4:r + h + 4, c - 4:c + w + 4]
        assert np.array_equal(got, naive_tile(astronaut.fused, astronaut.labels, (sr, sc, h, w), seg,
                                              np.array([255, 0, 255]), 4))
    assert np.array_equal(textured.texture[4:4 + 256, 4:4 + 256], astronaut.fused)


def test_cube_footprint_scale_centre_and_winding():
    fr = grid_fusion()
    mesh = primitive("cube", size=2.0)
    textured, report = map_texture(mesh, fr, texel_scale=0.125, tol=2.0)
    s = report.texel_scale
    assert s == 0.125
    # a cube face (area 4) is 256 texels; a region 16 x 16 = 256 pixels: ratio 1, all six matched
    assert len(report.matched) == 6 and all(r == pytest.approx(1.0) for _, _, r in report.matched)
    charts = compute_charts(mesh)
    segs = segment_features(fr.labels)
    tex = _texel_coords(textured.uvs, textured.texture.shape)
    area = _signed_area(tex)
    assert np.all(area > 0)  # front faces stay counter-clockwise: no mirroring
    assert np.allclose(area * s * s, 2.0)  # each triangle keeps its area at the texel scale
    for seg, chart, r, c, h, w, sr, sc in report.tiles[1:]:
        faces = charts.face_chart == chart
        centre = (tex[faces].mean(axis=1) * area[faces, None]).sum(axis=0) / area[faces].sum()
        # the footprint's centroid sits on the segment's centroid (tile -> image coordinates)
        assert np.allclose(centre - [c, r] + [sc, sr], segs.centroid[seg])
        # a square region's patch fills the tile from its top-left corner
        assert (sr, sc) == tuple(segs.bbox[seg][:2]) and (h, w) == (16, 16)


def test_footprint_axis_follows_segment_axis():
    # a long 4 x 1 rectangle in 3D, and an image whose one elongated region is tilted by 30 degrees
    h = w = 200
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    t = np.deg2rad(30.0)
    a = (xx - 100) * np.cos(t) + (100 - yy) * np.sin(t)   # along the axis, v up
    b = -(xx - 100) * np.sin(t) + (100 - yy) * np.cos(t)
    labels = ((np.abs(a) < 80) & (np.abs(b) < 20)).astype(np.int32)
    labels = 1 - labels  # region 0 the bar, region 1 the rest
    image = np.full((h, w, 3), 100, np.uint8)
    fr = fusion_of(image, labels)
    mesh = Mesh([[0, 0, 0], [4, 0, 0], [4, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    bar = np.count_nonzero(labels == 0)
    textured, report = map_texture(mesh, fr, texel_scale=np.sqrt(4.0 / bar))
    assert [m[:2] for m in report.matched] == [(0, 0)]
    tex = _texel_coords(textured.uvs, textured.texture.shape)
    long_edge = tex[0, 1] - tex[0, 0]  # vertex 0 -> 1: the rectangle's long side
    angle = np.arctan2(-long_edge[1], long_edge[0])
    seg_angle = segment_features(labels).angle[0]
    assert abs(seg_angle - t) < 1e-3  # a pixelated bar: nearly 30 degrees
    assert abs((angle - seg_angle + np.pi / 2) % np.pi - np.pi / 2) < 1e-9
    assert np.linalg.norm(long_edge) == pytest.approx(4.0 / report.texel_scale)


def test_unmatched_charts_are_box_projected_into_tile_0(astronaut):
    mesh = primitive("sphere", subdivisions=3)
    textured, report = map_texture(mesh, astronaut, charts="triangles", tol=1.05, seam_blend=0)
    matched_charts = {m[1] for m in report.matched}
    tex = _texel_coords(textured.uvs, textured.texture.shape)
    off = np.array([f not in matched_charts for f in range(len(mesh.faces))])
    assert off.sum() > 0
    p = tex[off].reshape(-1, 2)
    assert np.all((p >= 4 - 1e-9) & (p <= [4 + 256 + 1e-9, 4 + 256 + 1e-9]))
    assert np.all(_signed_area(tex) > 0)
    n_unmatched = sum(len(v) for v in report.unmatched_charts.values())
    assert n_unmatched == off.sum() == report.charts - len(report.matched)
    assert sum(len(v) for v in report.unmatched_segments.values()) == report.segments - len(report.matched)


def test_report_is_json_and_counts(astronaut):
    textured, report = map_texture(primitive("torus"), astronaut)
    d = json.loads(json.dumps(report.to_dict()))
    assert d["matched_count"] == len(d["matched"]) > 0
    assert d["segments"] == astronaut.count and d["charts"] > 0
    assert d["assignment"] == "exact"
    assert d["atlas_size"] == list(textured.texture.shape[1::-1])  # [width, height]
    assert set(d["timings"]) >= {"charts", "matching", "atlas"}
    for reason, ids in d["unmatched_charts"].items():
        assert reason and all(isinstance(i, int) for i in ids)


def test_skipped_faces_dropped_and_counted():
    fr = grid_fusion()
    cube = primitive("cube")
    v = np.vstack([cube.vertices, [[np.nan, 0, 0]]])
    faces = np.vstack([cube.faces, [[0, 1, 8]], [[0, 0, 1]], cube.faces[:1]])
    mesh = Mesh(v, faces)
    textured, report = map_texture(mesh, fr)
    assert report.skipped_faces == {"non_finite": 1, "zero_area": 1, "duplicate": 1}
    assert textured.faces.shape == (12, 3) and textured.vertices.shape == (8, 3)
    assert np.all(np.isfinite(textured.vertices))
    assert report.to_dict()["skipped_faces_total"] == 3


def test_tiny_and_odd_fusions():
    # a 1 x 1 texture, a gray texture, and a label with no pixels
    one = fusion_of(np.full((1, 1, 3), 7, np.uint8), np.zeros((1, 1), int))
    textured, report = map_texture(Mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]]), one)
    assert len(report.matched) == 1
    for seg, chart, r, c, h, w, sr, sc in report.tiles:
        assert np.all(textured.texture[r - 4:r + h + 4, c - 4:c + w + 4] == 7)
    gray = fusion_of(np.arange(64, dtype=np.uint8).reshape(8, 8), np.arange(64).reshape(8, 8) // 16)
    textured, report = map_texture(primitive("cube"), gray, seam_blend=0)
    assert textured.texture.shape[2] == 3 and len(report.matched) == 4
    r, c = report.tiles[0, 2:4]  # tile 0: the gray texture in three equal channels
    assert np.array_equal(textured.texture[r:r + 8, c:c + 8], np.repeat(gray.fused[:, :, None], 3, axis=2))
    labels = np.zeros((8, 8), int)
    labels[4:] = 2
    _, report = map_texture(primitive("cube"), fusion_of(np.zeros((8, 8, 3), np.uint8), labels))
    assert report.segments == 3 and report.unmatched_segments == {"the label has no pixels": [1]}


def test_inputs_not_modified(astronaut):
    mesh = primitive("torus")
    before = (mesh.vertices.copy(), mesh.faces.copy(), astronaut.fused.copy(), astronaut.labels.copy())
    map_texture(mesh, astronaut)
    map_texture(mesh, astronaut, mapping="uv", projection="spherical")
    after = (mesh.vertices, mesh.faces, astronaut.fused, astronaut.labels)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))


def test_texel_scale_options(astronaut):
    mesh = primitive("cube")
    _, cover = map_texture(mesh, astronaut, texel_scale="cover")
    assert cover.texel_scale == pytest.approx(np.sqrt(24.0 / (256 * 256)))
    _, fixed = map_texture(mesh, astronaut, texel_scale=0.01)
    assert fixed.texel_scale == 0.01
    areas = np.bincount(astronaut.labels.ravel())
    _, spec = map_texture(mesh, astronaut, max_magnification=1e6)  # SPEC's rule, no limit
    assert spec.texel_scale == pytest.approx(np.sqrt(4.0 / np.median(areas)))
    _, auto = map_texture(mesh, astronaut)  # at most 2 x the cover scale
    assert spec.texel_scale > 2 * cover.texel_scale
    assert auto.texel_scale == pytest.approx(2 * cover.texel_scale) and auto.cover_scale == cover.texel_scale
    _, loose = map_texture(mesh, astronaut, max_magnification=30)
    assert loose.texel_scale == spec.texel_scale


# --- texel scale and the cover path ---------------------------------------------

def _face_texel_scale(textured, mesh_faces_area):
    """World units per texel side of every face: sqrt(world area / atlas texel area)."""
    h, w = textured.texture.shape[:2]
    tex = _texel_coords(textured.uvs, textured.texture.shape)
    return np.sqrt(mesh_faces_area / np.abs(_signed_area(tex)))


def _face_areas(mesh):
    tri = mesh.vertices[mesh.faces]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


@pytest.fixture(scope="module")
def bricks():
    """Three differently focused captures of scikit-image's brick wall, fused (about 170 regions)."""
    from texfuse import fuse
    from texfuse.data import focus_stack

    brick = np.repeat(data.brick()[:, :, None], 3, axis=2)
    return fuse(focus_stack(brick, 3))


@pytest.mark.parametrize("name", ["cube", "sphere", "torus", "cylinder"])
def test_auto_never_magnifies_beyond_the_limit(bricks, astronaut, name):
    mesh = primitive(name)
    for fr in (bricks, astronaut):
        for limit in (1.0, 2.0, 3.0):
            textured, report = map_texture(mesh, fr, max_magnification=limit)
            d = report.to_dict()
            assert d["magnification"] <= limit * (1 + 1e-12) and d["cover_scale"] == pytest.approx(
                np.sqrt(_face_areas(mesh).sum() / fr.fused.shape[0] / fr.fused.shape[1]))
            assert sum(d["chart_paths"].values()) == d["charts"] and d["chart_paths"]["segment"] == d["matched_count"]
            assert d["chart_paths"]["cover_fitted"] == 0  # compact meshes fit into the texture at the cover scale
            # on the surface: a matched face at the texel scale on its chart's mean plane, the others at the
            # cover scale on the plane of the box projection (the main axis of their chart's normal)
            charts = compute_charts(mesh)
            tri = mesh.vertices[mesh.faces]
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            chart_n = charts.normal[charts.face_chart]
            box_n = np.eye(3)[np.argmax(np.abs(chart_n), axis=1)]
            scale = _face_texel_scale(textured, _face_areas(mesh))
            on = np.isin(charts.face_chart, [m[1] for m in report.matched])
            expected = np.where(on, report.texel_scale / np.sqrt(np.abs((n * chart_n).sum(axis=1))),
                                report.cover_scale / np.sqrt(np.abs((n * box_n).sum(axis=1))))
            assert np.allclose(scale, expected, rtol=1e-6)


def _scanline_transitions(gray):
    """Median over rows of the number of crossings of the row's mean (light mortar <-> dark brick)."""
    above = gray > gray.mean(axis=1, keepdims=True)
    return float(np.median(np.count_nonzero(above[:, 1:] != above[:, :-1], axis=1)))


def test_bricks_stay_visible_on_a_12_face_cube(bricks):
    """Issue 12: SPEC's auto scale stretched 6 segments of about 40 x 40 pixels over whole faces."""
    from texfuse import Camera, render

    cube = primitive("cube")  # 12 faces, 6 planar charts of area 4
    assert len(cube.faces) == 12
    textured, report = map_texture(cube, bricks)
    _, spec = map_texture(cube, bricks, max_magnification=1e6)
    assert spec.chart_paths == {"segment": 6, "cover": 0, "cover_fitted": 0} and spec.to_dict()["magnification"] > 5
    assert report.to_dict()["magnification"] <= 2.0 + 1e-12
    assert report.chart_paths["segment"] + report.chart_paths["cover"] == 6
    assert np.all(_face_texel_scale(textured, _face_areas(cube)) <= 2.0 * report.cover_scale * (1 + 1e-9))
    # the front side (z = +1) seen head-on fills the picture: bricks run across it, several on each row
    camera = Camera(eye=(0, 0, 1 + 1 / np.tan(np.deg2rad(15))), target=(0, 0, 1), fov_y_deg=30)
    fused_rows = _scanline_transitions(bricks.fused[..., 0].astype(float))
    views = {}
    for key, tm in (("auto", textured), ("spec", map_texture(cube, bricks, max_magnification=1e6)[0])):
        image = render(tm, camera, [], size=(256, 256), ambient=1.0)
        views[key] = _scanline_transitions(image[..., 0].astype(float))
    # the fused texture has about 30 crossings on a 512-pixel row; the cube's side shows 209 of its texels
    # per row at the cover scale (about 12 crossings), or half as many for a segment at twice that scale
    assert views["auto"] >= 0.2 * fused_rows and views["spec"] < 0.1 * fused_rows


def test_bricks_stay_visible_on_an_icosphere(bricks):
    from texfuse import Camera, render

    sphere = primitive("sphere")  # icosphere, 1280 faces
    camera = Camera(eye=(0, 0, 4), target=(0, 0, 0), fov_y_deg=30)
    crossings = {}
    for key, limit in (("cover", 1.0), ("auto", 2.0), ("spec", 1e6)):
        textured, report = map_texture(sphere, bricks, max_magnification=limit)
        assert report.to_dict()["magnification"] <= limit * (1 + 1e-12)
        gray = render(textured, camera, [], size=(256, 256), ambient=1.0)[96:160, :, 0].astype(float)
        counts = []
        for row in gray:  # light mortar <-> dark brick crossings on the sphere's middle rows
            v = row[row > 0]
            above = v > v.mean()
            counts.append(np.count_nonzero(above[1:] != above[:-1]))
        crossings[key] = float(np.median(counts))
    assert report.to_dict()["magnification"] > 2.2  # SPEC's rule magnifies the bricks more
    # the sphere's 2-unit diameter shows about 145 texels at 2 x the cover scale, 290 at the cover scale
    assert crossings["cover"] > crossings["auto"] >= 10 > crossings["spec"]


# --- seams ---------------------------------------------------------------------

def _sample(texture, uv):
    """Bilinear samples (N, 3) of ``texture`` at UVs (N, 2), clamped (SPEC section 9)."""
    h, w = texture.shape[:2]
    x = np.clip(uv[:, 0] * w - 0.5, 0, w - 1)
    y = np.clip((1 - uv[:, 1]) * h - 0.5, 0, h - 1)
    j0, i0 = np.minimum(x.astype(int), w - 2), np.minimum(y.astype(int), h - 2)
    fx, fy = (x - j0)[:, None], (y - i0)[:, None]
    t = texture.astype(float)
    top = t[i0, j0] * (1 - fx) + t[i0, j0 + 1] * fx
    bottom = t[i0 + 1, j0] * (1 - fx) + t[i0 + 1, j0 + 1] * fx
    return top * (1 - fy) + bottom * fy


def _border_jumps(mesh, textured):
    """Colour differences (per channel) at points along every chart border edge, sampled from each side."""
    from texfuse.charts import chart_borders

    charts = compute_charts(mesh)
    f, k, g = chart_borders(charts)
    t = np.linspace(0.1, 0.9, 9)
    out = []
    for a, ka, b in zip(f, k, g):
        va, vb = mesh.faces[a][ka], mesh.faces[a][(ka + 1) % 3]
        pa = textured.uvs[a][[ka, (ka + 1) % 3]]
        kb = [list(mesh.faces[b]).index(v) for v in (va, vb)]  # the same vertices in the other face
        pb = textured.uvs[b][kb]
        ua = pa[0] + t[:, None] * (pa[1] - pa[0])
        ub = pb[0] + t[:, None] * (pb[1] - pb[0])
        out.append(np.abs(_sample(textured.texture, ua) - _sample(textured.texture, ub)))
    return np.concatenate(out)


def test_blended_seams_are_continuous():
    fr = grid_fusion()  # a smooth colour ramp in 24 rectangles; each cube side gets one, far apart
    cube = primitive("cube", size=2.0)
    hard, hard_report = map_texture(cube, fr, texel_scale=0.125, seam_blend=0)
    soft, report = map_texture(cube, fr, texel_scale=0.125)
    assert report.chart_paths["segment"] == hard_report.chart_paths["segment"] == 6
    assert report.blended_edges == 24 and hard_report.blended_edges == 0  # 12 cube edges, from both sides
    assert np.array_equal(soft.uvs, hard.uvs)
    assert _border_jumps(cube, hard).mean() > 20
    jumps = _border_jumps(cube, soft)
    assert jumps.mean() < 2 and jumps.max() < 8
    # away from the borders the tiles keep their own texels
    for seg, chart, r, c, h, w, sr, sc in report.tiles[1:]:
        inner = (slice(r + 8 + 1, r + h - 8 - 1), slice(c + 8 + 1, c + w - 8 - 1))
        assert np.array_equal(soft.texture[inner], hard.texture[inner])


def test_seams_blend_with_a_chart_on_the_cover_path():
    # two unit squares at a right angle and one 16 x 16 region (the rest of the image one large region):
    # at 1/16 world unit per texel one square takes the region, the other the fused texture at the
    # cover scale, in a cover tile of its own (tile 0 with seam_blend=0)
    fr = grid_fusion()
    labels = np.ones(fr.labels.shape, np.int32)
    labels[20:36, 40:56] = 0
    fr = fusion_of(fr.fused, labels)
    mesh = Mesh([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [1, 0, 1], [1, 1, 1]],
                [[0, 1, 2], [0, 2, 3], [1, 4, 5], [1, 5, 2]])
    textured, report = map_texture(mesh, fr, texel_scale=1 / 16)
    hard, _ = map_texture(mesh, fr, texel_scale=1 / 16, seam_blend=0)
    assert report.chart_paths == {"segment": 1, "cover": 1, "cover_fitted": 0}
    assert report.blended_edges == 2 and report.cover_tiles == 1 and len(report.tiles) == 3
    assert _border_jumps(mesh, hard).mean() > 10
    assert _border_jumps(mesh, textured).mean() < 1.5


def test_cover_islands():
    from texfuse.atlas import cover_islands
    from texfuse.charts import chart_borders

    cube = compute_charts(primitive("cube"))  # six sides, six axes: six islands
    islands = cover_islands(cube, np.zeros(6, bool), chart_borders(cube))
    assert sorted(islands.tolist()) == list(range(6)) and islands[0] == 0
    matched = np.zeros(6, bool)
    matched[2] = True
    assert cover_islands(cube, matched, chart_borders(cube)).tolist() == [0, 1, -1, 2, 3, 4]
    sphere = compute_charts(primitive("sphere", subdivisions=3), chart_angle=10)  # many small charts
    islands = cover_islands(sphere, np.zeros(sphere.count, bool), chart_borders(sphere))
    axis = np.argmax(np.abs(sphere.normal), axis=1) * 2 + (sphere.normal[np.arange(sphere.count),
                                                           np.argmax(np.abs(sphere.normal), axis=1)] >= 0)
    assert islands.max() + 1 == 6  # each axis's cap of the sphere is connected
    assert all(len(set(axis[islands == k])) == 1 for k in range(6))



def test_cover_islands_equal_connected_components():
    """The kernel's islands are scipy's connected components, numbered by their lowest chart."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from texfuse.atlas import cover_islands
    from texfuse.charts import chart_borders

    charts = compute_charts(primitive("sphere", subdivisions=3), "triangles")
    matched = np.random.default_rng(0).random(charts.count) < 0.2
    borders = chart_borders(charts)
    main = np.argmax(np.abs(charts.normal), axis=1)
    axis = 2 * main + (charts.normal[np.arange(charts.count), main] >= 0)
    a, b = charts.face_chart[borders[0]], charts.face_chart[borders[2]]
    keep = ~matched[a] & ~matched[b] & (axis[a] == axis[b])
    graph = coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(charts.count, charts.count))
    component = connected_components(graph, directed=False)[1]
    free = np.flatnonzero(~matched)
    _, first, inverse = np.unique(component[free], return_index=True, return_inverse=True)
    rank = np.empty(len(first), dtype=np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    want = np.full(charts.count, -1)
    want[free] = rank[inverse]
    assert np.array_equal(cover_islands(charts, matched, borders), want)


@pytest.mark.parametrize("name", ["cube", "sphere"])
def test_cover_tiles_hold_the_fused_texture(name):
    fr = grid_fusion()
    mesh = primitive(name, **({"subdivisions": 2} if name == "sphere" else {}))
    textured, report = map_texture(mesh, fr, texel_scale=10.0)  # no segment fits: every chart on the cover path
    plain, plain_report = map_texture(mesh, fr, texel_scale=10.0, seam_blend=0)
    assert report.chart_paths["segment"] == 0 and report.chart_paths["cover"] == report.charts
    assert report.tiles[0, 4:6].tolist() == [0, 0] and report.cover_tiles >= 6  # tile 0 empty
    assert plain_report.cover_tiles == 0 and plain_report.tiles[0, 4:6].tolist() == [64, 96]
    # the same texture at the face centroids, in a cover tile or in tile 0 (the cube's centroids lie 10
    # texels from the sides' borders, beyond the 8 of the blend)
    a = _sample(textured.texture, textured.uvs.mean(axis=1))
    b = _sample(plain.texture, plain.uvs.mean(axis=1))
    if name == "cube":
        assert np.allclose(a, b)
    else:
        assert np.median(np.abs(a - b)) < 1.0
    assert report.blended_edges > 0 and _border_jumps(mesh, textured).mean() < 0.3 * _border_jumps(mesh, plain).mean()


# --- mapping="uv" -------------------------------------------------------------

def test_uv_mode_keeps_own_uvs():
    fr = grid_fusion()
    plane = primitive("plane", segments=3)
    textured, report = map_texture(plane, fr, mapping="uv")
    assert report.projection == "mesh"
    assert np.array_equal(textured.uvs, plane.uvs) and np.array_equal(textured.texture, fr.fused)


@pytest.mark.parametrize("projection", ["spherical", "cylindrical"])
def test_uv_mode_seam_is_split(projection):
    fr = grid_fusion()
    mesh = primitive("sphere", subdivisions=3) if projection == "spherical" else primitive("cylinder")
    textured, report = map_texture(mesh, fr, mapping="uv", projection=projection)
    h, w = fr.fused.shape[:2]
    wt = textured.texture.shape[1]
    assert wt > w and np.array_equal(textured.texture[:, :w], fr.fused)
    assert np.array_equal(textured.texture[:, w:], fr.fused[:, :wt - w])  # wrapped columns
    u = textured.uvs[..., 0] * wt / w  # back in units of the fused texture's width
    side = np.ones(len(mesh.faces), dtype=bool)
    if projection == "cylindrical":  # the caps are degenerate in a cylindrical projection
        normal = np.cross(*(mesh.vertices[mesh.faces[:, 1:]] - mesh.vertices[mesh.faces[:, :1]]).transpose(1, 0, 2))
        side = np.abs(normal[:, 2]) < 1e-9
    span = np.ptp(u, axis=1)[side]
    assert span.max() < 0.2  # no face zigzags across the whole texture
    assert u.min() >= 0 and textured.uvs[..., 0].max() <= 1.0 and np.all((textured.uvs[..., 1] >= 0)
                                                                         & (textured.uvs[..., 1] <= 1))


@pytest.mark.parametrize("name", ["torus", "cube", "sphere"])
def test_uv_mode_box(name):
    fr = grid_fusion()  # 64 x 96: the mesh's bounding box fits into 64 x 64 texels
    mesh = primitive(name)
    textured, report = map_texture(mesh, fr, mapping="uv")
    assert report.projection == "box" and report.mapping == "uv"
    assert np.array_equal(textured.texture, fr.fused) and np.array_equal(textured.faces, mesh.faces)
    assert np.allclose(textured.uvs, naive_box_uvs(mesh.vertices, mesh.faces, 64, 96), atol=1e-12)
    # inside the fused texture's 64 x 64 left part; every face of the cube spans all of it
    u, v = textured.uvs[..., 0], textured.uvs[..., 1]
    assert u.min() >= -1e-12 and v.min() >= -1e-12 and v.max() <= 1 + 1e-12 and u.max() <= 64 / 96 + 1e-12
    if name == "cube":
        corners = (textured.uvs * [96, 64]).round(9)
        side = np.argmax(np.abs(np.cross(*(mesh.vertices[mesh.faces[:, 1:]]
                                          - mesh.vertices[mesh.faces[:, :1]]).transpose(1, 0, 2))), axis=1)
        for axis in range(3):  # each side's two triangles make up the whole 64 x 64 square
            assert np.array_equal(np.unique(corners[side == axis].reshape(-1, 2), axis=0),
                                  [[0, 0], [0, 64], [64, 0], [64, 64]])
    # front faces stay counter-clockwise, and a face's UV area is its area projected on its main axis
    tex = textured.uvs * [96, 64]
    a, b, c = tex[:, 0], tex[:, 1], tex[:, 2]
    uv_area = 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    tri = mesh.vertices[mesh.faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    scale = 64 / np.ptp(mesh.vertices, axis=0).max()
    assert np.all(uv_area > 0)
    assert np.allclose(uv_area, 0.5 * np.abs(cross).max(axis=1) * scale ** 2)


@pytest.mark.parametrize("projection, has_uvs, used", [
    ("auto", True, "mesh"), ("auto", False, "box"), ("mesh", True, "mesh"), ("box", True, "box"),
    ("spherical", False, "spherical"), ("cylindrical", True, "cylindrical")])
def test_uv_mode_reports_the_projection_it_used(projection, has_uvs, used):
    fr = grid_fusion()
    plane = primitive("plane", segments=2)
    mesh = plane if has_uvs else Mesh(plane.vertices, plane.faces)
    textured, report = map_texture(mesh, fr, mapping="uv", projection=projection)
    d = json.loads(json.dumps(report.to_dict()))
    assert d["projection"] == report.projection == used and d["params"]["projection"] == projection
    if used == "mesh":
        assert np.array_equal(textured.uvs, plane.uvs)
    elif used == "box":
        assert np.allclose(textured.uvs, naive_box_uvs(mesh.vertices, mesh.faces, 64, 96))


def _textured_mesh_with_normals():
    """A TexturedMesh that takes per-corner normals, as texfuse.mesh's will."""
    import dataclasses

    from texfuse.mesh import TexturedMesh

    if "normals" in {f.name for f in dataclasses.fields(TexturedMesh)}:
        return TexturedMesh

    @dataclasses.dataclass
    class WithNormals(TexturedMesh):
        normals: np.ndarray | None = None

    return WithNormals


@pytest.mark.parametrize("mapping", ["uv", "segments"])
def test_uv_mode_keeps_the_mesh_normals(monkeypatch, mapping):
    import texfuse.mapping

    monkeypatch.setattr(texfuse.mapping, "TexturedMesh", _textured_mesh_with_normals())
    sphere = primitive("sphere", subdivisions=1)
    v = np.vstack([sphere.vertices, [[np.nan, 0, 0]]])
    mesh = Mesh(v, np.vstack([sphere.faces, [[0, 1, len(v) - 1]]]), name="ball")  # the last face is skipped
    rng = np.random.default_rng(3)
    normals = rng.normal(size=(len(mesh.faces), 3, 3))
    mesh.normals = normals
    textured, report = map_texture(mesh, grid_fusion(), mapping=mapping)
    if mapping == "uv":
        assert report.skipped_faces["non_finite"] == 1
        assert np.array_equal(textured.normals, normals[:-1])
    else:
        assert textured.normals is None
    mesh.normals = None
    assert map_texture(mesh, grid_fusion(), mapping="uv")[0].normals is None


def test_uv_mode_without_normals_in_the_textured_mesh():
    # works whether or not texfuse.mesh.TexturedMesh takes normals yet
    textured, _ = map_texture(primitive("torus"), grid_fusion(), mapping="uv")
    assert getattr(textured, "normals", None) is None


# --- bad input ----------------------------------------------------------------

@pytest.mark.parametrize("kwargs, message", [
    ({"mapping": "paste"}, "mapping"), ({"tol": 1.0}, "tol"), ({"tol": "x"}, "tol"),
    ({"padding": 2}, "padding"), ({"projection": "conic"}, "projection"), ({"charts": "quads"}, "charts"),
    ({"texel_scale": -1}, "texel_scale"), ({"texel_scale": "huge"}, "texel_scale"),
    ({"mapping": "uv", "projection": "mesh"}, "UVs"), ({"outside_color": (1, 2)}, "outside_color"),
])
def test_bad_parameters(kwargs, message):
    with pytest.raises(TexfuseError, match=message):
        map_texture(primitive("torus"), grid_fusion(), **kwargs)


def test_bad_meshes_and_fusion():
    fr = grid_fusion()
    with pytest.raises(TexfuseError, match="no usable face"):
        map_texture(Mesh(np.zeros((3, 3)), [[0, 1, 2]]), fr)
    with pytest.raises(TexfuseError, match="no usable face"):
        map_texture(Mesh(np.zeros((0, 3)), np.zeros((0, 3), int)), fr)
    with pytest.raises(TexfuseError, match="Mesh"):
        map_texture("torus.obj", fr)
    bad = grid_fusion()
    bad.labels = bad.labels[:10]
    with pytest.raises(TexfuseError, match="labels"):
        map_texture(primitive("cube"), bad)
    with pytest.raises(TexfuseError, match="fusion_result"):
        map_texture(primitive("cube"), object())


def test_progress_stages(astronaut):
    import contextlib

    class Recorder:
        def __init__(self):
            self.names = []

        @contextlib.contextmanager
        def stage(self, name, total=None):
            self.names.append(name)
            yield self

        def advance(self, n=1):
            pass

    recorder = Recorder()
    map_texture(primitive("cube"), astronaut, progress=recorder)
    assert recorder.names == ["charts", "matching", "atlas"]


@pytest.mark.parametrize("radius", [1e39, 1e78])
def test_a_mesh_beyond_float32_is_refused_with_its_size(radius):
    # from about 1e77 the chart sums overflowed: "`texture` must have shape (h, w, 3), got (0, 0, 3)", with warnings
    result = fusion_of(data.astronaut()[:64, :64], np.arange(64 * 64).reshape(64, 64) // 1024)
    with pytest.raises(TexfuseError, match=re.escape(f"`mesh`'s coordinates are too large to map: the largest is {radius:.3g} (at most 3.4e+38")):
        map_texture(primitive("sphere", radius=radius), result)
    assert map_texture(primitive("sphere", radius=1e30), result)[0].texture.size > 0
