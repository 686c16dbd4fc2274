"""Issue 3 measurement: charts, matching and atlas for a 100,000-face mesh against a 2048 x 2048 fusion.

Times each step of ``texfuse.map_texture`` (median of several runs, after a
warm-up that compiles the numba kernels) for both chart methods, and, as a
peer for the chart step, trimesh's face adjacency + coplanar facets on the
same mesh in the same run.

    python bench/mapping.py [--repeat 5]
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


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)

    import trimesh

    from texfuse import map_texture, primitive

    mesh = primitive("torus", major_sections=400, minor_sections=125)  # 100,000 faces
    result, t_fuse = fusion_2048()
    print(f"mesh: torus, {len(mesh.faces):,} faces; fusion: {result.fused.shape[1]} x {result.fused.shape[0]}, "
          f"{result.count:,} segments (fuse took {t_fuse:.1f} s, not counted)")

    for charts in ("planar", "triangles"):
        map_texture(mesh, result, charts=charts)  # warm-up: numba compiles or loads its cache
        runs = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            textured, report = map_texture(mesh, result, charts=charts)
            runs.append((report.timings, time.perf_counter() - t0))
        step = {k: statistics.median(r[0][k] for r in runs) for k in ("charts", "matching", "atlas")}
        total = statistics.median(r[1] for r in runs)
        print(f"\ncharts={charts}: {report.charts:,} charts, {len(report.matched):,} matched "
              f"({report.assignment}), atlas {report.atlas_size[1]} x {report.atlas_size[0]}")
        for k, v in step.items():
            print(f"  {k:<10} {v:7.3f} s")
        print(f"  {'total':<10} {total:7.3f} s   (target < 2 s: {'met' if total < 2.0 else 'NOT met'})")

    # peer for the chart step: trimesh's face adjacency and coplanar facets
    from texfuse.charts import compute_charts

    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)

    def peer():
        t = trimesh.Trimesh(tm.vertices, tm.faces, process=False)  # fresh: trimesh caches
        return t.face_adjacency, t.facets

    ours = median_time(lambda: compute_charts(mesh, "planar", 30.0), args.repeat)
    theirs = median_time(peer, args.repeat)
    print(f"\nchart step, median of {args.repeat}: texfuse planar charts (weld + adjacency + BFS + features) "
          f"{ours:.3f} s; trimesh face_adjacency + facets {theirs:.3f} s; ratio texfuse / trimesh = "
          f"{ours / theirs:.2f}")


if __name__ == "__main__":
    main()
