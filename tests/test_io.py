import os
import stat

import numpy as np
import pytest
from PIL import Image

from texfuse import TexfuseError
from texfuse._io import atomic_path, save_image, save_text


def test_atomic_path_leaves_nothing_on_error(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError, match="interrupted"):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("interrupted")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_files_get_the_usual_mode(tmp_path):
    path = save_text(tmp_path / "a.txt", "x")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask


def test_save_image_round_trip_and_errors(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (9, 7, 3), dtype=np.uint8)
    for suffix in (".png", ".bmp", ".tif"):
        out = save_image(tmp_path / f"a{suffix}", img)
        assert np.array_equal(np.asarray(Image.open(out)), img)
    with pytest.raises(TexfuseError, match="unknown image format"):
        save_image(tmp_path / "a.xyz", img)
    with pytest.raises(TexfuseError, match="does not exist"):
        save_image(tmp_path / "no" / "a.png", img)
    (tmp_path / "d.png").mkdir()
    with pytest.raises(TexfuseError, match="is a folder"):
        save_image(tmp_path / "d.png", img)
