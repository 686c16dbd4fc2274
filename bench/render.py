"""Benchmark of texfuse.render against OpenGL (moderngl on Mesa llvmpipe, EGL).

Scenes (issue 4):
  A. icosphere of 81,920 faces, 1024 x 1024 photo texture, 1024 x 1024 image,
     smooth, bilinear, two directional lights;
  B. a torus of 1,000,000 faces at 2048 x 2048, same settings.
For each, texfuse's whole ``render`` call (normals, projection, clipping,
z-buffer, shading) and llvmpipe's draw + finish + readback (buffers uploaded
beforehand) are timed in the same run, interleaved, ``--repeat`` times; the
medians and their ratio are printed, with the share of pixels within 2 levels,
and the CPU time of both (all threads, ``time.process_time``: llvmpipe's
threads run in this process), which a busy machine disturbs less.
Also the time of a cold first call (numba compiling, empty cache) in a fresh
process, and (issue 9) ``render_per_light`` on the demo's model: the 512-px
astronaut fused and mapped onto the default torus, 768 x 768, the two default
lights of a run (three images: light 1, light 2, all).

With ``--with SRC`` (repeatable), the texfuse found at SRC (for example
v0.1's ``src`` folder) renders scenes A and B too, in its own process, in the
same interleaved loop: its medians and ratios to llvmpipe come from the same
run, which is what a busy machine allows comparing.

Run:  python bench/render.py [--repeat 7] [--no-cold] [--with OTHER/src ...]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))  # the shared GL peer and the test scenes

COLD = """
import time, numpy as np
import texfuse
from texfuse import Camera, DirectionalLight, TexturedMesh, render
m = TexturedMesh([[-1, -1, 0], [1, -1, 0], [1, 1, 0]], [[0, 1, 2]], np.zeros((1, 3, 2)), np.zeros((1, 1, 3), np.uint8))
t = time.perf_counter()
render(m, Camera((0, 0, 3), (0, 0, 0)), [DirectionalLight((0, 0, -1))], size=(64, 64))
t1 = time.perf_counter()
render(m, Camera((0, 0, 3), (0, 0, 0)), [DirectionalLight((0, 0, -1))], size=(64, 64))
t2 = time.perf_counter()
print(f"{t1 - t:.2f} {t2 - t1:.4f}")
"""

# A texfuse from another source folder (``--with``): renders one scene per line read, prints wall and CPU seconds
OTHER = """
import sys, time
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import render as bench
from texfuse import Camera, render
mesh, size = (bench.scene_sphere(), (1024, 1024)) if sys.argv[3] == "A" else (bench.scene_torus(), (2048, 2048))
camera, lights = Camera.frame(mesh, aspect=size[0] / size[1]), bench.lights()
render(mesh, camera, lights, size=size, **bench.SETTINGS)
print("ready", flush=True)
for _ in sys.stdin:
    t, c = time.perf_counter(), time.process_time()
    render(mesh, camera, lights, size=size, **bench.SETTINGS)
    print(time.perf_counter() - t, time.process_time() - c, flush=True)
"""

#: the render settings of scenes A and B
SETTINGS = dict(shading="smooth", sampling="bilinear")


def lights():
    from texfuse import DirectionalLight

    return [DirectionalLight((1, -1, -1)), DirectionalLight((-1, -0.5, -0.3), color=(0.6, 0.7, 1), intensity=0.5)]


class Other:
    """A texfuse from another source folder, rendering scene A or B in a process of its own."""

    def __init__(self, src, scene):
        self.name = src
        env = dict(os.environ, PYTHONPATH=str(src))
        self.proc = subprocess.Popen([sys.executable, "-c", OTHER, str(HERE), str(HERE.parent / "tests"), scene],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
        if self.proc.stdout.readline().strip() != "ready":
            raise RuntimeError(f"texfuse at {src} did not start")
        self.wall, self.cpu = [], []

    def render(self):
        self.proc.stdin.write("go\n")
        self.proc.stdin.flush()
        wall, cpu = map(float, self.proc.stdout.readline().split())
        self.wall.append(wall)
        self.cpu.append(cpu)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def photo(size):
    import skimage.data
    from skimage.transform import resize

    return np.round(resize(skimage.data.astronaut(), (size, size)) * 255).astype(np.uint8)


def scene_sphere():
    import naive_raster as nr

    return nr.icosphere(6, photo(1024))


def scene_torus():
    import naive_raster as nr

    return nr.torus(photo(1024), major=1.0, minor=0.35, sections=1000, tube=500)


def bench(name, mesh, size, repeat, others=()):
    from texfuse import Camera, render

    lights_ = lights()
    camera = Camera.frame(mesh, aspect=size[0] / size[1])
    kw = SETTINGS
    others = [Other(src, name[0]) for src in others]
    ours = render(mesh, camera, lights_, size=size, **kw)  # warm (compiled or loaded from the cache)
    peer = scene = None
    try:
        from _gl_peer import GLPeer

        peer = GLPeer()
        scene = peer.upload(mesh, "smooth", crease_angle=180)  # these scenes have no crease: the plain average
        peer.set_state(scene, camera, lights_, size, sampling="bilinear")
        theirs, covered = peer.draw(scene, size)
    except Exception as exc:
        print(f"  llvmpipe unavailable: {type(exc).__name__}: {exc}")
        peer = None
    t_ours, t_gl, c_ours, c_gl = [], [], [], []
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        render(mesh, camera, lights_, size=size, **kw)
        t_ours.append(time.perf_counter() - t)
        c_ours.append(time.process_time() - c)
        if peer is not None:
            t, c = time.perf_counter(), time.process_time()
            peer.draw(scene, size)
            t_gl.append(time.perf_counter() - t)
            c_gl.append(time.process_time() - c)  # llvmpipe's threads run in this process
        for other in others:
            other.render()
    mo = statistics.median(t_ours)
    print(f"{name}: {len(mesh.faces):,} faces, {size[0]} x {size[1]}, texture "
          f"{mesh.texture.shape[1]} x {mesh.texture.shape[0]}, smooth, bilinear, 2 directional lights")
    print(f"  texfuse  median {mo * 1e3:8.1f} ms   (min {min(t_ours) * 1e3:.1f}, max {max(t_ours) * 1e3:.1f}, n={repeat})")
    if peer is not None:
        mg = statistics.median(t_gl)
        both = covered
        d = np.abs(ours.astype(int) - theirs.astype(int)).max(axis=2)[both]
        print(f"  llvmpipe median {mg * 1e3:8.1f} ms   (min {min(t_gl) * 1e3:.1f}, max {max(t_gl) * 1e3:.1f}, "
              f"{peer.renderer})")
        print(f"  ratio texfuse / llvmpipe = {mo / mg:.2f}   (pixels within 2 levels: {np.mean(d <= 2) * 100:.3f} %)")
        co, cg = statistics.median(c_ours), statistics.median(c_gl)
        print(f"  CPU time (all threads; steadier on a busy machine): texfuse {co * 1e3:.1f} ms, llvmpipe "
              f"{cg * 1e3:.1f} ms, ratio {co / cg:.2f}")
        for other in others:
            o, oc = statistics.median(other.wall), statistics.median(other.cpu)
            print(f"  {other.name}: median {o * 1e3:.1f} ms, ratio to llvmpipe {o / mg:.2f}, CPU {oc * 1e3:.1f} ms, "
                  f"CPU ratio {oc / cg:.2f}; this texfuse / that one {mo / o:.2f}")
        peer.release(scene)
    for other in others:
        other.close()


def bench_per_light(repeat):
    from texfuse import fuse, map_texture, primitive
    from texfuse.data import demo_images
    from texfuse.pipeline import DEFAULT_LIGHTS
    from texfuse.raster import render_per_light

    textured, _ = map_texture(primitive("torus"), fuse(demo_images(512, 3)))
    render_per_light(textured, None, DEFAULT_LIGHTS, size=(768, 768))  # warm
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        render_per_light(textured, None, DEFAULT_LIGHTS, size=(768, 768))
        times.append(time.perf_counter() - t)
    print(f"C demo render_per_light: {len(textured.faces):,} faces, 768 x 768, lights {', '.join(DEFAULT_LIGHTS)}")
    print(f"  texfuse  median {statistics.median(times) * 1e3:8.1f} ms   (min {min(times) * 1e3:.1f}, "
          f"max {max(times) * 1e3:.1f}, n={repeat}; 3 images)")


def cold_call():
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True, text=True, check=True)
        first, second = out.stdout.split()
        out2 = subprocess.run([sys.executable, "-c", COLD], env=env, capture_output=True, text=True, check=True)
        cached, _ = out2.stdout.split()
    print(f"cold first call (empty numba cache): {float(first):.1f} s; second call {float(second) * 1e3:.1f} ms; "
          f"first call in a new process with the cache filled: {float(cached):.2f} s")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--no-cold", action="store_true")
    parser.add_argument("--no-big", action="store_true")
    parser.add_argument("--only-per-light", action="store_true", help="only the demo's render_per_light")
    parser.add_argument("--with", dest="others", action="append", default=[], metavar="SRC",
                        help="also time the texfuse in this source folder on scenes A and B (e.g. v0.1's src)")
    parser.add_argument("--no-per-light", action="store_true", help="skip the demo's render_per_light")
    args = parser.parse_args(argv)
    import numba

    print(f"{os.cpu_count()} CPUs, numba {numba.__version__} with {numba.get_num_threads()} threads")
    if args.only_per_light:
        bench_per_light(args.repeat)
        return
    bench("A icosphere", scene_sphere(), (1024, 1024), args.repeat, args.others)
    if not args.no_big:
        bench("B torus", scene_torus(), (2048, 2048), max(3, args.repeat // 2), args.others)
    if not args.no_per_light:
        bench_per_light(args.repeat)
    if not args.no_cold:
        cold_call()


if __name__ == "__main__":
    main()
