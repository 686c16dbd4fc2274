"""End to end: ``texfuse run`` and ``texfuse demo`` into tmp_path, every output checked."""

import json

import pytest
from PIL import Image

from texfuse import load_mesh
from texfuse.cli import main


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    from texfuse.data import focus_stack, photo

    folder = tmp_path_factory.mktemp("inputs")
    paths = []
    for k, img in enumerate(focus_stack(photo("astronaut", 160), 2)):
        paths.append(folder / f"in{k}.png")
        Image.fromarray(img).save(paths[-1])
    return paths


def _run(inputs, out, *extra):
    return main(["run", *map(str, inputs), "--primitive", "cube", "-o", str(out), "--size", "96x80", "-q", *extra])


def _size(path):
    with Image.open(path) as im:
        return im.size


@pytest.fixture(scope="module")
def done(inputs, tmp_path_factory):
    """One run with three lights, shared by the tests that only read its folder."""
    before = [p.read_bytes() for p in inputs]
    out = tmp_path_factory.mktemp("run") / "out"
    assert _run(inputs, out, "--light", "dir:1,-1,-1", "--light", "point:0,2,3", "--light", "dir:0,0,-1") == 0
    return out, before


def test_run_writes_every_output(done):
    out, _ = done
    tmp_path = out.parent
    report = json.loads((out / "report.json").read_text())
    for name in ("intermediate", "segmentation", "decision", "fused"):
        assert _size(out / f"{name}.png") == (160, 160)
    for name in ("unlit", "render_light1", "render_light2", "render_light3", "render_all"):
        assert _size(out / f"{name}.png") == (96, 80)
    w, h = report["mapping"]["atlas_size"]
    assert _size(out / "atlas.png") == (w, h) == _size(out / "model.png")
    assert _size(out / "panel.png")[0] > 500
    for model in ("model.obj", "model.glb"):
        mesh = load_mesh(out / model)
        assert mesh.faces.shape == (12, 3) and mesh.uvs.shape == (12, 3, 2) and mesh.texture.shape == (h, w, 3)
    assert set(report) >= {"parameters", "versions", "timings", "fusion", "mapping", "metrics", "files", "inputs"}
    assert report["fusion"]["regions"] == sum(report["fusion"]["regions_per_input"])
    assert report["mapping"]["charts"] == 6 and report["parameters"]["render"]["size"] == [96, 80]
    assert len(report["parameters"]["lights"]) == 3
    assert all(isinstance(v, float) for v in report["timings"].values())
    assert sorted(report["files"].values()) == sorted(p.name for p in out.iterdir() if p.name != ".texfuse-output")
    assert json.loads((out / ".texfuse-output").read_text())["files"] == sorted(report["files"].values())
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4 and "http" not in html and "src=\"/" not in html
    assert len((out / "regions.csv").read_text().splitlines()) == report["fusion"]["regions"] + 1
    assert not list(tmp_path.glob(".*"))  # nothing staged is left beside the folder


def test_existing_output_needs_overwrite(tmp_path, inputs, capsys):
    out = tmp_path / "out"
    assert _run(inputs, out) == 0
    first = (out / "report.json").stat().st_mtime_ns
    assert _run(inputs, out) == 2
    assert "exists" in capsys.readouterr().err
    assert _run(inputs, out, "--overwrite") == 0
    assert (out / "report.json").stat().st_mtime_ns != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]  # nothing staged or old is left beside it


def test_config_file_and_command_line_override(tmp_path, inputs):
    cfg = tmp_path / "run.toml"
    cfg.write_text(f"""
images = ["{inputs[0]}", "{inputs[1]}"]
primitive = "sphere"
primitive_size = ["subdivisions=1"]
output = "{tmp_path / 'from-config'}"
[fusion]
min_region = 40
select = "entropy"
[mapping]
charts = "triangles"
[render]
size = "64x64"
shading = "flat"
light = ["dir:0,0,-1"]
""")
    assert main(["run", "--config", str(cfg), "-q", "--select", "contrast"]) == 0
    report = json.loads((tmp_path / "from-config" / "report.json").read_text())
    assert report["parameters"]["fusion"]["min_region"] == 40
    assert report["parameters"]["fusion"]["select"] == "contrast"  # the command line wins
    assert report["parameters"]["render"]["shading"] == "flat"
    assert report["mapping"]["charts"] == 80 and len(report["parameters"]["lights"]) == 1


@pytest.mark.parametrize("text, message", [
    ("[fusion]\nmin_regoin = 3\n", "unknown key [fusion] 'min_regoin'"),
    ("[fusion]\nmin_region = 'big'\n", "`min_region` must be an integer >= 0 or auto, got 'big'"),
    ("[render]\nmin_region = 3\n", "key 'min_region' belongs in [fusion]"),
    ("[paint]\ncolour = 1\n", "unknown section [paint]"),
    ("min_region = {a = 1}\n", "`min_region` must be an integer >= 0 or auto, got a dict"),  # not a section
    ("[render]\nshading = 'toon'\n", "must be one of smooth, flat"),
    ("[render]\nlight = []\n", "config '{cfg}': key 'light' is an empty list: give at least one light"),  # was: defaults
    ("this is = = not toml", "not valid TOML"),
])
def test_bad_config_is_refused_naming_the_key(tmp_path, inputs, capsys, text, message):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert _run(inputs, tmp_path / "out", "--config", str(cfg)) == 2
    err = capsys.readouterr().err
    assert message.format(cfg=cfg) in err and err.count("\n") == 1
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args, message", [
    (["--light", "sun:1,2,3"], "unknown kind"),
    (["--tol", "0.5"], "`--tol` must be a finite number > 1"),
    (["--min-region", "-3"], "`--min-region` must be an integer >= 0 or auto, got '-3'"),
    (["--size", "0x10"], "size"),
])
def test_bad_options_exit_2_before_any_work(tmp_path, inputs, capsys, args, message):
    out = tmp_path / "out"
    assert _run(inputs, out, *args) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1 and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.glob(".*"))


def test_missing_inputs(tmp_path, inputs, capsys):
    assert main(["run", str(inputs[0]), "--mesh", str(tmp_path / "none.obj"), "-o", str(tmp_path / "o")]) == 2
    assert main(["run", "--primitive", "cube", "-o", str(tmp_path / "o")]) == 2
    assert main(["run", str(inputs[0]), str(inputs[1]), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and "no images" in err[1] and "--mesh FILE or --primitive" in err[2]


def test_interrupt_leaves_no_partial_output(tmp_path, inputs, monkeypatch, capsys):
    import texfuse.raster

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(texfuse.raster, "render_per_light", interrupted)
    out = tmp_path / "out"
    assert _run(inputs, out) == 130
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_inputs_are_not_modified(done, inputs):
    assert [p.read_bytes() for p in inputs] == done[1]


def test_every_parameter_reaches_the_report(done):
    from texfuse.params import FusionParams, MappingParams, RenderParams, fields_of

    report = json.loads((done[0] / "report.json").read_text())
    for section, cls in (("fusion", FusionParams), ("mapping", MappingParams), ("render", RenderParams)):
        assert set(report["parameters"][section]) == {f.name for f in fields_of(cls)}, section
    assert report["parameters"]["fusion"] == FusionParams().asdict()  # the defaults, as JSON


def test_demo(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["fusion"]["regions"] > 50 and summary["mapping"]["matched_count"] > 0
    assert _size(out / "fused.png") == (512, 512) and _size(out / "render_all.png") == (768, 768)
    assert (out / "render_light2.png").exists() and not (out / "render_light3.png").exists()
    assert load_mesh(out / "model.glb").faces.shape[0] == load_mesh(out / "model.obj").faces.shape[0]
    # differently focused bands: each input supplies regions
    assert all(n > 0 for n in summary["fusion"]["regions_per_input"])


@pytest.mark.parametrize("command, words", [("run", "(required, or output = in the --config file)"), ("map", "(required)"),
                                            ("demo", "(default demo-out)")])
def test_the_help_of_the_output_option_says_what_it_defaults_to(capsys, command, words):
    assert main([command, "--help"]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert f"-o DIR, --output DIR output folder {words}" in out  # demo said "(required)" and wrote demo-out/


def test_json_summary_is_valid_json_when_a_metric_is_nan(tmp_path, capsys):
    import numpy as np

    flat = [tmp_path / "flat0.png", tmp_path / "flat1.png"]
    for p in flat:
        Image.fromarray(np.full((16, 16, 3), 128, np.uint8)).save(p)
    assert main(["run", *map(str, flat), "--primitive", "cube", "--size", "16x16", "-o", str(tmp_path / "o"),
                 "--json"]) == 0

    def refuse(name):
        raise AssertionError(f"{name} is not JSON")  # json.loads would take NaN, as Python writes it

    summary = json.loads(capsys.readouterr().out, parse_constant=refuse)
    assert summary["metrics"]["QABF"] is None  # as report.json has it


def test_a_config_saved_with_a_byte_order_mark_is_read(tmp_path, inputs):
    # as Windows editors save UTF-8; it was "not valid TOML: Invalid statement (at line 1, column 1)"
    cfg = tmp_path / "run.toml"
    cfg.write_bytes(b"\xef\xbb\xbf" + f'images = ["{inputs[0]}", "{inputs[1]}"]\nprimitive = "cube"\n'.encode())
    assert main(["run", "--config", str(cfg), "-q", "--size", "16x16", "-o", str(tmp_path / "o")]) == 0
