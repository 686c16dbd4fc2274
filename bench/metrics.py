"""Benchmark of ``texfuse.fusion_metrics``: its numba gradient kernel against the same sums in NumPy and SciPy.

``texfuse run`` ends with the SPEC 11 metrics; at 4096 x 4096 they were 40 %
of a run. The sums behind SF, AG and Q^AB/F (Sobel filters, angles, the two
sigmoids) are one numba kernel (``texfuse._kernels.metrics``). The peer is
the same ``fusion_metrics`` with those sums written as they were before,
with ``scipy.ndimage.sobel`` and NumPy array expressions: everything else
(the gray images, histograms, blocks of rows) is shared, so the ratio is the
kernel's. The two run interleaved in one process, the numba cache warm;
medians, the median of the paired ratios, and the largest difference of the
metric values are printed.

Run:  python bench/metrics.py [--size 4096] [--inputs 3] [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np


def numpy_gradient_sums(f, s, top, m):
    """The peer: ``texfuse.metrics._gradient_sums`` in NumPy and scipy.ndimage (the code before the kernel)."""
    from scipy import ndimage as ndi

    from texfuse.metrics import (GAMMA_A, GAMMA_G, KAPPA_A, KAPPA_G, SIGMA_A, SIGMA_G)

    def sobel(g):
        sx = ndi.sobel(g, axis=1, mode="nearest")
        sy = ndi.sobel(g, axis=0, mode="nearest")
        strength = np.sqrt(sx * sx + sy * sy)
        ratio = np.divide(sy, sx, out=np.zeros_like(sy), where=sx != 0)
        return strength, np.where(sx != 0, np.arctan(ratio), np.pi / 2)

    inner = slice(top, top + m)
    fi = f[inner]
    dx = np.diff(fi, axis=1)
    rf2 = float(np.square(dx).sum())
    below = f[top:top + m + 1]  # rows with the one below, where the block has it
    dy = np.diff(below, axis=0)
    cf2 = float(np.square(dy).sum())
    dxa = np.concatenate([dx, np.zeros((m, 1))], axis=1)
    dya = dy if dy.shape[0] == m else np.concatenate([dy, np.zeros((1, fi.shape[1]))], axis=0)
    ag = float(np.sqrt((dxa * dxa + dya * dya) / 2.0).sum())
    gf, alf = (x[inner] for x in sobel(f))
    num = den = 0.0
    for g in s:
        gs, als = (x[inner] for x in sobel(g))
        hi = np.maximum(gs, gf)
        G = np.divide(np.minimum(gs, gf), hi, out=np.ones_like(hi), where=hi > 0)
        A = 1.0 - np.abs(als - alf) / (np.pi / 2)
        q = GAMMA_G / (1.0 + np.exp(KAPPA_G * (G - SIGMA_G))) * (GAMMA_A / (1.0 + np.exp(KAPPA_A * (A - SIGMA_A))))
        num += float((q * gs).sum())
        den += float(gs.sum())
    return rf2, cf2, ag, num, den


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--inputs", type=int, default=3)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    import texfuse.metrics as tm
    from texfuse._threads import thread_count
    from texfuse.data import focus_stack, photo

    fused = photo("astronaut", args.size)
    sources = focus_stack(fused, args.inputs)
    kernel = tm._gradient_sums

    def timed(sums):
        tm._gradient_sums = sums
        try:
            t0 = time.perf_counter()
            values = tm.fusion_metrics(sources, fused)
            return time.perf_counter() - t0, values
        finally:
            tm._gradient_sums = kernel

    small = [s[:64, :64] for s in sources]
    tm.fusion_metrics(small, fused[:64, :64])  # the kernel's compile or cache load, not timed
    runs = {"texfuse": [], "peer": []}
    values = {}
    for rep in range(args.repeat):
        for name, sums in ((("texfuse", kernel), ("peer", numpy_gradient_sums)) if rep % 2 == 0
                           else (("peer", numpy_gradient_sums), ("texfuse", kernel))):
            seconds, values[name] = timed(sums)
            runs[name].append(seconds)
            print(f"  run {rep + 1}: {name:<8} {seconds:7.3f} s", flush=True)
    med = {name: statistics.median(v) for name, v in runs.items()}
    paired = statistics.median(p / t for p, t in zip(runs["peer"], runs["texfuse"]))
    mp = args.size * args.size / 1e6
    worst = max(abs(values["texfuse"][k] - values["peer"][k]) / max(abs(values["peer"][k]), 1e-300)
                for k in values["peer"])
    print(f"\nfusion_metrics, {args.size} x {args.size}, {args.inputs} sources + the fused image, "
          f"{thread_count()} threads, medians of {args.repeat}:")
    for name in ("texfuse", "peer"):
        print(f"{name:<8} {med[name]:7.3f} s ({mp / med[name]:6.1f} MP/s); runs: "
              + ", ".join(f"{s:.2f}" for s in runs[name]))
    print(f"peer / texfuse: {med['peer'] / med['texfuse']:.2f} x of the medians; median of the paired ratios "
          f"{paired:.2f} x")
    print(f"largest relative difference of a metric value: {worst:.1e} (sums in another order)")


if __name__ == "__main__":
    main()
