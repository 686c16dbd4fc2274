"""Compile ahead: on a cold numba cache, a spawned process compiles the mesh side while this one fuses.

The first run compiles every kernel, one after the other, on one core. While
``pipeline.run`` checks the mesh and fuses (those kernels compile here), a
second process runs the steps after the fusion on a small stand-in of the job: the same mesh (or a
small sphere in place of a large one), a made-up 64 x 64 fusion result of the
same types, the job's mapping and render parameters and lights. Its kernels
compile into the shared cache, and this process loads them from there when
it gets to them. Nothing of the stand-in is kept: it works in a temporary
folder, and the cache is numba's own (safe for concurrent writers: each file
is written under a temporary name, then renamed).

The stand-in's steps (``STEPS``) are shared out between the two processes:
the second process takes them from the front (the renders and the mapping,
the long ones), and the run, once it has fused, takes the ones nobody has
begun from the back (``Helper.finish``), then waits for the other process to
end the step it is in. So neither compiles a step the other has begun, and
the two end close together.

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


#: the stand-in's steps: the second process takes them from the front, the run from the back. The
#: renders come first: the mapping begins with the mesh checks, whose kernels the run compiles first
#: itself; the small steps come last, for the run to take
STEPS = ("render", "map", "export_obj", "export_glb", "write_fusion", "metrics")


class Helper:
    """The compile-ahead process of a run, and the stand-in steps the two share (``STEPS``)."""

    def __init__(self, process, claims, job):
        self.process, self.claims, self.job = process, claims, job

    @property
    def pid(self) -> int:
        return self.process.pid

    def finish(self, timeout: float = 60.0) -> None:
        """Run the steps the other process has not begun, from the back, then wait for it to end its own.

        The steps run on the stand-in, quietly (no log, no warnings), and a
        step that fails is passed over: they only compile what the run's own
        steps call next. After ``timeout`` seconds the run goes on without the
        other process (it then compiles what is left itself).
        """
        import logging
        import tempfile
        import warnings
        from pathlib import Path

        quiet = logging.getLogger("texfuse")
        with tempfile.TemporaryDirectory(prefix="texfuse-ahead-") as tmp, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            steps = None
            while (i := _claim(self.claims, front=False)) is not None:
                steps = steps or _stand_in(*self.job, Path(tmp))
                disabled, quiet.disabled = quiet.disabled, True
                try:
                    steps[STEPS[i]]()
                except Exception:  # noqa: BLE001 - a warm-up only: the run's own step will say what is wrong
                    pass
                finally:
                    quiet.disabled = disabled
        self.process.join(timeout)


def _claim(claims, front: bool):
    """The index of the next step nobody has taken, from the front or the back of ``STEPS``, or None."""
    with claims.get_lock():
        if claims[0] >= claims[1]:
            return None
        if front:
            claims[0] += 1
            return claims[0] - 1
        claims[1] -= 1
        return claims[1]


@contextlib.contextmanager
def compile_ahead(mesh, mapping, render, lights, renders: bool = True, enabled: bool = True):
    """While the block runs, compile the steps after the fusion in a spawned process (see the module docstring).

    Yields a :class:`Helper`, or None when no process was started. Once it
    has fused, the run calls ``Helper.finish``.
    """
    helper = None
    if enabled and (os.cpu_count() or 1) > 1 and _cold():
        import multiprocessing

        context = multiprocessing.get_context("spawn")
        job = (mesh if len(mesh.faces) <= MAX_STAND_IN_FACES else None, mapping, render, lights, renders)
        claims = context.Array("i", [0, len(STEPS)])  # [the next step from the front, the end of the steps left]
        process = context.Process(target=_mesh_side, args=(*job, claims), daemon=True, name="texfuse-compile-ahead")
        process.start()
        helper = Helper(process, claims, job)
    try:
        yield helper
    finally:
        if helper is not None:
            helper.process.terminate()
            helper.process.join(5.0)


def _watch_parent() -> None:
    """Exit as soon as the process that started this one is gone (even killed)."""
    import multiprocessing
    import multiprocessing.connection
    import threading

    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def wait():
        multiprocessing.connection.wait([parent.sentinel])
        os._exit(0)

    threading.Thread(target=wait, daemon=True).start()


def _stand_in(mesh, mapping, render, lights, renders, folder) -> dict:
    """The steps of ``STEPS`` on a stand-in of the job (see the module docstring), writing into ``folder``."""
    import dataclasses

    import numpy as np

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
    return {
        "map": lambda: map_texture(mesh, result, **mapping.kwargs()),
        "render": lambda: render_all(textured, lights, dataclasses.replace(render, size=(64, 64))) if renders else None,
        "export_obj": lambda: export_obj(textured, folder / "model.obj", **normals),
        "export_glb": lambda: export_glb(textured, folder / "model.glb", **normals),
        "write_fusion": lambda: write_fusion(folder, result),
        "metrics": lambda: _metrics([fused, fused], fused),
    }


def _mesh_side(mesh, mapping, render, lights, renders=True, claims=None) -> None:
    """The child: the steps of ``STEPS`` on the stand-in, from the front, until none is left (``claims``).

    Without ``claims`` (a test), all of them.
    """
    import multiprocessing
    import signal
    import sys
    import tempfile
    from pathlib import Path

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it stops this process
    _watch_parent()
    sys.stdout = sys.stderr = open(os.devnull, "w")  # noqa: SIM115 - nothing of this process is shown
    import numba

    numba.set_num_threads(1)  # one core: the other is the parent's
    claims = multiprocessing.Array("i", [0, len(STEPS)]) if claims is None else claims
    with tempfile.TemporaryDirectory(prefix="texfuse-ahead-") as tmp:
        steps = _stand_in(mesh, mapping, render, lights, renders, Path(tmp))
        while (i := _claim(claims, front=True)) is not None:
            steps[STEPS[i]]()
