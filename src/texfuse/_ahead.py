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
        process = multiprocessing.get_context("spawn").Process(
            target=_mesh_side, args=(stand_in, mapping, render, lights, renders, folder), daemon=True,
            name="texfuse-compile-ahead")
        try:
            process.start()
        except BaseException:
            _remove(folder)
            raise
    try:
        yield process
    finally:
        if process is not None:
            process.terminate()
            process.join(5.0)
            _remove(folder)


def _remove(folder) -> None:
    import shutil

    shutil.rmtree(folder, ignore_errors=True)


def _watch_parent(folder) -> None:
    """Remove ``folder`` and exit as soon as the process that started this one is gone (even killed)."""
    import multiprocessing
    import multiprocessing.connection
    import threading

    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def wait():
        multiprocessing.connection.wait([parent.sentinel])
        if folder is not None:
            _remove(folder)
        os._exit(0)

    threading.Thread(target=wait, daemon=True).start()


def _mesh_side(mesh, mapping, render, lights, renders=True, folder=None) -> None:
    """The child: the renders, exports, mapping, metrics and fusion pictures of a stand-in, in that order.

    Its files go to ``folder``, which the parent made and removes (a
    temporary folder of its own when called without one).

    The parent needs them in the opposite order, once it has fused: so the
    two meet in the middle when this process has not finished by then, and
    only the step where they meet can be compiled by both.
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
        map_texture(mesh, result, **mapping.kwargs())
        _metrics([fused, fused], fused)
        write_fusion(folder, result)
