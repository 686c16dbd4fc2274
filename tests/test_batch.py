"""``texfuse batch``: manifests (TOML, CSV), the local pool and a Dask LocalCluster, failures, resume, interrupts.

The worker processes (a 2-process pool, a 2-process LocalCluster on
127.0.0.1) are started once per module and shared by the tests; each test
writes its own batch folder. Inputs are 48 x 48 crops of scikit-image's
photographs, made here.
"""

import contextlib
import csv
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from texfuse.batch import (RECORDS, _lock, cores, dask_client, plan_batch, process_pool, read_manifest, run_batch)
from texfuse.cli import main
from texfuse.errors import TexfuseError

PHOTOS = ("astronaut", "coffee", "chelsea")
#: every job here: a cube, 32 x 32 renders
DEFAULTS = '[defaults]\nprimitive = "cube"\n[defaults.render]\nsize = "32x32"\n'


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A folder with in/<photo>0.png, in/<photo>1.png (two focus captures of each photo) and a broken PNG."""
    from texfuse.data import focus_stack, photo

    root = tmp_path_factory.mktemp("batch")
    (root / "in").mkdir()
    for name in PHOTOS:
        for k, img in enumerate(focus_stack(photo(name, 48), 2)):
            Image.fromarray(img).save(root / "in" / f"{name}{k}.png")
    (root / "in" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n this is no image")
    return root


@pytest.fixture(scope="module")
def pool():
    with process_pool(2) as p:
        yield p


@pytest.fixture(scope="module")
def client():
    pytest.importorskip("distributed")
    with dask_client("local:2") as c:
        yield c


def toml_job(name, photo, extra=""):
    return f'[[job]]\nname = "{name}"\nimages = ["in/{photo}0.png", "in/{photo}1.png"]\n{extra}\n'


def write_manifest(root: Path, name: str, body: str, defaults: str = DEFAULTS) -> Path:
    path = root / name
    path.write_text(defaults + body)
    return path


def three_jobs(root, name="m.toml"):
    return write_manifest(root, name, toml_job("astro", "astronaut")
                          + toml_job("coffee", "coffee", "[job.fusion]\nmin_region = 10\n")
                          + toml_job("cat", "chelsea", 'primitive = "sphere"\nprimitive_size = ["subdivisions=1"]\n'))


def rows_of(out: Path) -> dict:
    return {r["name"]: r for r in json.loads((out / "batch.json").read_text())["jobs"]}


def csv_rows(out: Path) -> list:
    with open(out / "batch.csv", newline="") as f:
        return list(csv.DictReader(f))


def pixels(path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im)


def listing(folder: Path) -> list:
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------------------
# running

def test_pool_and_dask_give_the_same_folders_counts_and_textures(folder, tmp_path, pool, client):
    jobs = read_manifest(three_jobs(folder, "same.toml"))
    local = run_batch(jobs, tmp_path / "local", pool=pool)
    dask = run_batch(jobs, tmp_path / "dask", client=client)
    assert local.counts == dask.counts == {"done": 3, "failed": 0, "skipped": 0, "interrupted": 0}
    assert local.exit_status == dask.exit_status == 0
    assert listing(tmp_path / "local") == listing(tmp_path / "dask") == [RECORDS, "astro", "batch.csv", "batch.json",
                                                                         "cat", "coffee"]
    for name in ("astro", "coffee", "cat"):
        a, b = tmp_path / "local" / name, tmp_path / "dask" / name
        assert listing(a) == listing(b)
        ra, rb = (json.loads((f / "report.json").read_text()) for f in (a, b))
        assert ra["fusion"] == rb["fusion"] and ra["mapping"] == rb["mapping"]
        assert ra["parameters"] == rb["parameters"] and ra["inputs"] == rb["inputs"]
        for image in ("fused.png", "atlas.png", "render_all.png"):
            assert np.array_equal(pixels(a / image), pixels(b / image)), (name, image)
    keep = ("name", "status", "regions", "mapped_segments", "error")
    la, lb = rows_of(tmp_path / "local"), rows_of(tmp_path / "dask")
    assert {n: [r[k] for k in keep] for n, r in la.items()} == {n: [r[k] for k in keep] for n, r in lb.items()}
    report = json.loads((tmp_path / "local" / "cat" / "report.json").read_text())
    assert la["cat"]["regions"] == report["fusion"]["regions"]
    assert la["cat"]["mapped_segments"] == report["mapping"]["matched_count"]
    assert report["parameters"]["render"]["size"] == [32, 32] and report["mapping"]["charts"] > 6  # the sphere
    assert json.loads((tmp_path / "local" / "coffee" / "report.json").read_text())["parameters"]["fusion"][
        "min_region"] == 10
    # workers x numba threads <= cores, set in each worker before it imported numba
    for r in [*la.values(), *lb.values()]:
        assert r["numba_threads"] == max(1, cores() // 2) and r["peak_rss_mib"] > 50
    # numba read NUMBA_NUM_THREADS when the worker imported it (its config holds the value, not the cores)
    threads = max(1, cores() // 2)
    assert pool.submit(eval, "__import__('numba').config.NUMBA_NUM_THREADS").result() == threads
    assert set(client.run(eval, "__import__('numba').config.NUMBA_NUM_THREADS").values()) == {threads}
    assert len({r["worker"] for r in la.values()}) <= 2
    # no statistical profiler in the workers (7 % of a job's CPU time), and no profile was taken
    settings = "__import__('dask').config.get('distributed.worker.profile.enabled')"
    assert set(client.run(eval, settings).values()) == {False}
    assert client.profile() == client.profile(start=0) and not client.profile().get("children")
    # Dask's default MALLOC_TRIM_THRESHOLD_ (1.5 x slower jobs) is not given to the workers; its thread limits are
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        assert set(client.run(lambda: os.environ.get("MALLOC_TRIM_THRESHOLD_")).values()) == {None}
    assert set(client.run(lambda: os.environ.get("OMP_NUM_THREADS")).values()) == {
        os.environ.get("OMP_NUM_THREADS", str(max(1, cores() // 2)))}


def test_a_job_is_exactly_texfuse_run(folder, tmp_path, pool):
    jobs = read_manifest(write_manifest(folder, "one.toml", toml_job("astro", "astronaut")))
    run_batch(jobs, tmp_path / "out", pool=pool)
    assert main(["run", str(folder / "in/astronaut0.png"), str(folder / "in/astronaut1.png"), "--primitive", "cube",
                 "--size", "32x32", "-o", str(tmp_path / "run"), "-q"]) == 0
    batch, run = tmp_path / "out" / "astro", tmp_path / "run"
    assert listing(batch) == listing(run)
    for image in ("fused.png", "atlas.png", "unlit.png", "render_all.png", "panel.png"):
        assert np.array_equal(pixels(batch / image), pixels(run / image)), image
    rb, rr = (json.loads((f / "report.json").read_text()) for f in (batch, run))
    assert {k: rb[k] for k in ("fusion", "mapping", "parameters", "metrics")} == \
           {k: rr[k] for k in ("fusion", "mapping", "parameters", "metrics")}


def test_a_failing_job_does_not_stop_the_others(folder, tmp_path, pool):
    body = (toml_job("astro", "astronaut") + '[[job]]\nname = "bad"\nimages = ["in/broken.png", "in/coffee0.png"]\n'
            + toml_job("cat", "chelsea"))
    result = run_batch(read_manifest(write_manifest(folder, "failing.toml", body)), tmp_path / "out", pool=pool)
    assert result.exit_status == 1
    assert [r["status"] for r in result.rows] == ["done", "failed", "done"]
    bad = result.rows[1]
    assert "broken.png" in bad["error"] and "\n" not in bad["error"] and bad["regions"] is None
    assert listing(tmp_path / "out") == [RECORDS, "astro", "batch.csv", "batch.json", "cat"]
    rows = csv_rows(tmp_path / "out")
    assert [r["name"] for r in rows] == ["astro", "bad", "cat"]
    assert list(rows[0]) == ["name", "status", "seconds", "regions", "mapped_segments", "error"]
    assert rows[1]["status"] == "failed" and rows[1]["error"] == bad["error"] and rows[1]["regions"] == ""
    assert int(rows[0]["regions"]) == result.rows[0]["regions"] > 0 and float(rows[0]["seconds"]) > 0


def test_a_folder_texfuse_did_not_write_fails_its_job_and_is_kept(folder, tmp_path, pool):
    out = tmp_path / "out"
    (out / "astro").mkdir(parents=True)
    (out / "astro" / "mine.txt").write_text("my notes")
    result = run_batch(read_manifest(three_jobs(folder, "theirs.toml")), out, pool=pool)
    assert [r["status"] for r in result.rows] == ["failed", "done", "done"]
    assert "not written by texfuse" in result.rows[0]["error"]
    assert listing(out / "astro") == ["mine.txt"] and (out / "astro" / "mine.txt").read_text() == "my notes"


def test_resume_skips_finished_jobs_and_force_redoes_them(folder, tmp_path, pool):
    jobs = read_manifest(three_jobs(folder, "resume.toml"))
    out = tmp_path / "out"
    first = run_batch(jobs, out, pool=pool)
    stamps = {n: (out / n / "report.json").stat().st_mtime_ns for n in ("astro", "coffee", "cat")}
    again = run_batch(jobs, out, pool=pool)
    assert [r["status"] for r in again.rows] == ["skipped"] * 3 and again.exit_status == 0
    assert [(r["regions"], r["mapped_segments"]) for r in again.rows] == \
           [(r["regions"], r["mapped_segments"]) for r in first.rows]
    assert {n: (out / n / "report.json").stat().st_mtime_ns for n in stamps} == stamps
    assert [r["status"] for r in csv_rows(out)] == ["skipped"] * 3
    forced = run_batch(jobs, out, pool=pool, force=True)
    assert [r["status"] for r in forced.rows] == ["done"] * 3
    assert all((out / n / "report.json").stat().st_mtime_ns != t for n, t in stamps.items())
    assert listing(out) == [RECORDS, "astro", "batch.csv", "batch.json", "cat", "coffee"]  # nothing staged or old


def test_a_changed_image_or_parameter_is_redone_a_touched_one_is_not(folder, tmp_path, pool):
    import shutil

    local = tmp_path / "in"
    shutil.copytree(folder / "in", local)
    manifest = write_manifest(tmp_path, "m.toml", toml_job("astro", "astronaut") + toml_job("cat", "chelsea")
                              + toml_job("coffee", "coffee"))
    out = tmp_path / "out"
    assert run_batch(read_manifest(manifest), out, pool=pool).exit_status == 0
    before = pixels(out / "astro" / "fused.png")
    os.utime(local / "chelsea0.png", (time.time() + 10, time.time() + 10))  # same content, new time
    img = pixels(local / "astronaut1.png")
    Image.fromarray(np.ascontiguousarray(img[::-1])).save(local / "astronaut1.png")  # new content
    manifest.write_text(manifest.read_text().replace('images = ["in/coffee0.png", "in/coffee1.png"]',
                                                     'images = ["in/coffee0.png", "in/coffee1.png"]\n'
                                                     '[job.fusion]\nselect = "entropy"'))
    planned = {p.job.name: p.action for p in plan_batch(read_manifest(manifest), out)}
    assert planned == {"astro": "redo", "cat": "skip", "coffee": "redo"}
    result = run_batch(read_manifest(manifest), out, pool=pool)
    assert [r["status"] for r in result.rows] == ["done", "skipped", "done"]
    assert not np.array_equal(pixels(out / "astro" / "fused.png"), before)
    assert json.loads((out / "coffee" / "report.json").read_text())["parameters"]["fusion"]["select"] == "entropy"


def test_a_changed_file_the_mesh_reads_changes_the_key(tmp_path):
    from texfuse.batch import job_key

    (tmp_path / "in").mkdir()
    for k in range(2):
        Image.fromarray(np.full((8, 8, 3), 40 * k, np.uint8)).save(tmp_path / "in" / f"astronaut{k}.png")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp_path / "m.mtl").write_text("newmtl a\nmap_Kd t.png\n")
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(tmp_path / "t.png")
    manifest = write_manifest(tmp_path, "m.toml", toml_job("a", "astronaut", 'mesh = "m.obj"'), defaults="")
    key = job_key(read_manifest(manifest)[0].job)
    assert len(key["mesh"]) == 3 and len(key["images"]) == 2
    Image.fromarray(np.ones((4, 4, 3), np.uint8)).save(tmp_path / "t.png")
    assert job_key(read_manifest(manifest)[0].job)["mesh"][:2] == key["mesh"][:2]
    assert job_key(read_manifest(manifest)[0].job)["mesh"][2] != key["mesh"][2]
    os.utime(tmp_path / "in" / "astronaut0.png", (1, 1))  # only the time: the same key
    assert job_key(read_manifest(manifest)[0].job)["images"] == key["images"]


def test_a_record_is_needed_to_skip(folder, tmp_path, pool):
    jobs = read_manifest(write_manifest(folder, "rec.toml", toml_job("astro", "astronaut")))
    out = tmp_path / "out"
    run_batch(jobs, out, pool=pool)
    (out / RECORDS / "astro.json").unlink()  # as if the worker died between the folder and its record
    assert [(p.action, p.reason) for p in plan_batch(jobs, out)] == [("redo", "no record of a finished run")]
    assert run_batch(jobs, out, pool=pool).rows[0]["status"] == "done"
    assert (out / RECORDS / "astro.json").is_file()


def test_cli_batch_csv_manifest_exit_status_and_lines(folder, tmp_path, capsys):
    manifest = folder / "cli.csv"
    manifest.write_text("name,images,primitive,size,min-region\n"
                        "astro,in/astronaut0.png;in/astronaut1.png,cube,32x32,\n"
                        "bad,in/broken.png;in/coffee0.png,cube,32x32,\n"
                        "cat,in/chelsea0.png;in/chelsea1.png,cube,32x32,10\n")
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "-o", str(out), "--workers", "2"]) == 1
    err = capsys.readouterr().err
    assert "done    astro" in err and "failed  bad" in err and "texfuse: 3 jobs: 2 done, 1 failed" in err
    assert "\x1b[" not in err and "\r" not in err  # stderr is not a terminal: no bar
    rows = rows_of(out)
    assert [rows[n]["status"] for n in ("astro", "bad", "cat")] == ["done", "failed", "done"]
    assert all(rows[n]["numba_threads"] == max(1, cores() // 2) for n in ("astro", "cat"))
    assert json.loads((out / "cat" / "report.json").read_text())["parameters"]["fusion"]["min_region"] == 10
    assert main(["batch", str(manifest), "-o", str(out), "--workers", "1", "--json"]) == 1
    summary = json.loads(capsys.readouterr().out)
    assert summary["counts"] == {"done": 0, "failed": 1, "skipped": 2, "interrupted": 0}
    assert [r["status"] for r in summary["jobs"]] == ["skipped", "failed", "skipped"]
    assert main(["batch", str(manifest), "-o", str(out), "--dry-run"]) == 0
    assert capsys.readouterr().out.split() == ["astro", "skip", "finished,", "same", "inputs", "and", "parameters",
                                               "bad", "run", "new",
                                               "cat", "skip", "finished,", "same", "inputs", "and", "parameters"]


def test_cli_batch_on_a_local_cluster(folder, tmp_path, capsys):
    pytest.importorskip("distributed")
    manifest = write_manifest(folder, "cluster.toml", toml_job("astro", "astronaut") + toml_job("cat", "chelsea"))
    out = tmp_path / "out"
    environ = dict(os.environ)
    assert main(["batch", str(manifest), "-o", str(out), "--scheduler", "local:1", "-q"]) == 0
    assert capsys.readouterr().err == ""
    assert dict(os.environ) == environ  # the nanny's pre-spawn variables did not stay in this process
    rows = rows_of(out)
    assert [r["status"] for r in rows.values()] == ["done", "done"]
    assert {r["numba_threads"] for r in rows.values()} == {cores()} and len({r["worker"] for r in rows.values()}) == 1
    assert json.loads((out / "batch.json").read_text())["backend"] == "dask local:1"


def test_a_local_cluster_takes_the_threads_per_worker(folder, tmp_path):
    pytest.importorskip("distributed")
    jobs = read_manifest(write_manifest(folder, "one.toml", toml_job("astro", "astronaut")))
    with dask_client("local:1", threads=1) as c:
        result = run_batch(jobs, tmp_path / "out", client=c, progress=False)
    assert [(r["status"], r["numba_threads"]) for r in result.rows] == [("done", 1)]


def test_a_killed_worker_fails_no_other_job(folder, tmp_path):
    """SIGKILL a worker in the middle of a job: the jobs in flight run again alone, and all finish."""
    body = toml_job("astro", "astronaut") + toml_job("cat", "chelsea")
    jobs = read_manifest(write_manifest(folder, "kill.toml", body))
    out = tmp_path / "out"
    killed = []

    def kill_first_worker():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not killed:
            for owner in out.glob(".*.part/.texfuse-owner"):
                try:
                    pid = json.loads(owner.read_text())["pid"]
                except (OSError, ValueError):
                    continue
                os.kill(pid, signal.SIGKILL)
                killed.append(owner.parent.name)
                return
            time.sleep(0.02)

    watcher = threading.Thread(target=kill_first_worker)
    watcher.start()
    try:
        result = run_batch(jobs, out, workers=2)
    finally:
        watcher.join()
    assert killed, "no job was seen running"
    assert result.counts["done"] == 2 and result.exit_status == 0
    assert listing(out) == [RECORDS, "astro", "batch.csv", "batch.json", "cat"]  # its staged folder is gone


def proc_status(pid: int, key: str) -> str:
    """A field of /proc/PID/status ("" once the process is gone)."""
    try:
        lines = Path(f"/proc/{pid}/status").read_text().splitlines()
    except OSError:
        return ""
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith(key + ":")), "")


def pending(pid: int) -> int:
    """The signals sent to process ``pid`` and not yet delivered (a bit mask, bit n-1 for signal n)."""
    return int(proc_status(pid, "ShdPnd") or "0", 16) | int(proc_status(pid, "SigPnd") or "0", 16)


def wait_for(condition, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.005)


def freeze_two_workers(out: Path, deadline: float) -> list:
    """Stop (SIGSTOP) two pool workers, each in the middle of a job: their staged folders stay until SIGCONT.

    A job is fast, so it is not enough to look for two staged folders at one
    moment: a worker is stopped when its folder is seen, and kept stopped only
    if, once it is stopped, the folder is still there.
    """
    frozen = []
    while time.monotonic() < deadline and len(frozen) < 2:
        for owner in out.glob(".*.part/.texfuse-owner"):
            try:
                pid = json.loads(owner.read_text())["pid"]
            except (OSError, ValueError, KeyError):
                continue
            if pid in frozen:
                continue
            os.kill(pid, signal.SIGSTOP)
            wait_for(lambda: proc_status(pid, "State")[:1] in ("T", ""))
            if owner.parent.is_dir():
                frozen.append(pid)
            else:
                os.kill(pid, signal.SIGCONT)
        time.sleep(0.005)
    return frozen


@pytest.mark.skipif(not Path("/proc/self/status").is_file(), reason="reads signal state from /proc (Linux)")
@pytest.mark.parametrize("how", ["SIGTERM to the batch", "Ctrl-C to the process group"])
def test_interrupt_keeps_finished_jobs_and_leaves_no_partial_folder(folder, tmp_path, how):
    body = "".join(toml_job(f"job{k}", PHOTOS[k % 3]) for k in range(6))
    manifest = write_manifest(tmp_path, "m.toml", body,
                              defaults=DEFAULTS.replace("32x32", "64x64"))
    (tmp_path / "in").symlink_to(folder / "in")
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.Popen([sys.executable, "-m", "texfuse", "batch", str(manifest), "-o", str(out), "--workers", "2",
                             "-q"], env=env, start_new_session=True, stderr=subprocess.PIPE, text=True)
    frozen = []
    try:
        frozen = freeze_two_workers(out, time.monotonic() + 120)
        assert len(frozen) == 2, "the two workers were not seen running jobs"
        signum = signal.SIGTERM if how.startswith("SIGTERM") else signal.SIGINT
        if signum == signal.SIGTERM:
            proc.send_signal(signum)  # the batch then terminates the workers
        else:
            os.killpg(proc.pid, signum)
        for pid in frozen:  # each has the signal waiting, mid-job, before it runs on
            wait_for(lambda: pending(pid) & (1 << (signal.SIGTERM - 1) | 1 << (signal.SIGINT - 1)))
            os.kill(pid, signal.SIGCONT)
        _, err = proc.communicate(timeout=120)
    finally:
        for pid in frozen:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGCONT)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == (143 if how.startswith("SIGTERM") else 130), err
    assert err.strip() == "texfuse: interrupted; no partial output was left", err
    with pytest.raises(ProcessLookupError):  # the workers are gone too
        for _ in range(100):
            os.killpg(proc.pid, 0)
            time.sleep(0.05)
    entries = listing(out)
    print(entries, json.loads((out / "batch.json").read_text()))
    assert not [e for e in entries if e.endswith((".part", ".old")) or ".texfuse-" in e and e != RECORDS]
    rows = rows_of(out)
    assert len(rows) == 6 and {r["status"] for r in rows.values()} <= {"done", "interrupted"}
    assert "interrupted" in {r["status"] for r in rows.values()}
    for name, r in rows.items():
        if r["status"] == "done":
            assert (out / name / "report.json").is_file() and (out / RECORDS / f"{name}.json").is_file()
        else:
            assert name not in entries  # no half-written (or empty reserved) folder
    resumed = run_batch(read_manifest(manifest), out, workers=2)  # picks up where it stopped
    assert {r["name"]: r["status"] for r in resumed.rows} == {
        n: "skipped" if r["status"] == "done" else "done" for n, r in rows.items()}


# ---------------------------------------------------------------------------
# the manifest

def test_csv_manifest_equals_the_toml_one(folder):
    toml = write_manifest(folder, "eq.toml", toml_job("astro", "astronaut", """primitive = "cube"
resize = true
light = ["dir:1,0,0", "point:0,2,3:intensity=0.5"]
[job.fusion]
distances = [1, 2]
select = "entropy"
[job.mapping]
outside_color = "none"
texel_scale = 0.05
[job.render]
ambient = 0.2
size = "40x30"
""") + toml_job("cat", "chelsea", 'primitive = "torus"\nprimitive_size = ["major_sections=12", "minor_sections=6"]'),
        defaults="")
    csv_path = folder / "eq.csv"
    csv_path.write_text(
        "name,images,primitive,primitive_size,resize,light,distances,select,outside-color,texel_scale,ambient,size\n"
        "# a comment line\n"
        'astro,in/astronaut0.png;in/astronaut1.png,cube,,yes,"dir:1,0,0;point:0,2,3:intensity=0.5","1,2",entropy,'
        "none,0.05,0.2,40x30\n"
        "\n"
        "cat,in/chelsea0.png;in/chelsea1.png,torus,major_sections=12;minor_sections=6,,,,,,,,\n")
    a, b = read_manifest(toml), read_manifest(csv_path)
    assert [j.name for j in a] == [j.name for j in b] == ["astro", "cat"]
    assert [j.job for j in a] == [j.job for j in b]
    job = a[0].job
    assert job.fusion.distances == (1.0, 2.0) and job.fusion.resize and job.mapping.outside_color is None
    assert job.render.size == (40, 30) and job.render.ambient == (0.2, 0.2, 0.2) and job.mapping.texel_scale == 0.05
    assert job.images == (str(folder / "in/astronaut0.png"), str(folder / "in/astronaut1.png"))  # manifest's folder
    assert a[1].job.render.size == (768, 768) and a[1].job.lights == ("dir:-1,-1,-1", "point:3,1,3:intensity=0.8")


def test_defaults_and_job_keys_merge(folder):
    mesh = folder / "tri.obj"
    mesh.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    path = write_manifest(folder, "merge.toml", toml_job("a", "astronaut")
                          + toml_job("b", "coffee", 'mesh = "tri.obj"\n[job.fusion]\nmin_region = 5\n'
                                                    '[job.render]\nshading = "flat"\n')
                          + toml_job("c", "chelsea", 'primitive = "sphere"\n'),
                          defaults='[defaults]\nprimitive = "torus"\nprimitive_size = ["major_sections=8"]\n'
                                   '[defaults.fusion]\nmin_region = 40\nselect = "contrast"\n'
                                   '[defaults.render]\nsize = "50x40"\n')
    a, b, c = (bj.job for bj in read_manifest(path))
    assert (a.mesh.primitive, a.mesh.primitive_size, a.fusion.min_region, a.fusion.select, a.render.size) == \
           ("torus", ("major_sections=8",), 40, "contrast", (50, 40))
    assert (b.mesh.mesh, b.mesh.primitive, b.mesh.primitive_size) == (str(mesh), None, ())  # its own object
    assert (b.fusion.min_region, b.fusion.select, b.render.shading, b.render.size) == (5, "contrast", "flat", (50, 40))
    assert (c.mesh.primitive, c.mesh.primitive_size) == ("sphere", ())  # the torus's sizes do not follow


BAD_TOML = [
    # (job tables, defaults, message pattern)
    (toml_job("a", "astronaut") + toml_job("a", "coffee"), DEFAULTS, r"job 'a'.*'name' 'a' is used by job 'a'"),
    (toml_job("a", "astronaut") + toml_job("A", "coffee"), DEFAULTS, r"job 'A'.*'name' 'A' is used by job 'a'"),
    (toml_job("a", "astronaut", "colour = 3"), DEFAULTS, r"job 'a': unknown key 'colour'"),
    (toml_job("a", "astronaut", "[job.fusion]\ncolour = 3"), DEFAULTS, r"job 'a': unknown key \[fusion\] 'colour'"),
    (toml_job("a", "astronaut", "[job.paint]\nx = 1"), DEFAULTS, r"job 'a': unknown section \[paint\]"),
    (toml_job("a", "astronaut", "[job.render]\nmin_region = 3"), DEFAULTS,
     r"job 'a': key 'min_region' belongs in \[fusion\]"),
    (toml_job("a", "astronaut", "[job.fusion]\nmin_region = -1"), DEFAULTS, r"job 'a': `min_region` must be"),
    (toml_job("a", "astronaut", 'seed = "middle"'), DEFAULTS, r"job 'a': `seed` must be one of max, min"),
    (toml_job("a", "astronaut", "[job.render]\nsize = 5.5"), DEFAULTS, r"job 'a': `size` must be"),
    (toml_job("a", "astronaut", "[job.mapping]\nmapping = \"segments\"\npadding = 2"), DEFAULTS,
     r"job 'a': `padding` must be an integer >= 4"),
    (toml_job("a", "astronaut", 'light = ["sun:1,2,3"]'), DEFAULTS, r"job 'a': .*light"),
    (toml_job("a", "astronaut", "light = []"), DEFAULTS, r"job 'a': key 'light' is an empty list"),
    (toml_job("a", "astronaut", 'output = "elsewhere"'), DEFAULTS, r"job 'a': key 'output' is not allowed"),
    (toml_job("a", "astronaut", "overwrite = true"), DEFAULTS, r"job 'a': key 'overwrite' is not allowed.*--force"),
    (toml_job("a", "astronaut"), DEFAULTS.replace("[defaults]", '[defaults]\noutput = "x"'),
     r"\[defaults\]: key 'output' is not allowed"),
    (toml_job("a", "astronaut"), DEFAULTS.replace("[defaults]", "[defaults]\nspeed = 1"),
     r"\[defaults\]: unknown key 'speed'"),
    (toml_job("a", "astronaut"), DEFAULTS.replace("[defaults]", '[defaults]\nname = "x"'),
     r"\[defaults\]: unknown key 'name'"),
    (toml_job("a", "astronaut"), DEFAULTS + "output = 'x'\n", r"\[defaults\]: key 'output' belongs at the top level"),
    ('[[job]]\nimages = ["in/astronaut0.png", "in/astronaut1.png"]\n', DEFAULTS, r"job 1: no 'name'"),
    (toml_job("a/b", "astronaut"), DEFAULTS, r"job 'a/b'.*key 'name' 'a/b' must not hold '/'"),
    (toml_job("..", "astronaut"), DEFAULTS, r"job '\.\.'.*key 'name' '\.\.' must not start with '\.'"),
    (toml_job(".", "astronaut"), DEFAULTS, r"job '\.'.*key 'name' '\.' must not start with '\.'"),
    (toml_job(".hidden", "astronaut"), DEFAULTS, r"job '\.hidden'.*must not start with '\.'"),
    (toml_job("batch.csv", "astronaut"), DEFAULTS, r"job 'batch\.csv'.*key 'name' .*taken by the batch"),
    (toml_job(" a", "astronaut"), DEFAULTS, r"key 'name' ' a' must not start or end with a space"),
    ('[[job]]\nname = 7\nimages = ["in/astronaut0.png", "in/astronaut1.png"]\n', DEFAULTS,
     r"job 1: key 'name' must be a non-empty string, got 7"),
    ('[[job]]\nname = "a"\nimages = ["in/astronaut0.png", "in/nothere.png"]\n', DEFAULTS,
     r"job 'a': key 'images': '.*nothere\.png' does not exist"),
    ('[[job]]\nname = "a"\nimages = ["in/astronaut0.png"]\n', DEFAULTS, r"job 'a': key 'images' holds one image"),
    ('[[job]]\nname = "a"\n', DEFAULTS, r"job 'a': no 'images'"),
    (toml_job("a", "astronaut", 'mesh = "nothere.obj"'), "", r"job 'a': key 'mesh': '.*nothere\.obj' does not exist"),
    (toml_job("a", "astronaut"), "", r"job 'a': no object: give key 'mesh' \(a file\) or 'primitive'"),
    (toml_job("a", "astronaut", 'primitive = "cone"'), "", r"job 'a': `primitive` must be one of"),
    (toml_job("a", "astronaut", 'primitive = "cube"\nprimitive_size = ["radius=2"]'), "",
     r"job 'a': key 'primitive_size': .*radius"),
    (toml_job("a", "astronaut", 'primitive_size = ["radius"]'), DEFAULTS, r"job 'a': key 'primitive_size'"),
    (toml_job("a", "astronaut", 'primitive = "torus"\nprimitive_size = ["major_radius=1e300"]'), "",
     r"job 'a': key 'primitive_size': mesh 'torus': the mesh's coordinates are too large"),  # it ran, and failed
    ('[job]\nname = "a"\n', DEFAULTS, r"'job' must be an array of tables: write \[\[job\]\]"),
    ("", DEFAULTS, r"has no jobs"),
    (toml_job("a", "astronaut"), DEFAULTS + '[extra]\nx = 1\n', r"unknown top-level key 'extra'"),
    (toml_job("a", "astronaut") + "jobs = 1\n", DEFAULTS, r"unknown key 'jobs'"),
    ('[[job]]\nname = "a"\nimages = [1, 2]\n', DEFAULTS, r"job 'a': `images` must be a list of strings"),
    ("[[job]\nname = ", DEFAULTS, r"manifest '.*' is not valid TOML"),
]


@pytest.mark.parametrize("body, defaults, message", BAD_TOML, ids=[m for _, _, m in BAD_TOML])
def test_a_bad_toml_manifest_runs_nothing(folder, tmp_path, capsys, body, defaults, message):
    (tmp_path / "in").symlink_to(folder / "in")
    manifest = write_manifest(tmp_path, "m.toml", body, defaults=defaults)
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and err.startswith("texfuse: error: manifest '"), err
    assert __import__("re").search(message, err), err
    assert not out.exists()


BAD_CSV = [
    ("name,images,primitive,colour\na,in/astronaut0.png;in/astronaut1.png,cube,red\n", r"unknown column 'colour'"),
    ("images,primitive\nin/astronaut0.png;in/astronaut1.png,cube\n", r"no 'name' column"),
    ("name,images,primitive,name\na,in/astronaut0.png;in/astronaut1.png,cube,b\n", r"column 'name' appears twice"),
    ("name,images,primitive,output\na,in/astronaut0.png;in/astronaut1.png,cube,x\n", r"column 'output' is not allowed"),
    ("name,images,primitive,resize\na,in/astronaut0.png;in/astronaut1.png,cube,maybe\n",
     r"job 'a' \(line 2\): key 'resize' must be true or false, got 'maybe'"),
    ("name,images,primitive,min_region\na,in/astronaut0.png;in/astronaut1.png,cube,ten\n",
     r"job 'a' \(line 2\): `min_region` must be"),
    ("name,images,primitive\na,in/astronaut0.png;in/astronaut1.png,cube\na,in/coffee0.png;in/coffee1.png,cube\n",
     r"job 'a' \(line 3\): key 'name' 'a' is used by job 'a'"),
    ("name,images,primitive\na,in/astronaut0.png;in/astronaut1.png,cube,extra\n", r"line 2: 4 cells, but the header"),
    ("name,images,primitive\n,in/astronaut0.png;in/astronaut1.png,cube\n", r"job 1 \(line 2\): no 'name'"),
    ("name,images,primitive\n", r"has no jobs"),
    ("name,images,mesh,primitive\na,in/astronaut0.png;in/astronaut1.png,m.obj,cube\n",
     r"job 'a' \(line 2\): give one of"),
]


@pytest.mark.parametrize("text, message", BAD_CSV, ids=[m for _, m in BAD_CSV])
def test_a_bad_csv_manifest_runs_nothing(folder, tmp_path, capsys, text, message):
    (tmp_path / "in").symlink_to(folder / "in")
    (tmp_path / "m.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    manifest = tmp_path / "m.csv"
    manifest.write_text(text)
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and __import__("re").search(message, err), err
    assert not out.exists()


def test_bad_files_and_options_run_nothing(folder, tmp_path, capsys):
    out = tmp_path / "out"
    good = write_manifest(folder, "good.toml", toml_job("a", "astronaut"))
    cases = [
        (["batch", str(tmp_path / "none.toml"), "-o", str(out)], r"manifest '.*none\.toml' does not exist"),
        (["batch", str(folder / "in" / "astronaut0.png"), "-o", str(out)], r"must be a \.toml or a \.csv file"),
        (["batch", str(good)], r"no output folder"),
        (["batch", str(good), "-o", ""], r"no output folder: .*, not an empty name"),  # an unset $OUT
        (["batch", str(good), "-o", str(out), "--workers", "0"], r"--workers must be an integer >= 1"),
        (["batch", str(good), "-o", str(out), "--workers", "2", "--scheduler", "local:2"], r"not both"),
        (["batch", str(good), "-o", str(out), "--scheduler", "local:0"], r"local:N needs a number of workers N >= 1"),
        (["batch", str(good), "-o", str(tmp_path / "no" / "out")], r"its parent .* does not exist"),
        (["batch", str(good), "-o", str(folder / "in" / "astronaut0.png")], r"is a file"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert __import__("re").search(message, err), (argv, err)
    assert not out.exists() and not (tmp_path / "no").exists()
    with pytest.raises(TexfuseError, match="the output folder is an empty name"):
        run_batch(read_manifest(good), "")


def test_checking_a_manifest_does_not_import_numba(folder, tmp_path):
    # the batch process has no use for it, and with it loaded, an interrupted batch could report leaked semaphores
    manifest = write_manifest(folder, "numba.toml", toml_job("a", "astronaut"))
    code = (f"import sys\nfrom texfuse.batch import read_manifest\nread_manifest({str(manifest)!r})\n"
            "assert 'numba' not in sys.modules, 'numba was imported'\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_a_folder_where_batch_csv_goes_runs_nothing(folder, tmp_path, capsys):
    # the jobs all ran, then writing batch.csv failed: "output 'batch.csv' ... is a folder, not a file"
    out = tmp_path / "out"
    (out / "batch.csv").mkdir(parents=True)
    manifest = write_manifest(folder, "one.toml", toml_job("a", "astronaut"))
    assert main(["batch", str(manifest), "-o", str(out)]) == 2
    assert "batch.csv" in capsys.readouterr().err and listing(out) == ["batch.csv"]


def test_an_input_inside_a_job_folder_is_refused(folder, tmp_path, capsys):
    out = tmp_path / "out"
    (out / "a").mkdir(parents=True)
    Image.open(folder / "in" / "coffee0.png").save(out / "a" / "x.png")
    manifest = write_manifest(tmp_path, "m.toml", toml_job("a", "astronaut").replace(
        "in/astronaut", str(folder / "in" / "astronaut")) + f'[[job]]\nname = "b"\nimages = ["{out}/a/x.png", '
        f'"{folder}/in/coffee1.png"]\n')
    assert main(["batch", str(manifest), "-o", str(out)]) == 2
    assert __import__("re").search(r"job 'b': key 'images': '.*x\.png' is inside the output folder of job 'a'",
                                   capsys.readouterr().err)
    assert listing(out) == ["a"] and listing(out / "a") == ["x.png"]
    batch_csv = tmp_path / "batch.csv"
    batch_csv.write_text("name,images,primitive\nz,in/astronaut0.png;in/astronaut1.png,cube\n")
    (tmp_path / "in").symlink_to(folder / "in")
    assert main(["batch", str(batch_csv), "-o", str(tmp_path)]) == 2
    assert "batch.csv" in capsys.readouterr().err and batch_csv.read_text().startswith("name,images")


def test_a_second_batch_into_the_same_folder_is_refused(folder, tmp_path):
    jobs = read_manifest(write_manifest(folder, "lock.toml", toml_job("a", "astronaut")))
    out = tmp_path / "out"
    (out / RECORDS).mkdir(parents=True)
    with _lock(out):
        with pytest.raises(TexfuseError, match=r"output folder '.*out' is in use by another texfuse batch"):
            run_batch(jobs, out, workers=1)
    assert listing(out) == [RECORDS]


def test_dask_missing_is_one_line_with_the_install_hint(folder, tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    jobs = read_manifest(write_manifest(folder, "nodask.toml", toml_job("a", "astronaut")))
    with pytest.raises(TexfuseError, match=r'^--scheduler needs dask\.distributed.*pip install "texfuse\[dask\]"$'):
        run_batch(jobs, tmp_path / "out", scheduler="local:1")
    assert not (tmp_path / "out").exists()


def test_an_unreachable_scheduler_is_one_line(folder, tmp_path):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")
    jobs = read_manifest(write_manifest(folder, "unreach.toml", toml_job("a", "astronaut")))
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(TexfuseError, match=r"--scheduler 'tcp://127\.0\.0\.1:9': cannot reach the Dask scheduler"):
            run_batch(jobs, tmp_path / "out", scheduler="tcp://127.0.0.1:9")
    assert not (tmp_path / "out").exists()


def test_the_bar_counts_jobs_on_a_terminal():
    import io

    from rich.console import Console

    from texfuse.cli.batch import BatchBar

    text = io.StringIO()
    bar = BatchBar(console=Console(file=text, force_terminal=True, width=120, highlight=False))
    bar({"total": 4, "done": 0, "failed": 0, "skipped": 1, "running": 2, "eta": None}, None)
    bar({"total": 4, "done": 1, "failed": 0, "skipped": 1, "running": 2, "eta": 75.0},
        {"name": "a", "status": "done", "seconds": 3.0, "regions": 5, "mapped_segments": 4, "error": ""})
    bar.bar.refresh()
    shown = text.getvalue()
    bar.close()
    assert "done    a" in shown and "5 regions, 4 mapped" in shown
    assert "1 done, 0 failed, 2 running, 1 skipped" in shown and "about 1:15 left" in shown and "2/4" in shown
    quiet = io.StringIO()
    silent = BatchBar(console=Console(file=quiet, force_terminal=False))
    silent({"total": 1, "done": 0, "failed": 0, "skipped": 0, "running": 1, "eta": None}, None)
    assert silent.bar is None and quiet.getvalue() == ""
