"""Benchmark of issue 11: registration accuracy and speed, and what alignment does to the fusion.

Protocol (the multi-focus protocol of the quality benchmark, issue 10): an
all-in-focus photograph I, a focus mask M (half planes at three angles, a
disc, smooth random blobs), A = M I + (1 - M) blur(I) and B the opposite,
Gaussian blur of sigma 2 and 3, on five of scikit-image's bundled
photographs. Input B is then seen by a camera that moved: it is resampled
(cubic spline, ``scipy.ndimage.map_coordinates``) through a known similarity
T (shift up to 8 px, rotation up to 1 degree, scale 0.98..1.02), so that
B_moved(T x) = B(x) and T is the transform ``register`` should find.
Everything is seeded: two runs print the same accuracy table.

Printed per image and in total:
  * the registration error: RMS over the four image corners of
    |T_found c - T_true c| (px), for texfuse (``align="similarity"``) and for
    the peer, OpenCV's plain ``findTransformECC`` (MOTION_AFFINE, from the
    identity, on the full-resolution gray images);
  * PSNR (dB) of the fused colour image against I inside a 16-pixel margin, for:
    aligned (register + warp + ``texfuse.fuse`` of the warped stack), true
    (warp by the true T + ``texfuse.fuse``) and none (``texfuse.fuse`` of the
    misaligned inputs). Until the mask-aware fusion is wired in, the warped
    images are fused as they are (the pixels input B does not cover hold
    input A's values).
Then the registration time of one 1024 x 1024 and one 4096 x 4096 pair (a
mosaic of photographs, multi-focus, moved by a similarity), texfuse against the
peer in the same run: the median of ``--repeat`` runs each, and the ratio.

Run:  python bench/align.py [--quick] [--repeat 5] [--skip-peer] [--skip-timing]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

IMAGES = ("astronaut", "camera", "brick", "coffee", "chelsea")
MASKS = ("half 0", "half 60", "half 135", "disc", "blobs")
SIGMAS = (2.0, 3.0)
MARGIN = 16


def photograph(name: str) -> np.ndarray:
    """(H, W, 3) uint8: a bundled scikit-image photograph, gray ones replicated."""
    from skimage import data

    im = getattr(data, name)()
    return np.repeat(im[:, :, None], 3, axis=2) if im.ndim == 2 else im[:, :, :3]


def focus_mask(kind: str, h: int, w: int, rng) -> np.ndarray:
    """(H, W) float64 in {0, 1}: where input A is sharp."""
    from scipy.ndimage import gaussian_filter

    ys, xs = np.mgrid[0:h, 0:w].astype(float)
    if kind.startswith("half"):
        a = np.radians(float(kind.split()[1]))
        d = (xs - w / 2) * np.cos(a) + (ys - h / 2) * np.sin(a)
        return (d < 0).astype(float)
    if kind == "disc":
        return ((xs - w / 2) ** 2 + (ys - h / 2) ** 2 < (0.3 * min(h, w)) ** 2).astype(float)
    noise = gaussian_filter(rng.standard_normal((h, w)), 0.08 * min(h, w))
    return (noise > np.median(noise)).astype(float)


def similarity(tx, ty, degrees, scale, w, h) -> np.ndarray:
    """(3, 3): rotation and scale about the image centre, then the shift (tx, ty)."""
    c = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    a = np.radians(degrees)
    r = scale * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    t = np.eye(3)
    t[:2, :2] = r
    t[:2, 2] = c - r @ c + (tx, ty)
    return t


def random_similarity(rng, w, h) -> np.ndarray:
    return similarity(rng.uniform(-8, 8), rng.uniform(-8, 8), rng.uniform(-1, 1), rng.uniform(0.98, 1.02), w, h)


def moved(image: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``image`` as a camera moved by t sees it: out(t x) = image(x), cubic spline, uint8."""
    from scipy.ndimage import map_coordinates

    h, w = image.shape[:2]
    ys, xs = np.mgrid[0:h, 0:w].astype(float)
    p = np.linalg.inv(t) @ np.stack([xs.ravel(), ys.ravel(), np.ones(h * w)])
    coords = [p[1] / p[2], p[0] / p[2]]
    chans = [map_coordinates(image[..., c].astype(float), coords, order=3, mode="reflect").reshape(h, w)
             for c in range(image.shape[2])]
    return np.clip(np.rint(np.stack(chans, axis=2)), 0, 255).astype(np.uint8)


def multi_focus(truth: np.ndarray, mask: np.ndarray, sigma: float):
    """(A, B) uint8: A sharp where mask is 1, B sharp elsewhere."""
    from scipy.ndimage import gaussian_filter

    t = truth.astype(float)
    blur = np.stack([gaussian_filter(t[..., c], sigma) for c in range(3)], axis=2)
    m = mask[:, :, None]
    a = m * t + (1 - m) * blur
    b = (1 - m) * t + m * blur
    return [np.clip(np.rint(x), 0, 255).astype(np.uint8) for x in (a, b)]


def corner_error(found: np.ndarray, true: np.ndarray, w: int, h: int) -> float:
    """RMS over the four image corners of the distance between the points the two transforms map them to."""
    c = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float).T
    a, b = found @ c, true @ c
    d = a[:2] / a[2] - b[:2] / b[2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=0))))


def psnr(image: np.ndarray, truth: np.ndarray, margin: int = MARGIN) -> float:
    a = image[margin:-margin, margin:-margin].astype(float)
    b = truth[margin:-margin, margin:-margin].astype(float)
    mse = float(np.mean((a - b) ** 2))
    return float("inf") if mse == 0 else 10 * np.log10(255.0 ** 2 / mse)


def gray_stack(images) -> np.ndarray:
    from texfuse.images import to_gray

    return np.stack([to_gray(im) for im in images])


def peer_ecc(gray: np.ndarray, iterations: int = 100, eps: float = 1e-5) -> np.ndarray:
    """OpenCV's plain findTransformECC (MOTION_AFFINE, from the identity) -> (3, 3) in texfuse's convention.

    ``findTransformECC(template, input)`` returns W with input(W x) ~ template(x),
    the matrix ``warpAffine(..., WARP_INVERSE_MAP)`` samples with: the same
    convention as texfuse's transforms (tests/test_align.py checks it).
    """
    import cv2

    warp = np.eye(2, 3, dtype=np.float32)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, iterations, eps)
    _, warp = cv2.findTransformECC(gray[0].astype(np.float32), gray[1].astype(np.float32), warp,
                                   cv2.MOTION_AFFINE, criteria, None, 5)
    out = np.eye(3)
    out[:2] = warp
    return out


def accuracy(quick: bool, skip_peer: bool) -> None:
    from texfuse import fuse
    from texfuse.align import register, warp

    rng = np.random.default_rng(11)
    rows = []
    images = IMAGES[:2] if quick else IMAGES
    masks = MASKS[::2] if quick else MASKS
    print(f"{'image':10s} {'mask':9s} {'sigma':>5s} {'err px':>8s} {'peer px':>8s} {'aligned':>8s} {'true':>8s} "
          f"{'none':>8s} {'reg s':>6s}")
    for name in images:
        truth = photograph(name)
        h, w = truth.shape[:2]
        for kind in masks:
            for sigma in SIGMAS:
                mask = focus_mask(kind, h, w, rng)
                a, b = multi_focus(truth, mask, sigma)
                t_true = random_similarity(rng, w, h)
                colour = np.stack([a, moved(b, t_true)])
                gray = gray_stack(colour)
                t0 = time.perf_counter()
                reg = register(gray, "similarity")
                seconds = time.perf_counter() - t0
                err = corner_error(reg.transforms[1], t_true, w, h)
                peer = np.nan
                if not skip_peer:
                    try:
                        peer = corner_error(peer_ecc(gray), t_true, w, h)
                    except Exception:  # cv2.error: the peer did not converge
                        peer = np.inf
                truth_t = np.stack([np.eye(3), t_true])
                p_aligned = psnr(fuse(list(warp(gray, colour, reg.transforms)[1])).fused, truth)
                p_true = psnr(fuse(list(warp(gray, colour, truth_t)[1])).fused, truth)
                p_none = psnr(fuse(list(colour)).fused, truth)
                rows.append((name, err, peer, p_aligned, p_true, p_none, seconds))
                print(f"{name:10s} {kind:9s} {sigma:5.1f} {err:8.4f} {peer:8.4f} {p_aligned:8.2f} {p_true:8.2f} "
                      f"{p_none:8.2f} {seconds:6.3f}", flush=True)
    print()
    print(f"{'image':10s} {'cases':>5s} {'err px':>8s} {'max px':>8s} {'peer px':>8s} {'aligned':>8s} {'true':>8s} "
          f"{'none':>8s} {'al-true':>8s}")
    for name in images + ("all",):
        sel = [r for r in rows if name in ("all", r[0])]
        col = lambda i: np.array([r[i] for r in sel], float)  # noqa: E731
        peer = col(2)
        peer_text = "n/a" if np.all(np.isnan(peer)) else f"{np.median(peer):8.4f}"
        print(f"{name:10s} {len(sel):5d} {col(1).mean():8.4f} {col(1).max():8.4f} {peer_text:>8s} "
              f"{col(3).mean():8.2f} {col(4).mean():8.2f} {col(5).mean():8.2f} {col(3).mean() - col(4).mean():8.3f}")
    print("(err: texfuse's mean corner RMS error; peer: OpenCV's median, inf where it failed; PSNR in dB, "
          f"means over the cases, {MARGIN}-px margin)")
    errs = np.array([r[1] for r in rows])
    gap = np.mean([r[3] for r in rows]) - np.mean([r[4] for r in rows])
    print(f"target: mean error < 0.1 px: {errs.mean():.4f} -> {'met' if errs.mean() < 0.1 else 'NOT met'}")
    print(f"target: aligned within 0.5 dB of true: {gap:+.3f} dB -> {'met' if gap > -0.5 else 'NOT met'}")


def mosaic(size: int, rng) -> np.ndarray:
    """(size, size, 3) uint8: 512-pixel tiles of bundled photographs, picked and flipped at random (no period)."""
    from skimage.transform import resize

    tiles = []
    for name in ("astronaut", "coffee", "chelsea", "rocket", "camera", "brick", "gravel", "grass"):
        im = photograph(name)
        tiles.append(np.clip(np.rint(resize(im, (512, 512, 3), order=1, preserve_range=True)), 0, 255).astype(np.uint8))
    n = -(-size // 512)
    rows = []
    for _ in range(n):
        row = []
        for _ in range(n):
            tile = tiles[rng.integers(len(tiles))]
            row.append(tile[:: rng.choice([-1, 1]), :: rng.choice([-1, 1])])
        rows.append(np.concatenate(row, axis=1))
    return np.ascontiguousarray(np.concatenate(rows, axis=0)[:size, :size])


def timing_pair(size: int, rng) -> tuple[np.ndarray, np.ndarray]:
    """A multi-focus pair of a photograph mosaic at size x size, B moved by a similarity: (gray (2, H, W), T)."""
    from texfuse.images import to_gray

    truth = mosaic(size, rng)
    a, b = multi_focus(truth, focus_mask("half 60", size, size, rng), 2.0)
    t = similarity(5.5, -3.25, 0.7, 1.012, size, size)
    return np.stack([to_gray(a), to_gray(moved(b, t))]), t


def timing(repeat: int, skip_peer: bool) -> None:
    from texfuse.align import register

    rng = np.random.default_rng(12)
    register(timing_pair(256, rng)[0], "similarity")  # compile (or load the numba cache) first
    print()
    print(f"{'size':>9s} {'texfuse s':>10s} {'cpu s':>7s} {'err px':>8s} {'peer s':>8s} {'peer px':>8s} {'ratio':>7s}")
    for size, target in ((1024, 0.3), (4096, 2.0)):
        gray, t = timing_pair(size, rng)
        times, cpu = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            reg = register(gray, "similarity")
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
        ours = statistics.median(times)
        err = corner_error(reg.transforms[1], t, size, size)
        peer_s, peer_err = np.nan, np.nan
        if not skip_peer:
            ptimes = []
            for _ in range(1 if size > 2048 else repeat):  # the peer takes a minute at 4096
                t0 = time.perf_counter()
                try:
                    m = peer_ecc(gray)
                    peer_err = corner_error(m, t, size, size)
                except Exception:
                    peer_err = np.inf
                ptimes.append(time.perf_counter() - t0)
            peer_s = statistics.median(ptimes)
        print(f"{size:4d}x{size:<4d} {ours:10.3f} {statistics.median(cpu):7.3f} {err:8.4f} {peer_s:8.3f} "
              f"{peer_err:8.4f} {peer_s / ours:6.1f}x   (target < {target} s: {'met' if ours < target else 'NOT met'})", flush=True)
    print("(medians of wall time; cpu s: texfuse's CPU time over its threads; ratio = peer wall time / texfuse "
          "wall time; 2 cores shared with other work)")
    warp_timing(repeat, skip_peer, rng)


def warp_timing(repeat: int, skip_peer: bool, rng) -> None:
    """texfuse.align.warp of a 4096 x 4096 pair (gray and colour) against cv2.warpAffine of the same."""
    from texfuse.align import warp
    from texfuse.images import to_gray

    size = 4096
    colour = np.stack([mosaic(size, rng)] * 2)
    gray = np.stack([to_gray(c) for c in colour])
    t = np.stack([np.eye(3), similarity(5.5, -3.25, 0.7, 1.012, size, size)])
    warp(gray[:, :64, :64].copy(), colour[:, :64, :64].copy(), t)  # compile first
    ours, peer = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        warp(gray, colour, t)
        ours.append(time.perf_counter() - t0)
        if not skip_peer:
            import cv2

            t0 = time.perf_counter()
            flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
            cv2.warpAffine(gray[1], t[1][:2], (size, size), flags=flags)
            cv2.warpAffine(colour[1], t[1][:2], (size, size), flags=flags)
            peer.append(time.perf_counter() - t0)
    ours_s = statistics.median(ours)
    peer_s = statistics.median(peer) if peer else np.nan
    print(f"warp of a {size}x{size} pair (gray + colour, input 0 copied): texfuse {ours_s:.3f} s, "
          f"cv2.warpAffine {peer_s:.3f} s (ratio {peer_s / ours_s:.2f}x; OpenCV interpolates in 5-bit fixed point)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="2 images and 3 masks only")
    parser.add_argument("--repeat", type=int, default=5, help="timing repeats (the median is printed)")
    parser.add_argument("--skip-peer", action="store_true", help="no OpenCV peer")
    parser.add_argument("--skip-timing", action="store_true")
    parser.add_argument("--skip-accuracy", action="store_true")
    args = parser.parse_args(argv)
    if not args.skip_peer:
        try:
            import cv2  # noqa: F401
        except ImportError:
            print("opencv-python-headless is not installed: no peer", file=sys.stderr)
            args.skip_peer = True
    if not args.skip_accuracy:
        accuracy(args.quick, args.skip_peer)
    if not args.skip_timing:
        timing(args.repeat, args.skip_peer)
    return 0


if __name__ == "__main__":
    sys.exit(main())
