"""Benchmark of issue 2: ``texfuse.fuse`` against the same stages written with scikit-image and scipy.

The peer is what a user would write with the usual tools:
  stage 1  a vectorised reading of the variance rule (each pixel takes the input
           nearest to the mean of its seed neighbours, all pixels at once:
           ``scipy.ndimage.convolve``), since no library has the sequential scan;
  stage 2  ``scipy.ndimage.uniform_filter`` twice, the level reduction, and
           ``skimage.segmentation.watershed`` on a Sobel gradient with markers;
  stage 3  a loop of ``graycomatrix`` + ``graycoprops`` over each region's
           bounding box (extra-level trick), over texfuse's own label map so
           that both compute the same regions;
  stage 4  the same NumPy region choice.

Run:  python bench/fusion.py [--size 4096] [--repeat 3] [--skip-peer]
Prints per-stage times, the median end-to-end time of each and the ratio,
MP/s, texfuse's peak resident memory (measured in a child process that runs
texfuse alone), the 1024 x 1024 figures, and the cold / warm time of the
``texfuse fuse`` command (numba cache empty / filled).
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


def make_inputs(size: int):
    """Three RGB captures of one tiled photograph: left half blurred, right half blurred, darker."""
    from scipy.ndimage import gaussian_filter
    from skimage import data

    tile = np.concatenate([data.astronaut(), data.astronaut()[:, ::-1]], 1)
    reps = (size // tile.shape[0] + 1, size // tile.shape[1] + 1, 1)
    base = np.tile(tile, reps)[:size, :size]
    blur = np.empty_like(base)
    for c in range(3):
        blur[..., c] = np.clip(np.rint(gaussian_filter(base[..., c].astype(np.float32), 3)), 0, 255)
    a, b = base.copy(), base.copy()
    a[:, size // 2:] = blur[:, size // 2:]
    b[:, : size // 2] = blur[:, : size // 2]
    c = np.clip(np.rint(255 * (base / 255.0) ** 1.6), 0, 255).astype(np.uint8)
    return [a, b, c]


def peer_fuse(images, labels):
    """The same stages with scipy / scikit-image; returns (fused, timings)."""
    from scipy import ndimage as ndi
    from skimage.feature import graycomatrix, graycoprops
    from skimage.filters import sobel
    from skimage.segmentation import watershed

    t = {}
    t0 = time.perf_counter()
    gray = np.stack([0.299 * im[..., 0] + 0.587 * im[..., 1] + 0.114 * im[..., 2] for im in images])
    seed = gray.max(axis=0)
    ones = np.ones((3, 3))
    ones[1, 1] = 0
    s = ndi.convolve(seed, ones, mode="constant")
    n = ndi.convolve(np.ones_like(seed), ones, mode="constant")
    source = np.argmin(np.abs(gray * n - s), axis=0)
    if_gray = np.take_along_axis(gray, source[None], 0)[0]
    t["pixel fusion"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    p = ndi.uniform_filter(ndi.uniform_filter(if_gray, 3, mode="nearest"), 3, mode="nearest")
    q = np.floor(20 * p / 255 + 1e-9)
    gradient = sobel(q)
    markers, _ = ndi.label(gradient == 0)
    watershed(gradient, markers)
    t["segmentation"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    R = int(labels.max()) + 1
    g8 = np.clip(np.rint(gray), 0, 255).astype(np.uint16)
    contrast = np.zeros((len(images), R))
    entropy = np.zeros((len(images), R))
    for r, sl in enumerate(ndi.find_objects(labels + 1)):
        mask = labels[sl] == r
        for k in range(len(images)):
            crop = np.where(mask, g8[k][sl], 256)
            P = graycomatrix(crop, [1], [0.0], levels=257, symmetric=False, normed=False)[:256, :256]
            P = P / max(P.sum(), 1)
            contrast[k, r] = graycoprops(P, "contrast")[0, 0]
            entropy[k, r] = graycoprops(P, "entropy")[0, 0]
    t["glcm"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    norm = lambda f: np.divide(f, f.max(0), out=np.zeros_like(f), where=f.max(0) > 0)  # noqa: E731
    choice = np.argmax(norm(contrast) + norm(entropy), axis=0)
    k_map = choice[labels]
    fused = np.take_along_axis(np.stack(images), k_map[None, :, :, None], 0)[0]
    t["region choice"] = time.perf_counter() - t0
    t["total"] = sum(t.values())
    return fused, t, (contrast, entropy)


CHILD = """
import numpy as np, texfuse

def hwm():  # peak resident set of this process (VmHWM, KiB; unlike ru_maxrss, not inherited over exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

imgs = list(np.load({path!r}))
base = hwm()
r = texfuse.fuse(imgs)
print(hwm() / 1024, base / 1024)
"""


def peak_memory(images):
    """Peak RSS (MiB) of a child process that loads the inputs and runs texfuse.fuse once, and its RSS before."""
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "inputs.npy")
        np.save(path, np.stack(images))
        out = subprocess.run([sys.executable, "-c", CHILD.format(path=path)],
                             capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def bench(size: int, repeat: int, skip_peer: bool):
    import texfuse

    images = make_inputs(size)
    texfuse.fuse([im[:64, :64] for im in images])  # load the kernels
    ours, peer, ratios = [], [], []
    # interleaved, so that both see the same state of this shared machine; the
    # ratio of each pair is kept as well as each side's time
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = texfuse.fuse(images)
        ours.append(time.perf_counter() - t0)
        if not skip_peer:
            fused, t, (c, e) = peer_fuse(images, r.labels)
            peer.append(t["total"])
            ratios.append(peer[-1] / ours[-1])
    print(f"\n== {size} x {size}, 3 RGB inputs, {r.count} regions ==")
    print("texfuse stages (last run): " + ", ".join(f"{k} {v:.3f} s" for k, v in r.timings.items()))
    t_ours = statistics.median(ours)
    mp = size * size / 1e6
    print(f"texfuse.fuse  median {t_ours:8.3f} s  over {repeat} runs  ({mp / t_ours:6.1f} MP/s)"
          f"  runs: {', '.join(f'{x:.2f}' for x in ours)}")
    if not skip_peer:
        print("peer stages (last run):    " + ", ".join(f"{k} {v:.3f} s" for k, v in t.items()))
        np.testing.assert_allclose(c, r.contrast, rtol=1e-9, atol=1e-9)  # same features, same regions
        np.testing.assert_allclose(e, r.entropy, rtol=1e-9, atol=1e-9)
        t_peer = statistics.median(peer)
        print(f"peer          median {t_peer:8.3f} s  over {repeat} runs  ({mp / t_peer:6.1f} MP/s)"
              f"  runs: {', '.join(f'{x:.2f}' for x in peer)}")
        print(f"ratio peer / texfuse: {t_peer / t_ours:.1f} x of the medians; median of the {repeat} paired"
              f" ratios {statistics.median(ratios):.1f} x (GLCM features equal to 1e-9)")
    rss, base = peak_memory(images)
    print(f"texfuse peak resident memory (child process, inputs included): {rss:.0f} MiB"
          f" (inputs and interpreter alone: {base:.0f} MiB)")


def cold_warm(size: int):
    """Wall time of ``texfuse fuse`` in a new process with an empty numba cache, then again."""
    from PIL import Image

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        paths = []
        for k, im in enumerate(make_inputs(size)):
            paths.append(str(tmp / f"in{k}.png"))
            Image.fromarray(im).save(paths[-1])
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba-cache"))
        cmd = [sys.executable, "-m", "texfuse", "fuse", *paths, "-o", str(tmp / "out.png"), "-q"]
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            subprocess.run(cmd, env=env, check=True)
            times.append(time.perf_counter() - t0)
    print(f"\n== texfuse fuse command at {size} x {size} (new process each, NUMBA_CACHE_DIR empty at first) ==")
    print(f"cold (compiles the kernels): {times[0]:.2f} s; warm (numba cache): {times[1]:.2f} s, {times[2]:.2f} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip-peer", action="store_true")
    args = ap.parse_args()
    bench(args.size, args.repeat, args.skip_peer)
    if args.size != 1024:
        bench(1024, args.repeat, args.skip_peer)
    cold_warm(1024)


if __name__ == "__main__":
    main()
