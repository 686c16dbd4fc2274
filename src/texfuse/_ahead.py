"""Compile ahead: on a cold numba cache, a spawned process compiles the mesh side while this one fuses.

The first run compiles every kernel, one after the other, on one core. While
``pipeline.run`` checks the mesh and fuses (those kernels compile here), a
second process runs the steps after the fusion on a small stand-in of the job: the same mesh (or a
small sphere in place of a large one), a made-up 64 x 64 fusion result of the
same types, the job's mapping and render parameters and lights. Its kernels
compile into the shared cache, and this process loads them from there when
it gets to them. Nothing of the stand-in is kept: it works in a temporary
folder that this process makes and removes when the run ends (the helper
removes it itself when this process is killed), and the cache is numba's own
(safe for concurrent writers: each file is written under a temporary name,
then renamed).

It starts only when it can pay: the mesh side's cache is empty and writable,
and the machine has a second core. It is stopped when the run ends, and it
stops itself if this process dies.

The command line starts it sooner (``start_early``, before its own imports):
the process then imports numba and texfuse and readies numba's compiler (about
0.9 s of a core) while this one reads its arguments and makes its data, and it
waits for the job, which ``compile_ahead`` sends it; on a warm cache it is sent
nothing and ends.
"""

from __future__ import annotations

import contextlib
import os

#: what a run that started the process tells the user (``logging``, at INFO: the command line shows it)
FIRST_RUN = "first run: compiling the kernels, once (about 20 s; later runs load them from the cache)"

#: a mesh with more faces than this is stood in for by an icosphere of 5,120 faces
MAX_STAND_IN_FACES = 20_000


def _cold() -> bool:
    """True when the renderer's shading kernel has no cache index yet, in a folder this process may write."""
    try:
        from ._kernels.raster import shade_rows

        cache = shade_rows._cache  # numba's FunctionCache (a private attribute; absent: no cache)
        index, folder = cache._cache_file._index_path, cache._cache_path
    except (AttributeError, ImportError):
        return False
    while not os.path.isdir(folder) and os.path.dirname(folder) != folder:  # numba makes the folder when it saves
        folder = os.path.dirname(folder)
    return not os.path.exists(index) and os.access(folder, os.W_OK)


@contextlib.contextmanager
def compile_ahead(mesh, mapping, render, lights, renders: bool = True, enabled: bool = True):
    """While the block runs, compile the steps after the fusion in a spawned process (see the module docstring).

    Yields the process, or None when none was started.
    """
    process = folder = None
    if enabled and (os.cpu_count() or 1) > 1 and _cold():
        import multiprocessing
        import tempfile

        stand_in = mesh if len(mesh.faces) <= MAX_STAND_IN_FACES else None
        folder = tempfile.mkdtemp(prefix="texfuse-ahead-")  # made here: a terminated helper cannot remove its own
        job = (stand_in, mapping, render, lights, renders, folder)
        process = _give_job(job)
        if process is None:
            process = multiprocessing.get_context("spawn").Process(
                target=_mesh_side, args=job, daemon=True, name="texfuse-compile-ahead")
            try:
                process.start()
            except BaseException:
                _remove(folder)
                raise
    stop_early()  # a process started early and given no job (a warm cache) ends here
    try:
        yield process
    finally:
        if process is not None:
            process.terminate()
            process.join(5.0)
            _remove(folder)


#: the helper started by ``start_early`` and the end of its pipe, until ``compile_ahead`` or ``stop_early``
_early = None


def start_early() -> None:
    """Start the helper now, before this process's imports; it waits for a job from ``compile_ahead``.

    For commands that may compile ahead (the command line's ``demo``, ``run``
    and ``map``). Nothing happens on one core, with the JIT off, or when a
    helper was started already. The caller must call ``stop_early`` before it
    exits (``compile_ahead`` gives the helper its job or ends it).
    """
    global _early
    if (_early is not None or (os.cpu_count() or 1) < 2 or os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
            or _probably_warm()):
        return
    import multiprocessing

    context = multiprocessing.get_context("spawn")
    here, there = context.Pipe()
    process = context.Process(target=_wait_for_job, args=(there,), daemon=True, name="texfuse-compile-ahead")
    process.start()
    there.close()
    _early = (process, here)


def _probably_warm() -> bool:
    """A guess at ``not _cold()`` without importing numba: ``shade_rows`` has a cache index where numba keeps it.

    numba's two usual cache folders (``NUMBA_CACHE_DIR``'s, or the kernels'
    ``__pycache__``), as numba 0.68 names them. Wrong, it costs a warm run
    an idle process (0.5 s of the other core) or a cold one its early start.
    """
    import glob
    import hashlib
    import sys

    kernels = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_kernels")
    cache = os.environ.get("NUMBA_CACHE_DIR")
    folder = (os.path.join(cache, "_kernels_" + hashlib.sha1(kernels.encode()).hexdigest()) if cache
              else os.path.join(kernels, "__pycache__"))
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    return bool(glob.glob(os.path.join(glob.escape(folder), f"raster.shade_rows-*.{tag}.nbi")))


def stop_early() -> None:
    """End a helper ``start_early`` started that has not been given a job (no-op otherwise)."""
    global _early
    if _early is None:
        return
    process, conn = _early
    _early = None
    conn.close()
    process.terminate()
    process.join(5.0)


def _give_job(job):
    """Send ``job`` to the helper ``start_early`` started; its process, or None when there is none (or it died)."""
    global _early
    if _early is None:
        return None
    process, conn = _early
    _early = None
    try:
        conn.send(job)
        conn.close()
    except (OSError, ValueError):  # it has gone: a new process is started
        conn.close()
        process.terminate()
        return None
    return process


def _wait_for_job(conn) -> None:
    """The child of ``start_early``: get ready to compile, then take the job (``_mesh_side``'s arguments).

    The job is read by a thread of its own as soon as it comes, so that the
    watch on the parent knows the job's folder even while this process is
    still importing. The parent ends the process when it has no job for it.
    """
    import signal
    import sys
    import threading

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it stops this process
    job = []
    _watch["reader"] = threading.Thread(target=_read_job, args=(conn, job), daemon=True)
    _watch["reader"].start()
    _watch_parent(None)
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - nothing of this process is shown
    _imports()
    with contextlib.suppress(Exception):  # numba's compiler made ready (private; 0.3 s of the first compile)
        from numba.core.registry import cpu_target

        cpu_target.target_context.refresh()
        cpu_target.typing_context.refresh()
    _watch["reader"].join()
    if job:
        _mesh_side(*job[0])


def _read_job(conn, job: list) -> None:
    """Append the job from ``conn`` to ``job`` and give the watch its folder (nothing on EOF: no job)."""
    try:
        job.append(conn.recv())
        _watch["folder"] = job[0][-1]
    except EOFError:  # the parent closed the pipe: no job
        pass
    finally:
        conn.close()


def _imports() -> None:
    """The modules the helper uses."""
    import numba  # noqa: F401
    import numpy  # noqa: F401

    from . import export, fusion, mapping, mesh, pipeline  # noqa: F401


#: the kernels of the default mapping (``segments`` onto ``planar`` charts) and of the metrics, with the
#: types ``texfuse.mapping`` and ``texfuse.metrics`` call them with, in the opposite order to the run's
#: (``tests/test_compiles.py`` fails when a call's types part from these)
BACKWARDS = [
    ("mapping", "tile_texels", "int64[::1], float64[:, ::1], float64[:, ::1], int64[:, ::1], int64[:, ::1], "
                               "float64[:, :, ::1]"),
    ("mapping", "blend_seams", "int64, int64, int64[::1], float64[:, ::1], float64[:, :, ::1], int64[:, ::1], "
                               "int64[:, ::1], int64, float64, uint8[:, :, ::1], uint8[:, :, ::1]"),
    ("mapping", "fill_atlas", "int64, int64, uint8[:, :, ::1], int32[:, ::1], int64[:, ::1], int64[:, ::1], "
                              "int64[::1], uint8[::1], boolean, int64, boolean, uint8[:, :, ::1]"),
    ("mapping", "shelf_pack", "int64[::1], int64[::1], int64, int64[:, ::1]"),
    ("mapping", "cover_cells", "float64[:, :, ::1], int64[::1], int64[::1], int64, int64, int64, int64, "
                               "float64[:, ::1], float64[:, ::1], int64[::1]"),
    ("mapping", "move_groups", "float64[:, :, ::1], int64[::1], float64[:, ::1], float64[:, ::1], float64[::1]"),
    ("mapping", "group_bounds", "int64[::1], float64[:, :, ::1], float64[:, ::1], float64[:, ::1]"),
    ("mapping", "box_texels", "float64[:, :, ::1], float64[:, ::1], float64[::1], float64, float64[::1], boolean, "
                              "float64[:, :, ::1]"),
    ("mapping", "point_bounds", "float64[:, :, ::1], float64[::1], float64[::1]"),
    ("mapping", "lay_onto", "float64[:, :, ::1], float64, float64[::1], float64[::1], float64[:, ::1], "
                            "float64[:, ::1], float64[:, ::1]"),
    ("charts", "footprint", "float64[:, ::1], int64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
                            "float64[:, ::1]"),
    ("mapping", "cover_islands", "int64[::1], int64[::1], int64[::1], boolean[::1], float64[:, ::1], int64[::1], "
                                 "int64[::1]"),
    ("mapping", "min_cost_assignment", "float64[:, ::1], int64[::1]"),
    ("mapping", "segment_moments", "int32[:, ::1], int64[::1], float64[:, ::1], int64[:, ::1]"),
    ("charts", "footprint_bounds", "float64[:, :, ::1], int64[::1], float64[:, ::1], float64[:, ::1], "
                                   "float64[:, ::1], float64[:, ::1], float64[:, ::1]"),
    ("charts", "chart_axes", "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[::1], float64[::1], "
                             "float64[::1], float64[::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], "
                             "float64[:, ::1]"),
    ("charts", "footprint_moments", "float64[:, :, ::1], float64[::1], int64[::1], float64[:, ::1], "
                                    "float64[:, ::1], float64[:, ::1], float64[:, ::1]"),
    ("charts", "chart_frames", "float64[:, ::1], float64[:, ::1], float64[:, ::1]"),
    ("charts", "chart_sums", "float64[:, :, ::1], float64[:, ::1], float64[::1], int64[::1], float64[::1], "
                             "float64[:, ::1], float64[:, ::1], float64[:, ::1], float64[:, ::1], int64[::1]"),
    ("charts", "grow_planar_charts", "int64[::1], int64[::1], float64[:, ::1], boolean[::1], float64, int64[::1], "
                                     "int64[::1]"),
    ("charts", "link_edges", "int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], int64[::1], int64[::1]"),
    ("charts", "sort_edges", "int64[:, ::1], int64[::1], int64, int64[::1], int64[::1], int64[::1], int64[::1]"),
    ("metrics", "gradient_rows", "int64, int64, int64, float64[:, ::1], float64[:, :, ::1], float64[::1], "
                                 "float64[::1], float64[::1], float64[::1], float64[:, ::1], float64[:, ::1]"),
    ("pixel_fusion", "luma_rows", "int64, int64, uint8[:, :, ::1], float64, float64[:, ::1]"),
]


def _backwards() -> None:
    """Compile ``BACKWARDS``'s kernels for their types, in its order: the run's order, from its end.

    The run gets to the metrics and the mapping right after it has fused,
    and it meets this process there when this one has not finished by then.
    Both compile the kernel where they meet; from there on the run finds the
    kernels after it compiled, so each does a part of what was left. Run
    forward, as the stand-in's steps run, this process would be ahead of the
    run in the same kernels: the two would compile the rest of the step side by
    side, both of them all of it.
    """
    import importlib

    for module, name, types in BACKWARDS:
        # a kernel whose types changed is compiled by its call, later (tests/test_compiles.py checks the list)
        with contextlib.suppress(Exception):
            getattr(importlib.import_module(f"._kernels.{module}", __package__), name).compile(listed_types(types))


def listed_types(types: str) -> tuple:
    """A ``BACKWARDS`` entry's types as the tuple a call compiles for (numba keys its cache by what
    ``compile`` is given: a string would be saved under the string, where the run never looks)."""
    from numba.core.sigutils import normalize_signature

    return tuple(normalize_signature(f"({types},)")[0])  # the comma: a tuple for one argument too


def _remove(folder) -> None:
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


#: the helper's watch on its parent (``_watch_parent``): whether it runs, the folder it removes, and the
#: thread reading the job (``_wait_for_job``), which it lets finish first
_watch = {"started": False, "folder": None, "reader": None}


def _watch_parent(folder) -> None:
    """Remove ``folder`` and exit as soon as the process that started this one is gone (even killed).

    Called again with a folder, it only changes the folder it removes.
    """
    import multiprocessing
    import multiprocessing.connection
    import threading

    if folder is not None:
        _watch["folder"] = folder
    parent = multiprocessing.parent_process()
    if parent is None or _watch["started"]:
        return
    _watch["started"] = True

    def wait():
        multiprocessing.connection.wait([parent.sentinel])
        if _watch["reader"] is not None:  # a job sent just before the parent died is still in the pipe
            _watch["reader"].join(1.0)
        if _watch["folder"] is not None:
            _remove(_watch["folder"])
        os._exit(0)

    threading.Thread(target=wait, daemon=True).start()


def _mesh_side(mesh, mapping, render, lights, renders=True, folder=None) -> None:
    """The child: the renders, exports, mapping, metrics and fusion pictures of a stand-in, in that order.

    With the default mapping, the mapping's and the metrics' kernels are
    compiled kernel by kernel from the run's end of them (``_backwards``)
    before the stand-in is mapped. Its files go to ``folder``, which the
    parent made and removes (a temporary folder of its own when called
    without one).

    The parent needs them in the opposite order, once it has fused: so the
    two meet in the middle when this process has not finished by then, and
    only the kernel where they meet is compiled by both.
    """
    import dataclasses
    import signal
    import sys
    import tempfile
    from pathlib import Path

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it stops this process
    _watch_parent(folder)
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - nothing of this process is shown
    import numba
    import numpy as np

    numba.set_num_threads(1)  # one core: the other is the parent's

    from .export import export_glb, export_obj
    from .fusion import FusionResult
    from .mapping import map_texture
    from .mesh import TexturedMesh, primitive
    from .pipeline import _metrics, render_all, write_fusion

    mesh = primitive("sphere", subdivisions=4) if mesh is None else mesh
    fused = np.random.default_rng(0).integers(0, 256, (64, 64, 3), dtype=np.uint8)
    rows = np.repeat([0, 1, 2, 3], [8, 8, 16, 32])  # regions of several sizes, as segments are
    cols = np.repeat([0, 1], [16, 48])
    labels = (rows[:, None] * 2 + cols[None, :]).astype(np.int32)
    r = int(labels.max()) + 1
    result = FusionResult(fused, np.zeros((64, 64), np.int32), labels, np.zeros((64, 64), bool),
                          np.zeros(r, np.int64), np.ones((2, r)), np.ones((2, r)), fused,
                          transforms=np.repeat(np.eye(3)[None], 2, axis=0))
    textured = TexturedMesh(mesh.vertices, mesh.faces, np.full((len(mesh.faces), 3, 2), 0.5), fused,
                            getattr(mesh, "normals", None))
    normals = dict(shading=render.shading, crease_angle=render.crease_angle)
    with contextlib.nullcontext(folder) if folder is not None else tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        if renders:
            render_all(textured, lights, dataclasses.replace(render, size=(64, 64)))
        export_obj(textured, folder / "model.obj", **normals)
        export_glb(textured, folder / "model.glb", **normals)
        if mapping.mapping == "segments" and mapping.charts == "planar":
            _backwards()
        map_texture(mesh, result, **mapping.kwargs())
        _metrics([fused, fused], fused)
        write_fusion(folder, result)
