"""Nothing lost, ever (issue 8): output folders and files never replace what texfuse did not write."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from texfuse import TexfuseError
from texfuse.cli import main
from texfuse.outputs import OWNER, STAMP, check_output_folder, remove_leftovers, staged_folder


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    """A folder of a user's files: two captures, a mesh and a config."""
    from texfuse.data import focus_stack, photo

    folder = tmp_path_factory.mktemp("photos")
    for k, img in enumerate(focus_stack(photo("astronaut", 64), 2)):
        Image.fromarray(img).save(folder / f"{'ab'[k]}.png")
    (folder / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nf 2 4 3\n")
    return folder


def _snapshot(folder: Path) -> dict:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _run(*args):
    return main(["run", "-q", "--size", "32x32", *map(str, args)])


# --------------------------------------------------------------- 1. --overwrite

def test_overwrite_never_deletes_a_folder_holding_the_inputs(tmp_path, photos, capsys):
    user = tmp_path / "photos"
    user.mkdir()
    for p in photos.iterdir():
        (user / p.name).write_bytes(p.read_bytes())
    before = _snapshot(user)
    assert _run(user / "a.png", user / "b.png", "--mesh", user / "m.obj", "-o", user, "--overwrite") == 2
    err = capsys.readouterr().err
    assert "holds" in err and "an input of this run" in err and err.count("\n") == 1
    assert _snapshot(user) == before


def test_overwrite_never_deletes_a_folder_texfuse_did_not_write(tmp_path, photos, capsys):
    thesis = tmp_path / "thesis"
    thesis.mkdir()
    (thesis / "thesis.tex").write_text("\\documentclass{book}")
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", thesis, "--overwrite") == 2
    assert "was not written by texfuse" in capsys.readouterr().err
    assert (thesis / "thesis.tex").read_text() == "\\documentclass{book}"


def test_overwrite_never_deletes_its_own_config(tmp_path, photos, capsys):
    out = tmp_path / "out"
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 0
    cfg = out / "run.toml"
    cfg.write_text(f'images = ["{photos / "a.png"}", "{photos / "b.png"}"]\nprimitive = "cube"\n')
    assert main(["run", "-q", "--config", str(cfg), "-o", str(out), "--overwrite"]) == 2
    assert "holds" in capsys.readouterr().err and cfg.exists()


def test_overwrite_keeps_files_added_to_a_texfuse_folder(tmp_path, photos, capsys):
    out = tmp_path / "out"
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 0
    (out / "notes.txt").write_text("mine")
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out, "--overwrite") == 2
    assert "did not write (notes.txt)" in capsys.readouterr().err and (out / "notes.txt").exists()


def test_overwrite_replaces_texfuse_output_only_when_complete(tmp_path, photos):
    out = tmp_path / "out"
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 0
    assert json.loads((out / STAMP).read_text())["files"] == sorted(p.name for p in out.iterdir() if p.name != STAMP)
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "sphere", "-o", out, "--overwrite") == 0
    assert json.loads((out / "report.json").read_text())["mesh"] == "primitive sphere"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


@pytest.mark.parametrize("target", [".", ".."])
def test_dot_output_is_refused(tmp_path, photos, monkeypatch, capsys, target):
    monkeypatch.chdir(tmp_path)
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", target, "--overwrite") == 2
    assert "must name a folder" in capsys.readouterr().err


def test_overwrite_of_the_current_folder_is_refused(tmp_path, photos, monkeypatch, capsys):
    out = tmp_path / "out"
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 0
    monkeypatch.chdir(out)
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", str(out), "--overwrite") == 2
    assert "current folder" in capsys.readouterr().err and (out / "report.json").exists()


@pytest.mark.parametrize("overwrite", [False, True])
def test_a_symbolic_link_as_output_folder_is_refused_before_the_run(tmp_path, photos, capsys, overwrite):
    # replacing a link renamed the link into a temporary folder, where a relative link no longer resolved:
    # the finished run then failed ('No such file or directory') and left that folder behind
    real = tmp_path / "real"
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", real) == 0
    before = _snapshot(real)
    for link, target in ((tmp_path / "link", "real"), (tmp_path / "dangling", "nowhere")):
        link.symlink_to(target)
        assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", link,
                    *(["--overwrite"] if overwrite else [])) == 2
        err = capsys.readouterr().err
        assert f"output folder '{link}' is a symbolic link" in err and err.count("\n") == 1, err
    assert _snapshot(real) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dangling", "link", "real"]


# --------------------------------------------------------------- 2. a folder that appears during a run

def test_a_folder_filled_during_the_run_is_kept_and_the_result_is_named(tmp_path, photos, monkeypatch, capsys):
    import texfuse.pipeline

    out = tmp_path / "out"
    real = texfuse.pipeline.write_fusion

    def meanwhile(folder, *args, **kwargs):
        (out / "mine.txt").write_text("mine")  # someone writes into the reserved name during the run
        return real(folder, *args, **kwargs)

    monkeypatch.setattr(texfuse.pipeline, "write_fusion", meanwhile)
    assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 2
    err = capsys.readouterr().err
    assert "was filled by someone else" in err and "the finished result was left in" in err
    assert (out / "mine.txt").read_text() == "mine"
    kept = [p for p in tmp_path.iterdir() if p.name.startswith("out.texfuse-")]
    assert len(kept) == 1 and (kept[0] / "report.json").exists() and str(kept[0]) in err


def test_a_second_run_into_a_reserved_name_fails_at_once(tmp_path):
    out = tmp_path / "out"
    with staged_folder(out) as tmp:
        assert out.is_dir() and not any(out.iterdir())  # the name is reserved while the first runs
        with pytest.raises(TexfuseError, match="exists"):
            check_output_folder(out)
        with pytest.raises(TexfuseError, match="exists"):
            with staged_folder(out):
                pass
        (tmp / "x.txt").write_text("first")
    assert (out / "x.txt").read_text() == "first" and (out / STAMP).exists()


def test_an_interrupted_run_removes_its_reservation_but_never_others_files(tmp_path):
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt, match="stop"):
        with staged_folder(out):
            raise KeyboardInterrupt("stop")
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(KeyboardInterrupt, match="stop"):
        with staged_folder(out):
            (out / "mine.txt").write_text("mine")
            raise KeyboardInterrupt("stop")
    assert [p.name for p in tmp_path.iterdir()] == ["out"] and (out / "mine.txt").exists()


# --------------------------------------------------------------- 3. outputs that are inputs

def test_fuse_refuses_to_overwrite_an_input(tmp_path, photos, capsys):
    a, b = tmp_path / "a.png", tmp_path / "b.png"
    a.write_bytes((photos / "a.png").read_bytes())
    b.write_bytes((photos / "b.png").read_bytes())
    before = b.read_bytes()
    assert main(["fuse", str(a), str(b), "-o", str(b)]) == 2
    assert main(["fuse", str(a), str(b), "-o", str(tmp_path / "." / "b.png")]) == 2  # the same file, another path
    os.link(b, tmp_path / "hard.png")
    assert main(["fuse", str(a), str(b), "-o", str(tmp_path / "hard.png")]) == 2  # samefile, another name
    assert capsys.readouterr().err.count("is one of the inputs") == 3
    assert b.read_bytes() == before


def test_fuse_intermediates_never_replace_an_input(tmp_path, photos, capsys):
    a = tmp_path / "intermediate.png"
    a.write_bytes((photos / "a.png").read_bytes())
    before = a.read_bytes()
    assert main(["fuse", str(a), str(photos / "b.png"), "-o", str(tmp_path / "f.png"),
                 "--save-intermediates", str(tmp_path)]) == 2
    assert "is one of the inputs" in capsys.readouterr().err and a.read_bytes() == before
    assert not (tmp_path / "f.png").exists()


def test_fuse_intermediates_never_replace_the_fused_output(tmp_path, photos, capsys):
    # the fused image was written, then replaced by the intermediate image of the same name (exit 0)
    out = tmp_path / "intermediate.png"
    assert main(["fuse", str(photos / "a.png"), str(photos / "b.png"), "-o", str(out),
                 "--save-intermediates", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"--save-intermediates file '{out}' is the output" in err and err.count("\n") == 1, err
    assert list(tmp_path.iterdir()) == []


def test_render_refuses_to_overwrite_the_models_texture(tmp_path, photos, capsys):
    m = tmp_path / "m"
    assert main(["map", "-q", str(photos / "a.png"), str(photos / "b.png"), "--primitive", "cube", "-o", str(m)]) == 0
    before = (m / "model.png").read_bytes()
    assert main(["render", str(m / "model.obj"), "-o", str(m / "model.png"), "--size", "16x16"]) == 2
    assert main(["render", str(m / "model.obj"), "-o", str(m / "model.png"), "--per-light", "--size", "16x16"]) == 2
    assert capsys.readouterr().err.count("is one of the inputs") == 2
    assert (m / "model.png").read_bytes() == before


# --------------------------------------------------------------- 4. SIGTERM, SIGHUP and SIGKILL

@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_leave_nothing(tmp_path, photos, signum):
    out = tmp_path / "out"
    script = ("import sys, time, texfuse.pipeline as p\n"
              "real = p.write_fusion\n"
              "def slow(*a, **k):\n"
              "    open(sys.argv[1], 'w').close(); time.sleep(60); return real(*a, **k)\n"
              "p.write_fusion = slow\n"
              "from texfuse.cli import main\n"
              "sys.exit(main(sys.argv[2:]))\n")
    flag = tmp_path / "started"
    proc = subprocess.Popen([sys.executable, "-c", script, str(flag), "run", str(photos / "a.png"),
                             str(photos / "b.png"), "--primitive", "cube", "-o", str(out), "-q"],
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 120
        while not flag.exists() and time.time() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert flag.exists(), proc.stderr.read() if proc.poll() is not None else "the run did not start"
        proc.send_signal(signum)
        assert proc.wait(timeout=60) == 128 + signum
    finally:
        proc.kill()
    assert "interrupted" in proc.stderr.read()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["started"]  # no .part folder, no reservation


def test_a_later_run_removes_the_leftovers_of_killed_runs(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    leftover = tmp_path / ".out.abc123.part"
    leftover.mkdir()
    (leftover / "fused.png").write_bytes(b"x" * 1000)
    (leftover / OWNER).write_text(json.dumps({"pid": dead.pid, "start": "1", "reserved": "out"}))
    (tmp_path / "out").mkdir()  # its empty reservation
    alive = tmp_path / ".other.xyz.part"
    alive.mkdir()
    (alive / OWNER).write_text(json.dumps({"pid": os.getpid(), "start": None, "reserved": None}))
    stranger = tmp_path / ".cache.part"  # not texfuse's: no owner file
    stranger.mkdir()
    removed = remove_leftovers(tmp_path)
    assert removed == [leftover]
    assert sorted(p.name for p in tmp_path.iterdir()) == [".cache.part", ".other.xyz.part"]


def test_the_leftovers_of_an_exited_process_not_yet_reaped_are_removed(tmp_path):
    # a worker killed in a process pool is a zombie until the pool reaps it: it does not run
    from texfuse.outputs import _process_start

    zombie = subprocess.Popen([sys.executable, "-c", "pass"])
    try:
        deadline = time.monotonic() + 30
        while Path(f"/proc/{zombie.pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z":
            assert time.monotonic() < deadline, "the child never exited"
            time.sleep(0.01)
        start = Path(f"/proc/{zombie.pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
        leftover = tmp_path / ".out.abc123.part"
        leftover.mkdir()
        (leftover / OWNER).write_text(json.dumps({"pid": zombie.pid, "start": start, "reserved": None}))
        assert _process_start(zombie.pid) is None
        assert remove_leftovers(tmp_path) == [leftover]
    finally:
        zombie.wait()


# --------------------------------------------------------------- umask

def test_output_folders_get_the_usual_permissions(tmp_path, photos):
    old = os.umask(0o022)
    try:
        out = tmp_path / "out"
        assert _run(photos / "a.png", photos / "b.png", "--primitive", "cube", "-o", out) == 0
    finally:
        os.umask(old)
    assert (out.stat().st_mode & 0o777) == 0o755
    assert ((out / "fused.png").stat().st_mode & 0o777) == 0o644


def test_config_paths_are_relative_to_the_config_folder(tmp_path, photos, monkeypatch):
    project = tmp_path / "project"
    (project / "in").mkdir(parents=True)
    for name in ("a.png", "b.png"):
        (project / "in" / name).write_bytes((photos / name).read_bytes())
    (project / "run.toml").write_text('images = ["in/a.png", "in/b.png"]\noutput = "out"\nprimitive = "cube"\n'
                                      '[render]\nsize = "32x32"\n')
    monkeypatch.chdir(tmp_path)  # not the config's folder
    assert main(["run", "-q", "--config", "project/run.toml"]) == 0
    assert (project / "out" / "report.json").exists() and not (tmp_path / "out").exists()


def test_reading_the_inputs_never_modifies_them(tmp_path, photos):
    before = _snapshot(photos)
    assert _run(photos / "a.png", photos / "b.png", "--mesh", photos / "m.obj", "-o", tmp_path / "o") == 0
    assert _snapshot(photos) == before
    assert np.asarray(Image.open(tmp_path / "o" / "fused.png")).shape == (64, 64, 3)
