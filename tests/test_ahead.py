"""Compile ahead (texfuse._ahead): a first run compiles the mesh side in a second process."""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1", reason="nothing compiles without the JIT")

MESH_SIDE = ("raster", "mapping", "geometry", "charts", "metrics", "pictures")


def _env(cache: Path) -> dict:
    return dict(os.environ, NUMBA_CACHE_DIR=str(cache), PYTHONPATH=os.pathsep.join(sys.path))


def test_the_stand_in_compiles_every_kernel_of_the_demos_mesh_side(tmp_path):
    cache = tmp_path / "cache"
    script = """
from texfuse._ahead import _cold, _mesh_side, _probably_warm
from texfuse.lights import parse_light
from texfuse.mesh import primitive
from texfuse.params import MappingParams, RenderParams
from texfuse.pipeline import DEFAULT_LIGHTS, RUN_SIZE
assert _cold() and not _probably_warm()
_mesh_side(primitive("torus"), MappingParams(), RenderParams(size=RUN_SIZE), [parse_light(x) for x in DEFAULT_LIGHTS])
"""
    subprocess.run([sys.executable, "-c", script], env=_env(cache), check=True, timeout=600)
    check = "from texfuse._ahead import _cold, _probably_warm; assert not _cold() and _probably_warm()"
    assert subprocess.run([sys.executable, "-c", check], env=_env(cache), timeout=120).returncode == 0
    # the demo then compiles only the fusion's kernels: the mesh side loads from the cache
    done = subprocess.run([sys.executable, "-m", "texfuse", "demo", "-q", "-o", str(tmp_path / "demo")],
                          env=dict(_env(cache), NUMBA_DEBUG_CACHE="1"), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    compiled = set(re.findall(r"data saved to '[^']*/(\w+)\.\w+-\d+\.py", done.stdout + done.stderr))
    assert compiled, "nothing compiled: the fusion's kernels should have"
    assert not compiled & set(MESH_SIDE), compiled


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads process states from /proc (Linux)")
@pytest.mark.parametrize("early", [False, True], ids=["started-by-the-run", "started-early"])
def test_the_helper_process_ends_with_the_run_and_when_the_run_is_killed_and_leaves_no_folder(tmp_path, early):
    script = """
import sys, time
from texfuse import _ahead
from texfuse.mesh import primitive
from texfuse.params import MappingParams, RenderParams
if sys.argv[2] == "True":
    _ahead.start_early()
    early = _ahead._early[0].pid
with _ahead.compile_ahead(primitive("cube"), MappingParams(), RenderParams(), []) as child:
    print(child.pid if child else -1, flush=True)
    if sys.argv[2] == "True":
        assert child.pid == early, "the process started early is given the job"
    time.sleep(120 if sys.argv[1] == "kill" else 3)  # 3 s: the helper is compiling, its folder in use
print("ended", flush=True)
"""
    for how in ("end", "kill"):
        tmp = tmp_path / how / "tmp"
        tmp.mkdir(parents=True)
        proc = subprocess.Popen([sys.executable, "-c", script, how, str(early)],
                                env=dict(_env(tmp_path / how), TMPDIR=str(tmp)), stdout=subprocess.PIPE, text=True)
        try:
            pid = int(proc.stdout.readline())
            assert pid > 0, "no helper process on an empty cache"
            assert list(tmp.glob("texfuse-ahead-*")), "the helper's folder is made before it starts"
            if how == "kill":
                os.kill(proc.pid, signal.SIGKILL)
            proc.wait(60)
            deadline = time.monotonic() + 30
            while _alive(pid) and time.monotonic() < deadline:
                time.sleep(0.05)
            assert not _alive(pid), f"the helper process outlived its run ({how})"
            assert not list(tmp.glob("texfuse-ahead-*")), f"the helper's folder outlived the run ({how})"
        finally:
            if proc.poll() is None:
                proc.kill()


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"  # a zombie has ended; its (dead) parent has not reaped it


def test_a_first_run_says_why_it_is_slow_once_its_checks_have_passed(tmp_path, monkeypatch, caplog):
    import logging

    import numpy as np

    import texfuse._ahead as ahead
    from texfuse import TexfuseError
    from texfuse.mesh import primitive
    from texfuse.pipeline import run

    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (48, 40, 3), dtype=np.uint8) for _ in range(2)]
    monkeypatch.setattr(ahead, "_cold", lambda: True)  # as on an empty numba cache
    caplog.set_level(logging.INFO, logger="texfuse")
    with pytest.raises(TexfuseError, match="only one image given"):
        run(images[:1], primitive("cube"), tmp_path / "bad", compile_ahead=True)  # refused: nothing said
    assert ahead.FIRST_RUN not in caplog.text
    run(images, primitive("cube"), tmp_path / "cold", compile_ahead=True, render={"size": (32, 32)})
    assert caplog.text.count(ahead.FIRST_RUN) == 1
    caplog.clear()
    monkeypatch.setattr(ahead, "_cold", lambda: False)
    run(images, primitive("cube"), tmp_path / "warm", compile_ahead=True, render={"size": (32, 32)})
    assert ahead.FIRST_RUN not in caplog.text


def test_the_command_line_starts_the_helper_early_for_the_commands_that_compile_ahead():
    from texfuse._entry import _compiles_ahead

    assert _compiles_ahead(["demo"]) and _compiles_ahead(["run", "job.toml", "-q"])
    assert _compiles_ahead(["map", "job.toml"])
    assert not _compiles_ahead(["demo", "--help"]) and not _compiles_ahead(["run", "-h"])
    assert not _compiles_ahead(["fuse", "a.png", "b.png"]) and not _compiles_ahead(["batch", "jobs"])
    assert not _compiles_ahead([]) and not _compiles_ahead(["--version"])


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="reads process states from /proc (Linux)")
@pytest.mark.skipif((os.cpu_count() or 1) < 2, reason="no helper on one core")
def test_a_helper_started_early_ends_when_the_run_has_no_job_for_it(tmp_path, monkeypatch):
    import texfuse._ahead as ahead
    from texfuse.mesh import primitive
    from texfuse.params import MappingParams, RenderParams

    monkeypatch.setattr(ahead, "_probably_warm", lambda: False)  # the guess got it wrong, or the cache was cold then
    monkeypatch.setattr(ahead, "_cold", lambda: False)  # a warm cache: nothing to compile
    ahead.start_early()
    process = ahead._early[0]
    assert _alive(process.pid)
    with ahead.compile_ahead(primitive("cube"), MappingParams(), RenderParams(), []) as child:
        assert not child
        assert ahead._early is None
        deadline = time.monotonic() + 30
        while _alive(process.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(process.pid), "the helper started early outlived a warm run's start"
    ahead.start_early()
    process = ahead._early[0]
    ahead.stop_early()  # as the command line does when it ends before any run (a usage error)
    assert ahead._early is None and not process.is_alive()
