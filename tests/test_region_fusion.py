import numpy as np
import pytest

from texfuse import TexfuseError
from texfuse.region_fusion import choose_regions, fused_texture, region_table, table_csv


def test_choose_both_hand_worked():
    contrast = np.array([[4.0, 0.0, 1.0], [2.0, 0.0, 1.0]])
    entropy = np.array([[1.0, 0.0, 2.0], [3.0, 0.0, 2.0]])
    # region 0: 1 + 1/3 vs 1/2 + 1 -> input 1; region 1: all zero -> tie -> 0; region 2: tie -> 0
    assert choose_regions(contrast, entropy).tolist() == [1, 0, 0]
    assert choose_regions(contrast, entropy, "contrast").tolist() == [0, 0, 0]
    assert choose_regions(contrast, entropy, "entropy").tolist() == [1, 0, 0]
    with pytest.raises(TexfuseError, match="`select`"):
        choose_regions(contrast, entropy, "variance")


def test_fused_texture_takes_each_region_from_its_input():
    colour = np.stack([np.full((2, 3, 3), 10, np.uint8), np.full((2, 3, 3), 200, np.uint8)])
    labels = np.array([[0, 0, 1], [2, 2, 1]], np.int32)
    out = fused_texture(colour, labels, np.array([1, 0, 1]))
    assert out[..., 0].tolist() == [[200, 200, 10], [200, 200, 10]]


def test_feather_blends_only_near_borders():
    colour = np.stack([np.zeros((40, 40, 3), np.uint8), np.full((40, 40, 3), 255, np.uint8)])
    labels = np.zeros((40, 40), np.int32)
    labels[:, 20:] = 1
    hard = fused_texture(colour, labels, np.array([0, 1]))
    soft = fused_texture(colour, labels, np.array([0, 1]), feather=2.0)
    assert np.array_equal(hard[:, :10], soft[:, :10]) and np.array_equal(hard[:, 30:], soft[:, 30:])
    assert 0 < soft[5, 19, 0] < 255 and 0 < soft[5, 20, 0] < 255


def test_region_table_and_csv():
    labels = np.array([[0, 0, 1], [2, 2, 1]], np.int32)
    c = np.array([[1.0, 2.0, 3.0], [0.5, 0.5, 0.5]])
    t = region_table(labels, np.array([0, 1, 0]), c, c * 2)
    assert t["area"].tolist() == [2, 2, 2]
    assert [t[k].tolist() for k in ("row0", "col0", "row1", "col1")] == [[0, 0, 1], [0, 2, 0], [1, 2, 2], [2, 3, 2]]
    assert t["centroid_col"].tolist() == [0.5, 2.0, 0.5]
    csv = table_csv(t).splitlines()
    assert csv[0].startswith("region,area,row0,col0,row1,col1,centroid_row,centroid_col,angle,elongation,choice,contrast_0")
    assert csv[2].split(",")[:3] == ["1", "2", "0"] and len(csv) == 4
