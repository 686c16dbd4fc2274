"""Issue 3, 9 and 12 measurements of the segment mapping (SPEC stages 5-6).

Default: times each step of ``texfuse.map_texture`` for a 100,000-face torus
and a 2048 x 2048 fusion (median of several runs, after a warm-up that
compiles the numba kernels; wall clock, and the process's CPU time, which a
busy machine disturbs less), for both chart methods, with the default seam
blending and without it (``seam_blend=0``, the work of v0.1), and, as a peer
for the chart step, trimesh's face adjacency + coplanar facets on the same
mesh in the same run.

``--seams``: the mean colour jump across chart borders in the unlit render
(issue 12), on the demo torus and on a bumpy, noisy icosphere (a
bunny-like scan), with the paper's hard seams and with the default blend.
Neighbouring pixels whose faces share a vertex but lie in different charts
are border pairs; pairs inside one chart give the texture's own variation.

``--picture PATH``: the README's picture of a cube and an icosphere with
three brick captures (issue 12): SPEC's texel scale and hard seams above,
the defaults below.

    python bench/mapping.py [--repeat 5] [--compare ../v0.1/src] [--seams] [--picture docs/assets_cube_sphere.png]

``--compare SRC``: another checkout's ``src`` folder (for example v0.1's)
maps the same fusion in a child process, its runs interleaved with ours, so
that both see the same load; the medians and the ratios ours / peer are
printed (wall clock and CPU time). Run the whole script with another
checkout's ``src`` on ``PYTHONPATH`` to get that version's figures alone:
options it does not know are left out.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def fusion_2048():
    """A 2048 x 2048 fusion of two views of scikit-image's astronaut (texfuse.fuse, paper mode)."""
    from skimage import data, filters, transform

    import texfuse

    a = (transform.resize(data.astronaut(), (2048, 2048), order=1) * 255).astype(np.uint8)
    b = (filters.gaussian(a, 4, channel_axis=-1) * 255).astype(np.uint8)
    b[:, :1024] = a[:, :1024]
    t0 = time.perf_counter()
    result = texfuse.fuse([a, b])
    return result, time.perf_counter() - t0


def median_time(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def known_options(**options) -> dict:
    """The mapping options this texfuse knows (an older checkout lacks the newer ones)."""
    import inspect

    from texfuse import map_texture

    names = inspect.signature(map_texture).parameters
    return {k: v for k, v in options.items() if k in names}


def bench_mesh():
    from texfuse import primitive

    return primitive("torus", major_sections=400, minor_sections=125)  # 100,000 faces


def one_run(mesh, result, options):
    """One timed ``map_texture``: (step timings, wall seconds, CPU seconds of the process, report)."""
    from texfuse import map_texture

    t0, c0 = time.perf_counter(), time.process_time()
    _, report = map_texture(mesh, result, **options)
    return report.timings, time.perf_counter() - t0, time.process_time() - c0, report


def worker(path):
    """``--worker FUSION.npz``: time ``map_texture`` runs asked for on stdin (one JSON options dict a
    line; the first run of each is a warm-up), answering one JSON line each, for :class:`Peer`."""
    import json
    import sys
    import types

    with np.load(path) as z:
        result = types.SimpleNamespace(**{k: z[k] for k in z.files})
    mesh = bench_mesh()
    warm = set()
    for line in sys.stdin:
        options = known_options(**json.loads(line))
        key = json.dumps(options, sort_keys=True)
        if key not in warm:
            one_run(mesh, result, options)
            warm.add(key)
        step, wall, cpu, _ = one_run(mesh, result, options)
        print(json.dumps({"step": step, "wall": wall, "cpu": cpu}), flush=True)


class Peer:
    """Another checkout (its ``src`` folder, for example v0.1's) timing the same runs in a child process."""

    def __init__(self, src, result):
        import os
        import subprocess
        import sys
        import tempfile

        self.src = src
        self.folder = tempfile.TemporaryDirectory()
        path = os.path.join(self.folder.name, "fusion.npz")
        np.savez(path, fused=result.fused, labels=result.labels, choice=np.asarray(result.choice),
                 entropy=np.asarray(result.entropy))
        env = dict(os.environ, PYTHONPATH=src)
        self.process = subprocess.Popen([sys.executable, os.path.abspath(__file__), "--worker", path], env=env,
                                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)

    def run(self, options):
        import json

        self.process.stdin.write(json.dumps(options) + "\n")
        self.process.stdin.flush()
        line = self.process.stdout.readline()
        if not line:
            raise RuntimeError(f"the peer checkout {self.src} stopped")
        answer = json.loads(line)
        return answer["step"], answer["wall"], answer["cpu"]

    def close(self):
        self.process.stdin.close()
        self.process.wait()
        self.folder.cleanup()


def timings(args):
    import trimesh

    from texfuse.charts import compute_charts

    mesh = bench_mesh()
    result, t_fuse = fusion_2048()
    print(f"mesh: torus, {len(mesh.faces):,} faces; fusion: {result.fused.shape[1]} x {result.fused.shape[0]}, "
          f"{result.count:,} segments (fuse took {t_fuse:.1f} s, not counted)")
    peer = Peer(args.compare, result) if args.compare else None
    if peer:
        print(f"peer: {args.compare} (its map_texture on the same fusion, in a child process, runs interleaved "
              f"with ours; a peer without seam blending runs its default for both variants)")

    variants = [("default", {})]
    if known_options(seam_blend=0):
        variants.append(("seam_blend=0", {"seam_blend": 0}))
    for charts in ("planar", "triangles"):
        for name, extra in variants:
            options = {"charts": charts, **extra}
            one_run(mesh, result, options)  # warm-up: numba compiles or loads its cache
            runs, peer_runs = [], []
            for _ in range(args.repeat):
                step, wall, cpu, report = one_run(mesh, result, options)
                runs.append((step, wall, cpu))
                if peer:
                    peer_runs.append(peer.run(options))
            step = {k: statistics.median(r[0][k] for r in runs) for k in ("charts", "matching", "atlas")}
            total = statistics.median(r[1] for r in runs)
            cpu = statistics.median(r[2] for r in runs)
            paths = getattr(report, "chart_paths", None)
            print(f"\ncharts={charts}, {name}: {report.charts:,} charts, {len(report.matched):,} matched "
                  f"({report.assignment}), atlas {report.atlas_size[1]} x {report.atlas_size[0]}"
                  + (f", paths {paths}" if paths else ""))
            for k, v in step.items():
                print(f"  {k:<10} {v:7.3f} s")
            print(f"  {'total':<10} {total:7.3f} s   (target < 2 s: {'met' if total < 2.0 else 'NOT met'}); "
                  f"CPU time {cpu:.3f} s (all threads; steadier on a busy machine)")
            if peer:
                p_step = {k: statistics.median(r[0].get(k, 0.0) for r in peer_runs) for k in step}
                p_total = statistics.median(r[1] for r in peer_runs)
                p_cpu = statistics.median(r[2] for r in peer_runs)
                print("  peer      " + ", ".join(f"{k} {v:.3f} s" for k, v in p_step.items())
                      + f"; total {p_total:.3f} s, CPU time {p_cpu:.3f} s")
                print(f"  ratio ours / peer (medians of {args.repeat}, interleaved): wall {total / p_total:.2f}, "
                      f"CPU {cpu / p_cpu:.2f}")
    if peer:
        peer.close()

    # peer for the chart step: trimesh's face adjacency and coplanar facets
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)

    def trimesh_peer():
        t = trimesh.Trimesh(tm.vertices, tm.faces, process=False)  # fresh: trimesh caches
        return t.face_adjacency, t.facets

    ours = median_time(lambda: compute_charts(mesh, "planar", 30.0), args.repeat)
    theirs = median_time(trimesh_peer, args.repeat)
    print(f"\nchart step, median of {args.repeat}: texfuse planar charts (weld + adjacency + BFS + features) "
          f"{ours:.3f} s; trimesh face_adjacency + facets {theirs:.3f} s; ratio texfuse / trimesh = "
          f"{ours / theirs:.2f}")


# ---------------------------------------------------------------------------
# --seams

def bumpy_sphere():
    """A bunny-like scan: an icosphere (20,480 faces) with bumps, a lobe and a little noise."""
    from texfuse.mesh import Mesh, primitive

    sphere = primitive("sphere", subdivisions=5)
    v = sphere.vertices
    r = (1 + 0.18 * np.sin(3 * v[:, 0] + 1) * np.cos(2 * v[:, 1]) + 0.12 * np.sin(4 * v[:, 2] + 2 * v[:, 0])
         + 0.3 * np.exp(-8 * ((v[:, 0] - 0.3) ** 2 + (v[:, 1] - 0.8) ** 2)))
    v = v * r[:, None] + np.random.default_rng(0).normal(0, 0.004, v.shape)
    return Mesh(v, sphere.faces, name="bumpy sphere")


def face_id_mesh(textured):
    """The textured mesh with face f + 1 as its colour (24 bits), for a face-id render with nearest sampling."""
    from texfuse.mesh import TexturedMesh

    n = len(textured.faces)
    ids = np.arange(1, n + 1)
    texture = np.stack([ids & 255, (ids >> 8) & 255, (ids >> 16) & 255], axis=1).astype(np.uint8)[None]
    uvs = np.zeros((n, 3, 2))
    uvs[..., 0] = ((np.arange(n) + 0.5) / n)[:, None]
    uvs[..., 1] = 0.5
    return TexturedMesh(textured.vertices, textured.faces, uvs, texture)


def seam_jump(textured, face_chart, size=600, views=((1, 0.8, 2), (-2, 0.5, -1), (0.3, -2, 0.8))):
    """Mean colour jump (mean absolute RGB difference, 0..255) between neighbouring pixels of the unlit
    render: (across chart borders, inside charts, number of border pairs), over three views."""
    from texfuse import Camera, render
    from texfuse.geometry import weld

    ids = face_id_mesh(textured)
    welded = weld(textured.vertices)[0][textured.faces]
    border, inner = [], []
    for direction in views:
        camera = Camera.frame(textured, direction=direction)
        colour = render(textured, camera, [], size=(size, size), ambient=1.0).astype(float)
        code = render(ids, camera, [], size=(size, size), ambient=1.0, sampling="nearest").astype(np.int64)
        face = code[..., 0] + (code[..., 1] << 8) + (code[..., 2] << 16) - 1
        for a, b, ca, cb in ((face[:, :-1], face[:, 1:], colour[:, :-1], colour[:, 1:]),
                             (face[:-1], face[1:], colour[:-1], colour[1:])):
            drawn = (a >= 0) & (b >= 0)
            a, b = a[drawn], b[drawn]
            jump = np.abs(ca[drawn] - cb[drawn]).mean(axis=1)
            touching = (welded[a][:, :, None] == welded[b][:, None, :]).any(axis=(1, 2))  # not a silhouette
            across = face_chart[a] != face_chart[b]
            border.append(jump[across & touching])
            inner.append(jump[~across])
    border, inner = np.concatenate(border), np.concatenate(inner)
    return float(border.mean()), float(inner.mean()), len(border)


def seams(args):
    import texfuse.data
    from texfuse import fuse, map_texture, primitive
    from texfuse.charts import compute_charts

    result = fuse(texfuse.data.demo_images(512, 3))
    print(f"fusion: the demo's three 512 x 512 captures, {result.count} regions; unlit renders 600 x 600 from "
          f"three directions; jump = mean |RGB difference| of neighbouring pixels (0..255)")
    if known_options(seam_blend=0):
        configs = [("SPEC texel scale, hard seams", {"seam_blend": 0, "max_magnification": 1e6}),
                   ("hard seams", {"seam_blend": 0}), ("default", {})]
    else:  # an older texfuse (v0.1): its one way
        configs = [("default (this texfuse)", {})]
    print(f"\n{'mesh':<14} {'mapping':<30} {'border':>7} {'inside':>7} {'ratio':>6} {'pairs':>7}  chart paths")
    for mesh in (primitive("torus"), bumpy_sphere()):
        charts = compute_charts(mesh)
        face_chart = charts.face_chart[charts.face_chart >= 0]
        for name, options in configs:
            textured, report = map_texture(mesh, result, **options)
            border, inner, pairs = seam_jump(textured, face_chart)
            paths = getattr(report, "chart_paths", None) or {"segment": len(report.matched)}
            print(f"{mesh.name:<14} {name:<30} {border:7.2f} {inner:7.2f} {border / inner:6.2f} {pairs:7d}  {paths}")


# ---------------------------------------------------------------------------
# --picture

def picture(path):
    """A cube and an icosphere with three brick captures: SPEC's texel scale and hard seams, then the defaults."""
    from PIL import Image, ImageDraw
    from skimage import data

    import texfuse.data
    from texfuse import Camera, DirectionalLight, fuse, map_texture, primitive, render
    from texfuse._io import save_image

    brick = np.repeat(data.brick()[:, :, None], 3, axis=2)
    result = fuse(texfuse.data.focus_stack(brick, 3))
    camera = Camera(eye=(2.6, 2.0, 3.4), target=(0, 0, 0), fov_y_deg=40)
    light = [DirectionalLight((-1, -1.5, -2))]
    rows = []
    for title, options in (("SPEC's texel scale, hard seams", known_options(max_magnification=1e6, seam_blend=0)),
                           ("defaults", {})):
        tiles = []
        for mesh in (primitive("cube"), primitive("sphere")):
            textured, report = map_texture(mesh, result, **options)
            image = render(textured, camera, light, size=(400, 400), ambient=0.35,
                           shading="flat" if mesh.name == "cube" else "smooth")
            cover = np.sqrt(textured_area(mesh) / (result.fused.shape[0] * result.fused.shape[1]))
            name = "icosphere" if mesh.name == "sphere" else mesh.name
            label = (f"{name} ({len(mesh.faces)} faces), {title}:\n{len(report.matched)} of "
                     f"{report.charts} charts take a segment, at {report.texel_scale / cover:.1f} x the cover scale")
            canvas = Image.fromarray(image)
            ImageDraw.Draw(canvas).text((8, 8), label, fill=(255, 255, 255))
            tiles.append(np.asarray(canvas))
        rows.append(np.concatenate(tiles, axis=1))
    save_image(path, np.concatenate(rows, axis=0))
    print(f"wrote {path}")


def textured_area(mesh) -> float:
    tri = mesh.vertices[mesh.faces]
    return float(0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1).sum())


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--seams", action="store_true", help="measure the colour jump across chart borders")
    parser.add_argument("--picture", metavar="PATH", help="write the cube and icosphere picture here")
    parser.add_argument("--compare", metavar="SRC", help="another checkout's src folder (for example v0.1's): "
                        "time its map_texture on the same fusion, interleaved with ours, and print the ratios")
    parser.add_argument("--worker", metavar="FUSION", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker(args.worker)
    if args.picture:
        picture(args.picture)
    if args.seams:
        seams(args)
    if not (args.seams or args.picture):
        timings(args)


if __name__ == "__main__":
    main()
