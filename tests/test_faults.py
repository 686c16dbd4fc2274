"""Every fault is one line and exit 2, checked before the slow work (issue 8, items 5-11 and inputs)."""

import errno
import re
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

import texfuse
from texfuse import TexfuseError, load_images, to_gray
from texfuse.cli import main


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    from texfuse.data import focus_stack, photo

    folder = tmp_path_factory.mktemp("pair")
    paths = []
    for k, img in enumerate(focus_stack(photo("astronaut", 48), 2)):
        paths.append(folder / f"in{k}.png")
        Image.fromarray(img).save(paths[-1])
    return paths


@pytest.fixture(scope="module")
def model(tmp_path_factory):
    """A small textured model file (OBJ + MTL + PNG) to render."""
    from texfuse import TexturedMesh, export_obj, primitive

    cube = primitive("cube")
    tm = TexturedMesh(cube.vertices, cube.faces, cube.vertices[cube.faces][:, :, :2] * 0.25 + 0.5,
                      np.full((4, 4, 3), 150, np.uint8))
    return export_obj(tm, tmp_path_factory.mktemp("model") / "cube.obj")


def test_long_output_names_work(tmp_path, pair):
    name = "x" * 246 + ".png"  # 250 bytes: a legal name, whose temporary name must not be longer than 255
    assert main(["fuse", *map(str, pair), "-o", str(tmp_path / name), "-q"]) == 0
    assert (tmp_path / name).exists() and sorted(p.name for p in tmp_path.iterdir()) == [name]


def _one_line(capsys):
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def _png_header_only(path, width, height):
    """A valid PNG whose header claims width x height (one-colour, as a bomb would), with almost no data."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\x00" * 64))
                     + chunk(b"IEND", b""))
    return path


# --------------------------------------------------------------- 5. no crash in the public API

def test_to_gray_checks_out_and_shape():
    img = np.zeros((4, 4, 3), np.uint8)
    with pytest.raises(TexfuseError, match=r"`out` must be a C-contiguous writeable float64 array of shape \(4, 4\)"):
        to_gray(img, out=np.empty((2, 2)))
    with pytest.raises(TexfuseError, match="float32"):
        to_gray(img, out=np.empty((4, 4), np.float32))
    with pytest.raises(TexfuseError, match=r"must have shape \(H, W\), \(H, W, 3\) or \(H, W, 4\), got \(1, 4, 4, 3\)"):
        to_gray(img[None])
    out = np.empty((4, 4))
    assert to_gray(img, out=out) is out


# --------------------------------------------------------------- 6. decompression bombs

def test_a_decompression_bomb_is_one_line_naming_the_option(tmp_path, pair, capsys):
    bomb = _png_header_only(tmp_path / "bomb.png", 30000, 30000)
    assert bomb.stat().st_size < 1000
    with pytest.raises(TexfuseError, match=r"bomb.png' is 30000x30000 = 900000000 pixels.*--max-pixels"):
        load_images([pair[0], bomb])
    assert main(["fuse", str(pair[0]), str(bomb), "-o", str(tmp_path / "f.png")]) == 2
    assert "--max-pixels" in _one_line(capsys)


def test_the_pixel_limit_is_checked_from_the_header_and_can_be_raised(tmp_path, pair):
    big = _png_header_only(tmp_path / "big.png", 20000, 20000)  # 4e8 pixels: above the default, below Pillow's 2x
    with pytest.raises(TexfuseError, match="more pixels than the limit|pixels, more than the limit"):
        load_images([pair[0], big])
    with pytest.raises(TexfuseError, match="in0.png' is 48x48 = 2304 pixels, more than the limit of 1000"):
        load_images(pair, max_pixels=1000)
    assert len(load_images(pair, max_pixels=2304)) == 2


# --------------------------------------------------------------- 9. file system faults are one line

@pytest.mark.parametrize("code, words", [(errno.ENOSPC, "no space left"), (errno.EROFS, "read-only"),
                                         (errno.ENAMETOOLONG, "too long")])
@pytest.mark.parametrize("command", ["run", "fuse", "map", "render"])
def test_file_system_faults_are_one_line_and_leave_nothing(tmp_path, pair, capsys, monkeypatch, code, words,
                                                           command, model):
    import os

    import texfuse._io

    real = texfuse._io.os.replace

    def full(src, dst):
        if str(dst).endswith(".png"):
            raise OSError(code, os.strerror(code), str(dst))
        return real(src, dst)

    monkeypatch.setattr(texfuse._io.os, "replace", full)
    out = tmp_path / ("f.png" if command in ("fuse", "render") else "out")
    args = {"run": ["--primitive", "cube", "--size", "16x16"], "map": ["--primitive", "cube"], "fuse": [],
            "render": ["--size", "16x16"]}[command]
    inputs = [model] if command == "render" else pair
    assert main([command, *map(str, inputs), "-o", str(out), "-q", *args]) == 2
    assert words in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []  # nothing partial: no temp file, no staged folder, no reservation


@pytest.mark.parametrize("command", ["fuse", "run"])
def test_a_file_system_fault_names_the_output_not_its_temporary_name(tmp_path, pair, capsys, monkeypatch, command):
    import os

    import texfuse._io

    real = texfuse._io.os.replace

    def full(src, dst):  # as the kernel does: the error names the file written, the temporary one
        if str(dst).endswith(".png"):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(src))
        return real(src, dst)

    monkeypatch.setattr(texfuse._io.os, "replace", full)
    out = tmp_path / "f.png" if command == "fuse" else tmp_path / "out"
    args = [] if command == "fuse" else ["--primitive", "cube", "--size", "16x16"]
    assert main([command, *map(str, pair), "-o", str(out), "-q", *args]) == 2
    err = _one_line(capsys)
    # run: a file of the staged folder .out.XXXX.part/ is named as it was to be, in out/
    assert re.search(rf"'{re.escape(str(out))}(/\w+\.png)?': no space left on the device", err), err
    assert ".part" not in err, err


def test_a_read_only_place_for_intermediates_is_refused_before_fusing(tmp_path, pair, capsys, monkeypatch,
                                                                     no_fusion):
    import os

    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(tmp_path / "ro") else real(p, mode))
    (tmp_path / "ro").mkdir()
    assert main(["fuse", *map(str, pair), "-o", str(tmp_path / "f.png"), "--save-intermediates",
                 str(tmp_path / "ro")]) == 2
    assert "is not writable" in _one_line(capsys)


def test_json_to_a_closed_or_full_stdout_is_one_line(tmp_path, pair, capsys, monkeypatch):
    import sys

    class Full:
        def write(self, text):
            raise OSError(errno.ENOSPC, "No space left on device")

        def flush(self):
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(sys, "stdout", Full())
    assert main(["fuse", *map(str, pair), "-o", str(tmp_path / "f.png"), "--json"]) == 2
    assert "--json: cannot write to standard output (no space left on the device)" in _one_line(capsys)
    monkeypatch.setattr(sys, "stdout", None)
    assert main(["fuse", *map(str, pair), "-o", str(tmp_path / "g.png"), "--json"]) == 2
    assert "standard output is closed" in _one_line(capsys)


def test_json_piped_into_head_is_quiet_as_other_output(tmp_path, pair, capsys, monkeypatch):
    import sys

    class Head:  # the reader has gone (texfuse ... --json | head -3)
        def write(self, text):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

        def flush(self):
            raise BrokenPipeError(errno.EPIPE, "Broken pipe")

    monkeypatch.setattr(sys, "stdout", Head())
    assert main(["fuse", *map(str, pair), "-o", str(tmp_path / "f.png"), "--json"]) == 0  # was 2 and an error line
    assert capsys.readouterr().err == "" and (tmp_path / "f.png").exists()


def test_json_of_commands_that_write_no_file_to_a_closed_stdout(tmp_path, pair, capsys, monkeypatch):
    import sys

    manifest = tmp_path / "jobs.csv"
    manifest.write_text(f"name,images,primitive\nj,{pair[0]};{pair[1]},cube\n")
    monkeypatch.setattr(sys, "stdout", None)
    for argv in (["metrics", *map(str, pair), "--fused", str(pair[0]), "--json"],  # was a traceback
                 ["batch", str(manifest), "-o", str(tmp_path / "b"), "--dry-run", "--json"]):
        assert main(argv) == 2
        err = _one_line(capsys)
        assert "--json: standard output is closed" in err and "written" not in err, err  # nothing was written
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jobs.csv"]


def test_a_file_name_with_a_newline_is_still_one_line(tmp_path, capsys):
    missing = tmp_path / "a\nb.png"
    assert main(["fuse", str(missing), str(missing), "-o", str(tmp_path / "f.png")]) == 2
    assert "a\\nb.png" in _one_line(capsys)  # the newline shown as \n, not ending the line


def test_a_config_that_is_not_a_file_is_refused(tmp_path, pair, capsys):
    assert main(["run", "--config", "/dev/zero", "-o", str(tmp_path / "o")]) == 2
    assert "is not a regular file" in _one_line(capsys)
    huge = tmp_path / "huge.toml"
    huge.write_bytes(b"# " + b"x" * (2 << 20))
    assert main(["run", "--config", str(huge), "-o", str(tmp_path / "o")]) == 2
    assert "larger than" in _one_line(capsys)


def test_huge_primitive_sizes_are_refused(tmp_path, pair, capsys):
    assert main(["run", *map(str, pair), "--primitive", "torus", "--primitive-size", "major_sections=1000000",
                 "--primitive-size", "minor_sections=100000", "-o", str(tmp_path / "o")]) == 2
    assert "major_sections" in _one_line(capsys)


@pytest.mark.parametrize("suffix", [".fits", ".blp", ".xbm", ".h5", ".palm"])
def test_an_image_format_pillow_cannot_write_is_refused_before_fusing(tmp_path, pair, capsys, no_fusion, suffix):
    # Pillow knows these suffixes but cannot write an RGB image in them: a KeyError or ValueError traceback
    # (exit 1) or a line without the file name, after the fusion
    out = tmp_path / f"f{suffix}"
    assert main(["fuse", *map(str, pair), "-o", str(out)]) == 2
    assert f"output '{out}': texfuse cannot write {suffix} images" in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_a_primitive_size_given_twice_is_refused(tmp_path, pair, capsys, no_fusion):
    # the last one won, silently
    assert main(["run", *map(str, pair), "--primitive", "torus", "--primitive-size", "major_radius=1",
                 "--primitive-size", "major_radius=2", "-o", str(tmp_path / "o")]) == 2
    assert "--primitive-size 'major_radius=2': major_radius is given twice" in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_during_start_up_is_one_line():
    import subprocess
    import sys

    code = ("import signal, os, builtins\n"
            "real = builtins.__import__\n"
            "def imp(name, *a, **k):\n"
            "    if name == 'argparse': os.kill(os.getpid(), signal.SIGINT)\n"
            "    return real(name, *a, **k)\n"
            "builtins.__import__ = imp\n"
            "from texfuse._entry import main\n"
            "main()\n")
    proc = subprocess.run([sys.executable, "-c", code, "fuse", "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130 and "Traceback" not in proc.stderr and proc.stderr.count("\n") == 1


# --------------------------------------------------------------- 10. checked before the slow work

@pytest.fixture
def no_fusion(monkeypatch):
    import texfuse.fusion

    # texfuse.fuse first: read lazily from texfuse.fusion, it would otherwise be "restored" to the stand-in
    monkeypatch.setattr(texfuse, "fuse", lambda *a, **k: pytest.fail("the fusion ran before the check"))
    monkeypatch.setattr(texfuse.fusion, "fuse", lambda *a, **k: pytest.fail("the fusion ran before the check"))


def test_a_mesh_without_usable_faces_is_refused_before_fusing(tmp_path, pair, capsys, no_fusion):
    line = tmp_path / "line.obj"
    line.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 3 2 1\n")
    assert main(["run", *map(str, pair), "--mesh", str(line), "-o", str(tmp_path / "o")]) == 2
    err = _one_line(capsys)
    assert f"mesh '{line}' has no usable face (2 faces: 2 with zero area)" in err


@pytest.mark.parametrize("command,mesh,size", [
    ("run", "torus", "major_radius=1e300"),  # it was fused, then failed in the atlas: "`texture` must have shape"
    ("map", "sphere", "radius=1e100"),  # under 1e150 it was fused, then the charts overflowed (the same error)
    ("map", "sphere", "radius=1e50"),  # it was fused and mapped, then model.glb refused it (float32)
])
def test_a_mesh_too_large_to_map_is_refused_before_fusing(tmp_path, pair, capsys, no_fusion, command, mesh, size):
    assert main([command, *map(str, pair), "--primitive", mesh, "--primitive-size", size,
                 "-o", str(tmp_path / "o")]) == 2
    assert (f"mesh '{mesh}': the mesh's coordinates are too large to export: the largest is "
            f"{float(size.split('=')[1]):.3g} (at most 3.4e+38") in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_projection_mesh_without_uvs_is_refused_before_fusing(tmp_path, pair, capsys, no_fusion):
    assert main(["run", *map(str, pair), "--primitive", "cube", "--mapping", "uv", "--projection", "mesh",
                 "-o", str(tmp_path / "o")]) == 2
    assert "has no UVs of its own" in _one_line(capsys)


@pytest.mark.parametrize("args, message", [
    (["--ssaa", "0"], "`--ssaa` must be an integer in 1..16, got '0'"),
    (["--ambient", "-1"], "`--ambient` must be one number or three numbers in 0..100, got ['-1']"),
    (["--shininess", "0"], "`--shininess` must be a finite number > 0"),
    (["--background", "0", "0", "300"], "`--background` must be three numbers in 0..255"),
    (["--feather", "1e6"], "`--feather` must be a finite number in 0..256, got '1e6'"),
    (["--smooth-passes", "10000000"], "`--smooth-passes` must be an integer in 0..100"),
    (["--dam-width", "1000000"], "`--dam-width` must be an integer in 0..64"),
    (["--distances", "1", "nan"], "`--distances` must be one or more finite numbers"),
])
def test_bad_options_are_refused_before_fusing(tmp_path, pair, capsys, no_fusion, args, message):
    assert main(["run", *map(str, pair), "--primitive", "cube", "-o", str(tmp_path / "o"), *args]) == 2
    assert message in _one_line(capsys)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("spec", ["dir:0,0,0", "dir:nan,1,1", "point:1,1,1:intensity=inf"])
def test_a_bad_light_is_named(tmp_path, pair, model, capsys, no_fusion, spec):
    manifest = tmp_path / "jobs.csv"
    manifest.write_text(f"name,images,primitive,light\nj,{pair[0]};{pair[1]},cube,\"{spec}\"\n")
    for argv, where in ((["run", *map(str, pair), "--primitive", "cube", "-o", str(tmp_path / "o")], ""),
                        (["render", str(model), "-o", str(tmp_path / "r.png")], ""),
                        (["batch", str(manifest), "-o", str(tmp_path / "b"), "--dry-run"], "job 'j' (line 2): ")):
        assert main([*argv, "--light", spec] if argv[0] != "batch" else argv) == 2
        assert f"{where}light '{spec}': " in _one_line(capsys)  # was "DirectionalLight `direction` must not ..."
    assert sorted(p.name for p in tmp_path.iterdir()) == ["jobs.csv"]


def test_overwrite_onto_a_folder_it_cannot_replace_is_refused_before_fusing(tmp_path, pair, capsys, monkeypatch,
                                                                            request):
    import os

    out = tmp_path / "out"
    assert main(["run", *map(str, pair), "--primitive", "cube", "--size", "16x16", "-o", str(out), "-q"]) == 0
    request.getfixturevalue("no_fusion")
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode: False if str(p) == str(out) else real(p, mode))
    assert main(["run", *map(str, pair), "--primitive", "cube", "-o", str(out), "--overwrite"]) == 2
    assert "cannot be replaced" in _one_line(capsys)


def test_library_unbounded_parameters_have_bounds():
    img = np.zeros((8, 8), np.uint8)
    for kw, name in ((dict(feather=1e6), "feather"), (dict(smooth_passes=10**7), "smooth_passes"),
                     (dict(dam_width=10**6), "dam_width")):
        with pytest.raises(TexfuseError, match=f"`{name}` must be"):
            texfuse.fuse([img, img], **kw)


# --------------------------------------------------------------- 11. errors read well

def test_usage_errors_are_one_line_with_a_pointer_to_help(capsys):
    assert main(["run", "--no-such-option"]) == 2
    err = _one_line(capsys)
    assert err.startswith("texfuse: error: run: unrecognized arguments: --no-such-option")
    assert "(see `texfuse run --help`)" in err
    assert main(["fuse"]) == 2
    assert "the following arguments are required" in _one_line(capsys)


def test_numbers_print_as_numbers():
    with pytest.raises(TexfuseError, match=r"`tol` must be a finite number > 1 and <= 1000000, got 1.0$"):
        texfuse.map_texture(texfuse.primitive("cube"), None, tol=np.float64(1.0))


def test_a_float_rgb_tiff_is_read_not_refused(tmp_path):
    import tifffile

    rng = np.random.default_rng(0)
    img = rng.random((6, 5, 3)).astype(np.float32)
    tifffile.imwrite(tmp_path / "f.tif", img, photometric="rgb")
    out = load_images([tmp_path / "f.tif"], allow_single=True)[0]
    assert out.dtype == np.uint16 and np.array_equal(out, np.rint(img.astype(np.float64) * 65535))
    tifffile.imwrite(tmp_path / "g.tif", img * 255, photometric="rgb")
    with pytest.raises(TexfuseError, match=r"g.tif' is a float image with values .* must be in \[0, 1\]"):
        load_images([tmp_path / "g.tif"], allow_single=True)


# --------------------------------------------------------------- inputs as users expect

def test_exif_orientation_is_applied_to_every_input(tmp_path):
    rng = np.random.default_rng(3)
    a = rng.integers(0, 256, (6, 9, 3), dtype=np.uint8)
    plain, turned = tmp_path / "plain.png", tmp_path / "turned.jpg"
    Image.fromarray(np.ascontiguousarray(np.rot90(a, 1))).save(plain)  # as shown: rotated
    im = Image.fromarray(a)
    exif = im.getexif()
    exif[0x0112] = 8  # "rotate 90 counter-clockwise to show"
    im.save(turned, exif=exif, quality=100, subsampling=0)
    images = load_images([plain, turned])
    assert images[0].shape == images[1].shape == (9, 6, 3)
    assert np.abs(images[0].astype(int) - images[1]).mean() < 3  # the same picture (up to JPEG)


def test_float_images_follow_scikit_image():
    rng = np.random.default_rng(4)
    a = rng.random((5, 6, 3))
    b = rng.random((5, 6, 3))
    result = texfuse.fuse([a, b], min_region=0)
    assert result.fused.max() > 200  # 0..1 floats are not rounded to black
    np.testing.assert_allclose(to_gray(a), (0.299 * a[..., 0] + 0.587 * a[..., 1] + 0.114 * a[..., 2]) * 255,
                               atol=255 / 65535)
    with pytest.raises(TexfuseError, match=r"`images\[1\]` is a float image with values 0.0839.*1.968.*; float images must be in \[0, 1\]"):
        texfuse.fuse([a, a * 2])


def test_16_bit_colour_png_keeps_16_bits(tmp_path):
    import cv2

    rng = np.random.default_rng(5)
    a = rng.integers(0, 65536, (7, 5, 3), dtype=np.uint16)
    cv2.imwrite(str(tmp_path / "a.png"), a[:, :, ::-1])
    got = load_images([tmp_path / "a.png"], allow_single=True)[0]
    assert got.dtype == np.uint16 and np.array_equal(got, a)


def test_multi_frame_images_are_warned_about(tmp_path, caplog):
    frames = [Image.fromarray(np.full((4, 4), v, np.uint8)) for v in (10, 200)]
    frames[0].save(tmp_path / "two.tif", save_all=True, append_images=frames[1:])
    frames[0].save(tmp_path / "two.gif", save_all=True, append_images=frames[1:])
    with caplog.at_level("WARNING", logger="texfuse"):
        images = load_images([tmp_path / "two.tif", tmp_path / "two.gif"])
    assert caplog.text.count("has 2 frames; only the first is used") == 2
    assert images[0][0, 0] == 10
