"""Benchmark of issues 2 and 14: ``texfuse.fuse`` against the same stages written with scikit-image and scipy.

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

texfuse runs in a worker process per source tree (this tree, and with
``--baseline DIR`` another one, e.g. main's ``src``), the peer in this process;
the runs are interleaved (baseline, texfuse, peer, then again), so that all see
the same state of this shared machine, and each repeat's ratio is kept as well
as the medians. For every stage it prints the median time, the bytes a pixel
moves through memory in that stage (the arrays the stage reads and writes, a
model of this tree's kernels for 8-bit RGB inputs, stated in ``BYTES``) and the
time that traffic takes at the bandwidth measured in the same run (a large
NumPy copy on one thread, and on two at once): the gap to the memory limit.
Then the peak resident memory (VmHWM) of a fresh process that loads the inputs
and runs ``fuse`` once, a larger size (texfuse only), and the cold / warm time
of the image-side kernels (an empty numba cache, then a filled one).

Run:  python bench/fusion.py [--size 4096] [--repeat 3] [--baseline /work/main/src]
                             [--big 8192] [--skip-peer] [--skip-cold]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

SRC = str(Path(__file__).resolve().parents[1] / "src")

#: bytes a pixel moves through memory in each stage of this tree's ``fuse``, 8-bit RGB inputs (K of them):
#: every array pass that a stage's kernels make, reads plus writes (row buffers that stay in cache not counted)
BYTES = {
    # reads the K colour images once (the gray values are made from them row by row); writes the
    # source map (int32) and the IF image (3 bytes)
    "pixel fusion": lambda K: 3 * K + 4 + 3,
    # smoothing reads the source map and the picked colours, writes Q; the dam pass reads Q, writes the
    # dams; runs: two passes over the dams; the label map (4); the nearest-row map reads the labels
    # twice and writes / rereads the int16 map; the fill reads that map and the labels, writes labels
    "segmentation": lambda K: (4 + 3 + 1) + (1 + 1) + 2 + 4 + (2 * 4 + 2 + 2 + 2) + (2 + 4 + 4),
    # levels: the K colour images in, K bytes out; runs: the label map twice; pairs: the levels twice
    "glcm": lambda K: (3 * K + K) + 2 * 4 + 2 * K,
    # the label map and one colour image in, the fused image out
    "region choice": lambda K: 4 + 3 + 3,
}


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


# a texfuse process: loads the inputs, warms the kernels up, then runs fuse() once per line on stdin
WORKER = r"""
import json, sys, time
import numpy as np
import texfuse
images = list(np.load(sys.argv[1]))
texfuse.fuse([im[:64, :64] for im in images])
print("ready", flush=True)
for line in sys.stdin:
    if line.strip() == "labels":
        np.save(sys.argv[2], r.labels)
        print(json.dumps({"saved": sys.argv[2]}), flush=True)
        continue
    t0 = time.perf_counter()
    r = texfuse.fuse(images)
    wall = time.perf_counter() - t0
    print(json.dumps({"wall": wall, "stages": r.timings, "count": r.count,
                      "contrast": r.contrast.tolist(), "entropy": r.entropy.tolist()}), flush=True)
"""

# a fresh process that loads the inputs and runs fuse() once: its peak resident memory
PEAK = r"""
import sys
import numpy as np
import texfuse

def hwm():  # peak resident set of this process (VmHWM, KiB; unlike ru_maxrss, not inherited over exec)
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

images = list(np.load(sys.argv[1]))
base = hwm()
texfuse.fuse(images)
print(hwm() / 1024, base / 1024)
"""


class Worker:
    """A texfuse process on one source tree; ``run()`` times one ``fuse`` of the inputs there."""

    def __init__(self, src: str, inputs: str, tmp: str):
        env = dict(os.environ, PYTHONPATH=src)
        self.labels_path = str(Path(tmp) / f"labels-{abs(hash(src))}.npy")
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, inputs, self.labels_path], env=env,
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.proc.stdout.readline().strip() == "ready"

    def run(self) -> dict:
        self.proc.stdin.write("run\n")
        self.proc.stdin.flush()
        return json.loads(self.proc.stdout.readline())

    def labels(self) -> np.ndarray:
        self.proc.stdin.write("labels\n")
        self.proc.stdin.flush()
        self.proc.stdout.readline()
        return np.load(self.labels_path)

    def close(self):
        self.proc.stdin.close()
        self.proc.wait()


def bandwidth() -> tuple[float, float]:
    """Memory bandwidth (GB/s, bytes read + written) of a 512 MiB NumPy copy, on one thread and on two at once."""
    n = 64 * 2 ** 20  # float64: 512 MiB each way
    srcs = [np.ones(n) for _ in range(2)]
    dsts = [np.zeros(n) for _ in range(2)]
    one = []
    for _ in range(3):
        t0 = time.perf_counter()
        np.copyto(dsts[0], srcs[0])
        one.append(time.perf_counter() - t0)
    two = []
    for _ in range(3):
        threads = [threading.Thread(target=np.copyto, args=(d, s)) for d, s in zip(dsts, srcs)]
        t0 = time.perf_counter()
        for th in threads:
            th.start()
        for th in threads:
            th.join()
        two.append(time.perf_counter() - t0)
    return 2 * 8 * n / min(one) / 1e9, 2 * 2 * 8 * n / min(two) / 1e9


def peak_memory(src: str, inputs: str) -> tuple[float, float]:
    """Peak RSS (MiB) of a fresh process on ``src`` that loads the inputs and runs fuse once, and its RSS before."""
    out = subprocess.run([sys.executable, "-c", PEAK, inputs], env=dict(os.environ, PYTHONPATH=src),
                         capture_output=True, text=True, check=True).stdout.split()
    return float(out[0]), float(out[1])


def _med(values):
    return statistics.median(values) if values else float("nan")


def bench(size: int, repeat: int, baseline: str | None, skip_peer: bool, tmp: str, bw: tuple[float, float]):
    images = make_inputs(size)
    inputs = str(Path(tmp) / f"inputs-{size}.npy")
    np.save(inputs, np.stack(images))
    trees = {"texfuse": SRC} if baseline is None else {"baseline": baseline, "texfuse": SRC}
    workers = {name: Worker(src, inputs, tmp) for name, src in trees.items()}
    runs = {name: [] for name in trees}
    peer, ratios, ratios_base, last_peer = [], [], [], None
    labels = None
    for rep in range(repeat):
        for name, w in workers.items():
            runs[name].append(w.run())
        if labels is None:
            labels = workers["texfuse"].labels()
        if not skip_peer:
            _, t, features = peer_fuse(images, labels)
            peer.append(t)
            last_peer = features
            ratios.append(t["total"] / runs["texfuse"][-1]["wall"])
        if baseline is not None:
            ratios_base.append(runs["baseline"][-1]["wall"] / runs["texfuse"][-1]["wall"])
    for w in workers.values():
        w.close()
    ours = runs["texfuse"]
    K, mp = len(images), size * size / 1e6
    print(f"\n== {size} x {size}, {K} RGB inputs, {ours[-1]['count']} regions, {repeat} interleaved repeats ==")
    stages = [s for s in ours[-1]["stages"] if s != "total"]
    header = f"{'stage':14s}" + "".join(f"{name + ' s':>13s}" for name in trees) + (f"{'peer s':>10s}" if peer else "")
    print(header + f"{'B/px':>7s}{'bound 1 thr':>13s}{'bound 2 thr':>13s}{'x bound':>9s}")
    for s in stages + ["total"]:
        line = f"{s:14s}" + "".join(f"{_med([r['stages'][s] for r in runs[name]]):13.3f}" for name in trees)
        if peer:
            line += f"{_med([t.get(s, float('nan')) for t in peer]):10.3f}"
        if s == "total":
            b = sum(f(K) for f in BYTES.values())
        else:
            b = BYTES[s](K) if s in BYTES else 0  # prepare: 8-bit RGB inputs are not copied
        bound1, bound2 = b * size * size / (bw[0] * 1e9), b * size * size / (bw[1] * 1e9)
        t_ours = _med([r["stages"][s] for r in ours])
        line += f"{b:7d}{bound1:13.3f}{bound2:13.3f}" + (f"{t_ours / bound2:9.1f}" if bound2 > 0 else f"{'':9s}")
        print(line)
    t_ours = _med([r["wall"] for r in ours])
    print(f"texfuse.fuse  median {t_ours:7.3f} s ({mp / t_ours:6.1f} MP/s); runs: "
          + ", ".join(f"{r['wall']:.2f}" for r in ours))
    if baseline is not None:
        t_base = _med([r["wall"] for r in runs["baseline"]])
        print(f"baseline      median {t_base:7.3f} s ({mp / t_base:6.1f} MP/s); runs: "
              + ", ".join(f"{r['wall']:.2f}" for r in runs["baseline"]))
        print(f"baseline / texfuse: {t_base / t_ours:.2f} x of the medians; median of the paired ratios "
              f"{_med(ratios_base):.2f} x")
        same = all(np.array_equal(runs["baseline"][-1][f], ours[-1][f]) for f in ("contrast", "entropy"))
        print(f"baseline and texfuse features bit-identical: {same}")
    if peer:
        t_peer = _med([t["total"] for t in peer])
        c, e = last_peer
        np.testing.assert_allclose(c, np.array(ours[-1]["contrast"]), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(e, np.array(ours[-1]["entropy"]), rtol=1e-9, atol=1e-9)
        print(f"peer          median {t_peer:7.3f} s ({mp / t_peer:6.1f} MP/s); runs: "
              + ", ".join(f"{t['total']:.2f}" for t in peer))
        print(f"peer / texfuse: {t_peer / t_ours:.1f} x of the medians; median of the {repeat} paired ratios "
              f"{_med(ratios):.1f} x (GLCM features equal to 1e-9)")
    for name, src in trees.items():
        rss, base = peak_memory(src, inputs)
        print(f"{name} peak resident memory (fresh process, inputs included): {rss:.0f} MiB"
              f" (inputs and interpreter alone: {base:.0f} MiB)")
    os.remove(inputs)


def cold_warm(baseline: str | None, repeat: int = 2):
    """Wall and CPU time of the first fuse() of a new process, numba cache empty (every kernel compiles), then filled."""
    code = ("import time, numpy as np, texfuse\n"
            "imgs = [np.random.default_rng(k).integers(0, 256, (64, 64, 3), dtype=np.uint8) for k in range(3)]\n"
            "t0, c0 = time.perf_counter(), time.process_time()\n"
            "texfuse.fuse(imgs)\n"
            "print(time.perf_counter() - t0, time.process_time() - c0)\n")
    trees = {"texfuse": SRC} if baseline is None else {"baseline": baseline, "texfuse": SRC}
    res = {name: {"cold": [], "warm": []} for name in trees}
    for _ in range(repeat):  # alternated, each with its own empty cache
        for name, src in trees.items():
            with tempfile.TemporaryDirectory() as cache:
                env = dict(os.environ, NUMBA_CACHE_DIR=cache, PYTHONPATH=src)
                for kind in ("cold", "warm"):
                    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                                         check=True).stdout.split()
                    res[name][kind].append((float(out[0]), float(out[1])))
    print("\n== image-side kernels: first fuse() of a new process (3 x 64 x 64 inputs) ==")
    for name, r in res.items():
        for kind in ("cold", "warm"):
            w = ", ".join(f"{a:.1f}" for a, _ in r[kind])
            c = ", ".join(f"{b:.1f}" for _, b in r[kind])
            what = "empty numba cache: every kernel compiles" if kind == "cold" else "numba cache filled"
            print(f"{name:8s} {kind} ({what}): wall {w} s, CPU {c} s")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", metavar="SRC", help="another source tree to time beside this one (e.g. main's src)")
    ap.add_argument("--big", type=int, default=8192, metavar="SIZE", help="a larger size, texfuse only (0: skip)")
    ap.add_argument("--skip-peer", action="store_true")
    ap.add_argument("--skip-cold", action="store_true")
    args = ap.parse_args()
    bw = bandwidth()
    print(f"memory bandwidth (512 MiB NumPy copy, read + write): {bw[0]:.1f} GB/s on one thread, "
          f"{bw[1]:.1f} GB/s on two at once; {os.cpu_count()} cores; load average "
          + ", ".join(f"{x:.1f}" for x in os.getloadavg()))
    with tempfile.TemporaryDirectory() as tmp:
        bench(args.size, args.repeat, args.baseline, args.skip_peer, tmp, bw)
        if args.size != 1024:
            bench(1024, args.repeat, args.baseline, args.skip_peer, tmp, bw)
        if args.big:
            bench(args.big, max(1, min(args.repeat, 2)), args.baseline, True, tmp, bw)
    if not args.skip_cold:
        cold_warm(args.baseline)
    print(f"load average at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
