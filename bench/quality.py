"""Benchmark of issue 10: fusion quality on a synthetic multi-focus protocol with known truth.

Protocol. An all-in-focus photograph I (scikit-image's bundled ones) and a
binary focus mask M give the inputs A = M I + (1 - M) blur(I) and
B = (1 - M) I + M blur(I) (each rounded to uint8), so the truth is I. Masks:
half planes at several angles, a disc and smooth random blobs; for three
inputs a partition into three parts (sectors, or blobs), each input sharp on
one. Blur: Gaussian, sigma 2 and 3 (per channel, borders mirrored).
Photographs: astronaut, camera, brick, grass, gravel, text.

Held out (``--held-out``): cases the quality mode was NOT tuned on. Other
photographs (coffee, chelsea, rocket, coins, moon, immunohistochemistry,
clock), other mask shapes (half planes at other angles, an ellipse, a square,
stripes, blobs of other seeds, three vertical bands), other blur (a disc
"defocus" kernel of radius 3, Gaussian sigma 1.5 and 2.5) and Gaussian noise
(sigma 2 gray levels) added to every input.

Methods: texfuse paper mode (``texfuse.fuse``), texfuse quality mode
(``fuse(mode="quality")`` once it exists, else ``texfuse.quality.fuse_quality``
on the same prepared stacks), every ``texfuse.baselines`` method, and enfuse
when it is on PATH (``--hard-mask --exposure-weight=0 --saturation-weight=0
--contrast-weight=1``, inputs written as PNG to a temporary folder, the time
includes that I/O and the process start).

Printed per method: mean PSNR and SSIM against I (colour), Q^AB/F and QMI
(``texfuse.metrics``) and the median time per case. A case whose result equals
the truth exactly has PSNR inf; the mean then counts it as ``PSNR_CAP`` dB and
the ``exact`` column says how many cases did. Everything is seeded: two runs
print the same table (timings aside).

OpenFocus's StackMFF v3 network (pip ``openfocus``, which needs torch; its
weights ship in the package) is not run unless ``--openfocus EXE`` names its
command, installed in a virtual environment of its own; keep it out of CI.

Run:
  python bench/quality.py [--quick] [--held-out] [--repeat 3] [--methods quality,gff,...]
  python bench/quality.py --size 4096 [--repeat 3]   # time and peak memory at 4096 x 4096, 3 RGB inputs
  python bench/quality.py --figure docs/quality_crop.png
  python bench/quality.py --methods quality,gff,openfocus --openfocus /path/to/venv/bin/openfocus
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

PSNR_CAP = 100.0
TUNE_PHOTOS = ("astronaut", "camera", "brick", "grass", "gravel", "text")
HELD_PHOTOS = ("coffee", "chelsea", "rocket", "coins", "moon", "immunohistochemistry", "clock")


# --------------------------------------------------------------------------- cases


def photo(name: str) -> np.ndarray:
    from skimage import data

    im = getattr(data, name)()
    return np.ascontiguousarray(im[..., :3] if im.ndim == 3 else im)


def half_plane(h, w, degrees, offset=0.0):
    """True on one side of the line through the centre (+ offset pixels) at ``degrees`` from the x axis."""
    y, x = np.mgrid[0:h, 0:w]
    t = math.radians(degrees)
    return (x - (w - 1) / 2) * -math.sin(t) + (y - (h - 1) / 2) * math.cos(t) > offset


def ellipse(h, w, cy, cx, ry, rx):
    y, x = np.mgrid[0:h, 0:w]
    return ((y - cy * h) / (ry * min(h, w))) ** 2 + ((x - cx * w) / (rx * min(h, w))) ** 2 <= 1.0


def smooth_field(h, w, rng, scale):
    from scipy.ndimage import gaussian_filter

    return gaussian_filter(rng.standard_normal((h, w)), scale * min(h, w), mode="wrap")


def blobs(h, w, seed, scale=0.08):
    f = smooth_field(h, w, np.random.default_rng(seed), scale)
    return f > np.median(f)


def sectors3(h, w, degrees=90.0, cy=0.5, cx=0.5):
    """(H, W) int partition into three 120-degree sectors around (cy, cx) (fractions of the size)."""
    y, x = np.mgrid[0:h, 0:w]
    a = (np.degrees(np.arctan2(y - cy * (h - 1), x - cx * (w - 1))) - degrees) % 360.0
    return (a // 120.0).astype(np.int64)


def blobs3(h, w, seed, scale=0.08):
    rng = np.random.default_rng(seed)
    return np.argmax(np.stack([smooth_field(h, w, rng, scale) for _ in range(3)]), axis=0)


def bands3(h, w):
    x = np.arange(w)[None, :].repeat(h, 0)
    return np.minimum(3 * x // w, 2)


def disc_kernel(radius):
    r = int(math.ceil(radius))
    y, x = np.mgrid[-r:r + 1, -r:r + 1]
    k = (x * x + y * y <= radius * radius).astype(np.float64)
    return k / k.sum()


def blur(image, kind, amount):
    """``kind`` "gauss" (sigma ``amount``) or "disc" (radius ``amount``), per channel, float64, mirrored borders."""
    from scipy import ndimage as ndi

    f = image.astype(np.float64)
    chans = [f] if f.ndim == 2 else [f[..., c] for c in range(f.shape[2])]
    if kind == "gauss":
        out = [ndi.gaussian_filter(c, amount, mode="reflect") for c in chans]
    else:
        out = [ndi.convolve(c, disc_kernel(amount), mode="reflect") for c in chans]
    return out[0] if f.ndim == 2 else np.stack(out, axis=-1)


def make_inputs(truth, partition, kind, amount, noise=0.0, seed=0):
    """K inputs from the truth and an (H, W) int partition: input k is sharp where partition == k."""
    soft = blur(truth, kind, amount)
    rng = np.random.default_rng(seed)
    out = []
    for k in range(int(partition.max()) + 1):
        m = partition == k
        if truth.ndim == 3:
            m = m[..., None]
        im = np.where(m, truth.astype(np.float64), soft)
        if noise > 0:
            im = im + rng.normal(0.0, noise, im.shape)
        out.append(np.clip(np.rint(im), 0, 255).astype(np.uint8))
    return out


def crop(image, size):
    if size is None:
        return image
    h, w = image.shape[:2]
    top, left = max(0, (h - size) // 2), max(0, (w - size) // 2)
    return np.ascontiguousarray(image[top:top + size, left:left + size])


def tune_cases(quick=False):
    """The benchmark's cases: (name, truth, inputs)."""
    photos = TUNE_PHOTOS[:3] if quick else TUNE_PHOTOS
    sigmas = (2.0,) if quick else (2.0, 3.0)
    size = 256 if quick else None
    for name in photos:
        truth = crop(photo(name), size)
        h, w = truth.shape[:2]
        masks = [("half0", half_plane(h, w, 0).astype(int)), ("half45", half_plane(h, w, 45).astype(int)),
                 ("half100", half_plane(h, w, 100, 10).astype(int)),
                 ("disc", ellipse(h, w, 0.5, 0.5, 0.3, 0.3).astype(int)),
                 ("blobs", blobs(h, w, 1).astype(int)),
                 ("sectors3", sectors3(h, w)), ("blobs3", blobs3(h, w, 2))]
        if quick:
            masks = [masks[i] for i in (1, 3, 4, 5)]
        for mask_name, part in masks:
            for s in sigmas:
                yield f"{name}/{mask_name}/g{s:g}", truth, make_inputs(truth, part, "gauss", s)


def held_out_cases(quick=False):
    """Cases the quality mode was not tuned on: other photographs, masks, blur and noise."""
    photos = HELD_PHOTOS[:3] if quick else HELD_PHOTOS
    size = 256 if quick else None
    blurs = [("g1.5", "gauss", 1.5, 0.0), ("disc3", "disc", 3.0, 0.0), ("g2.5", "gauss", 2.5, 0.0),
             ("g2+noise2", "gauss", 2.0, 2.0)]
    for p, name in enumerate(photos):
        truth = crop(photo(name), size)
        h, w = truth.shape[:2]
        masks = [("half20", half_plane(h, w, 20, -15).astype(int)), ("half70", half_plane(h, w, 70).astype(int)),
                 ("ellipse", ellipse(h, w, 0.45, 0.55, 0.22, 0.35).astype(int)),
                 ("square", (np.abs(np.mgrid[0:h, 0:w] - np.array([h / 2, w / 2])[:, None, None]).max(0)
                             < 0.25 * min(h, w)).astype(int)),
                 ("stripes", ((np.arange(w)[None, :] // max(1, w // 5)) % 2).repeat(h, 0).astype(int)),
                 ("blobs", blobs(h, w, 100 + p, 0.06).astype(int)),
                 ("bands3", bands3(h, w)), ("sectors3b", sectors3(h, w, 30.0, 0.4, 0.6))]
        if quick:
            masks = [masks[i] for i in (0, 2, 5, 6)]
        for m, (mask_name, part) in enumerate(masks):
            tag, kind, amount, noise = blurs[(m + p) % len(blurs)]
            yield (f"{name}/{mask_name}/{tag}", truth,
                   make_inputs(truth, part, kind, amount, noise, seed=1000 + 10 * p + m))


# --------------------------------------------------------------------------- methods


def quality_method():
    """``fuse(mode="quality")`` when the lead has wired it in, else ``fuse_quality`` on prepared stacks."""
    import texfuse

    try:
        texfuse.fuse([np.zeros((4, 4), np.uint8), np.ones((4, 4), np.uint8)], mode="quality")
    except texfuse.TexfuseError:
        from texfuse.pixel_fusion import _prepare
        from texfuse.quality import fuse_quality

        def run(images):
            gray, colour = _prepare(images)
            return fuse_quality(gray, colour, None, options={}, timed=lambda name: contextlib.nullcontext())["fused"]

        return run
    return lambda images: texfuse.fuse(images, mode="quality").fused


def enfuse_method():
    exe = shutil.which("enfuse")
    if exe is None:
        return None

    def run(images):
        from PIL import Image

        with tempfile.TemporaryDirectory() as tmp:
            paths = []
            for k, im in enumerate(images):
                paths.append(os.path.join(tmp, f"in{k}.png"))
                Image.fromarray(im).save(paths[-1])
            out = os.path.join(tmp, "out.tif")
            subprocess.run([exe, "--hard-mask", "--exposure-weight=0", "--saturation-weight=0",
                            "--contrast-weight=1", "-o", out, *paths], check=True,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            with Image.open(out) as f:
                arr = np.asarray(f.convert("RGB"))
        return arr

    return run


def openfocus_method(exe):
    """OpenFocus's StackMFF v3 network through its command line (``openfocus -m stackmffv3 --cpu``)."""

    def run(images):
        from PIL import Image

        with tempfile.TemporaryDirectory() as tmp:
            paths = []
            for k, im in enumerate(images):
                paths.append(os.path.join(tmp, f"in{k}.png"))
                Image.fromarray(im).save(paths[-1])
            out = os.path.join(tmp, "out.png")
            subprocess.run([exe, "-i", *paths, "-o", out, "-m", "stackmffv3", "--cpu", "--no-exposure-match"],
                           check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            with Image.open(out) as f:
                arr = np.asarray(f.convert("RGB"))
        return arr

    return run


def methods(selected=None, openfocus=None):
    import texfuse
    from texfuse import baselines

    table = {
        "paper": lambda images: texfuse.fuse(images).fused,
        "quality": quality_method(),
        "average": baselines.average,
        "max": baselines.maximum,
        "laplacian": baselines.laplacian_pyramid,
        "dwt": baselines.dwt,
        "gff": baselines.gff,
    }
    enfuse = enfuse_method()
    if enfuse is not None:
        table["enfuse"] = enfuse
    if openfocus:
        table["openfocus"] = openfocus_method(openfocus)
    if selected:
        unknown = [m for m in selected if m not in table]
        if unknown:
            sys.exit(f"unknown or unavailable methods: {unknown}; have {sorted(table)}")
        table = {m: table[m] for m in selected}
    return table


# --------------------------------------------------------------------------- scoring


def score(truth, inputs, fused):
    from texfuse import metrics

    m = metrics.fusion_metrics(inputs, fused, reference=truth)
    return {"PSNR": m["PSNR"], "SSIM": m["SSIM"], "QABF": m["QABF"], "QMI": m["QMI"]}


def evaluate(cases, table, repeat=1, per_case=None):
    rows = {name: {"PSNR": [], "SSIM": [], "QABF": [], "QMI": [], "time": [], "exact": 0} for name in table}
    truth_rows = {"QABF": [], "QMI": []}
    for case, truth, inputs in cases:
        t = score(truth, inputs, np.dstack([truth] * 3) if truth.ndim == 2 else truth)
        truth_rows["QABF"].append(t["QABF"])
        truth_rows["QMI"].append(t["QMI"])
        for name, fn in table.items():
            times = []
            for _ in range(repeat):
                t0 = time.perf_counter()
                fused = fn(inputs)
                times.append(time.perf_counter() - t0)
            s = score(truth, inputs, fused)
            if math.isinf(s["PSNR"]):
                rows[name]["exact"] += 1
            for key in ("PSNR", "SSIM", "QABF", "QMI"):
                rows[name][key].append(min(s[key], PSNR_CAP) if key == "PSNR" else s[key])
            rows[name]["time"].append(statistics.median(times))
            if per_case is not None:
                per_case.append({"case": case, "method": name, **s, "time": statistics.median(times)})
    return rows, truth_rows


def print_table(title, rows, truth_rows, n_cases):
    print(f"\n{title} ({n_cases} cases)")
    print(f"{'method':<10} {'PSNR dB':>8} {'SSIM':>7} {'Q^AB/F':>7} {'QMI':>7} {'s/case':>8} {'exact':>6}")
    for name, r in sorted(rows.items(), key=lambda kv: -np.mean(kv[1]["PSNR"])):
        print(f"{name:<10} {np.mean(r['PSNR']):8.2f} {np.mean(r['SSIM']):7.4f} {np.mean(r['QABF']):7.4f} "
              f"{np.mean(r['QMI']):7.4f} {statistics.median(r['time']):8.3f} {r['exact']:6d}")
    print(f"{'(truth)':<10} {'':>8} {'':>7} {np.mean(truth_rows['QABF']):7.4f} {np.mean(truth_rows['QMI']):7.4f}")
    if "quality" in rows and "paper" in rows:
        ratio = [q / p for q, p in zip(rows["quality"]["time"], rows["paper"]["time"])]
        print(f"quality / paper time per case: median {statistics.median(ratio):.2f}, max {max(ratio):.2f}")


# --------------------------------------------------------------------------- size / memory


def _child_peak(size, mode, repeat):
    """Run one mode on 3 RGB size x size inputs in this process; print median time and VmHWM as JSON."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from fusion import make_inputs as fusion_inputs  # bench/fusion.py: the 4096 inputs of issue 2

    import texfuse

    images = fusion_inputs(size)
    run = quality_method() if mode == "quality" else (lambda ims: texfuse.fuse(ims).fused)
    run([im[:64, :64] for im in images])  # compile / load the numba cache first
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        run(images)
        times.append(time.perf_counter() - t0)
    hwm = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM"))
    print(json.dumps({"mode": mode, "median_s": statistics.median(times), "times": times, "vmhwm_kib": hwm}))


def size_bench(size, repeat):
    print(f"3 RGB inputs of {size} x {size} (bench/fusion.py's), median of {repeat}, each mode in its own process")
    out = {}
    for mode in ("paper", "quality"):
        proc = subprocess.run([sys.executable, __file__, "--child", mode, "--size", str(size),
                               "--repeat", str(repeat)], capture_output=True, text=True, check=True)
        out[mode] = json.loads(proc.stdout.strip().splitlines()[-1])
        r = out[mode]
        print(f"  {mode:<8} {r['median_s']:7.3f} s   peak RSS {r['vmhwm_kib'] / 2**20:6.2f} GiB   "
              f"(runs {', '.join(f'{t:.3f}' for t in r['times'])})")
    print(f"  quality / paper: {out['quality']['median_s'] / out['paper']['median_s']:.2f}")


# --------------------------------------------------------------------------- figure


def figure(path):
    """One crop across a focus boundary: inputs, paper, quality, GFF and |result - truth| (x 8)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import texfuse
    from texfuse import baselines

    truth = photo("astronaut")
    h, w = truth.shape[:2]
    part = half_plane(h, w, 100, 10).astype(int)
    inputs = make_inputs(truth, part, "gauss", 3.0)
    results = {"paper mode": texfuse.fuse(inputs).fused, "quality mode": quality_method()(inputs),
               "GFF": baselines.gff(inputs)}
    from texfuse.metrics import psnr

    ys, xs = slice(150, 278), slice(196, 324)  # 128 x 128 across the focus boundary, chin to helmet
    panels = [("input A", inputs[0]), ("input B", inputs[1])]
    for name, im in results.items():
        panels.append((f"{name}\n{psnr(truth, im):.1f} dB (whole image)", im))
    fig, axes = plt.subplots(2, 5, figsize=(12.5, 5.6))
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (name, im) in zip(axes[0], panels):
        ax.imshow(im[ys, xs], interpolation="nearest")
        ax.set_title(name, fontsize=10)
    axes[1, 0].imshow(truth[ys, xs], interpolation="nearest")
    axes[1, 0].set_title("truth", fontsize=10)
    axes[1, 1].imshow(part[ys, xs], cmap="gray", interpolation="nearest")
    axes[1, 1].set_title("focus mask (A sharp: black)", fontsize=10)
    for ax, (name, im) in zip(axes[1, 2:], results.items()):
        err = np.abs(im[ys, xs].astype(int) - truth[ys, xs].astype(int)).max(axis=2)
        ax.imshow(np.clip(err * 8, 0, 255), cmap="magma", vmin=0, vmax=255, interpolation="nearest")
        ax.set_title(f"|{name} - truth| x 8", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=80)
    print(f"wrote {path}")


# --------------------------------------------------------------------------- main


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 photographs cropped to 256, fewer masks, sigma 2")
    ap.add_argument("--held-out", action="store_true", help="also print the held-out table")
    ap.add_argument("--held-out-only", action="store_true", help="print only the held-out table")
    ap.add_argument("--methods", help="comma-separated subset of the methods")
    ap.add_argument("--repeat", type=int, default=1, help="runs per case (the median time is kept)")
    ap.add_argument("--size", type=int, help="time paper and quality mode on 3 RGB inputs of this size")
    ap.add_argument("--figure", help="write the README crop figure here")
    ap.add_argument("--json", help="write every per-case score here")
    ap.add_argument("--openfocus", metavar="EXE",
                    help="also run OpenFocus's StackMFF v3 through this openfocus executable (needs torch; by hand only)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        return _child_peak(args.size, args.child, args.repeat)
    if args.figure:
        return figure(args.figure)
    if args.size:
        return size_bench(args.size, args.repeat)
    table = methods(args.methods.split(",") if args.methods else None, args.openfocus)
    per_case = [] if args.json else None
    # warm up: numba compilation / cache load is not a per-case time
    warm = [np.zeros((32, 32, 3), np.uint8), np.full((32, 32, 3), 9, np.uint8)]
    for fn in table.values():
        fn(warm)
    print(f"methods: {', '.join(table)}; {'quick' if args.quick else 'full'} run; PSNR of an exact result "
          f"counts {PSNR_CAP:g} dB")
    if not args.held_out_only:
        cases = list(tune_cases(args.quick))
        rows, truth_rows = evaluate(cases, table, args.repeat, per_case)
        print_table("Multi-focus benchmark", rows, truth_rows, len(cases))
    if args.held_out or args.held_out_only:
        cases = list(held_out_cases(args.quick))
        rows, truth_rows = evaluate(cases, table, args.repeat, per_case)
        print_table("Held out (not tuned on)", rows, truth_rows, len(cases))
    if args.json:
        Path(args.json).write_text(json.dumps(per_case, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
