"""Alignment: register every input to the reference and resample it into that frame.

Texture captures are rarely pixel-aligned: a hand-held camera moves, a tripod
head creeps, refocusing changes the scale ("focus breathing"). ``register``
finds, for every input k, the transform of the chosen model that maps the
reference frame onto input k; ``warp`` resamples every input (bilinear) into
the reference frame and says where it has no data.

Convention (SPEC section 12): ``transforms[k]`` maps a pixel (x, y, 1) of the
reference frame to the point of input k that is sampled for it. Pixel centres
are at integer coordinates, x runs right and y runs down; for a homography the
result is divided by its third coordinate. ``transforms[reference]`` is the
identity. (OpenCV's ``findTransformECC(template, input)`` returns its warp
matrix in this same convention, with the reference as template: the matrix
``warpAffine(input, M, flags=WARP_INVERSE_MAP)`` samples with.)

Method: inverse-compositional Lucas-Kanade (Baker and Matthews 2004) with a
global gain and offset fitted at every iteration, so that it maximises the
same normalised correlation as ECC (Evangelidis and Psarakis 2008), coarse to
fine over a pyramid of 2 x 2 block means, each level lightly smoothed
(the 3 x 3 binomial). The
coarsest level (at most 128 px a side) starts from the identity and from the
phase-correlation peak, and keeps the second only when it correlates clearly
better (a periodic texture also matches itself one period away), so shifts of
5 % of the image size and more are found. Gaussian defocus is symmetric, so a sharp and a
blurred view of one region still correlate best where they line up: this is
why it works on multi-focus inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._kernels import align as _k
from ._threads import map_tasks, thread_count
from .errors import TexfuseError
from .progress import ensure

#: the transform models, from the fewest parameters to the most
MODELS = ("translation", "similarity", "affine", "homography")
#: the smallest image side that can be registered (pixels)
MIN_SIZE = 16
#: the coarsest pyramid level has at most this many pixels a side
_COARSEST = 128
#: sampled reference pixels per pyramid level (a jittered lattice when the level has more)
_SAMPLES = 1 << 18
#: a registration whose final normalised correlation is below this has failed
MIN_CORRELATION = 0.5
#: the plausible range of a transform: scale, rotation (degrees), shift (fraction of the size),
#: perspective (the ratio of the homogeneous coordinate between the centre and a corner)
PLAUSIBLE = dict(scale=(0.8, 1.25), rotation=10.0, shift=0.2, perspective=(0.8, 1.25))
# iteration limits and stopping steps (pixels of the level) of the coarse levels and the finest
_ITER_COARSE, _ITER_FINE = 50, 30
_TOL_COARSE, _TOL_FINE = 0.01, 0.002
#: the phase-correlation start replaces the identity's only when its correlation is higher by this much
_PERIODIC_MARGIN = 0.02
#: the finest level fails to converge when its last step still moved a corner this far (px)
_STEP_FAIL = 0.1


@dataclass
class Registration:
    """The transforms that align every input with the reference, and how well they fit.

    Attributes
    ----------
    model : str
        One of ``MODELS``.
    reference : int
        Index of the reference input (its transform is the identity).
    transforms : (K, 3, 3) float64
        ``transforms[k]`` maps a reference pixel (x, y, 1) to the point of input
        k sampled for it (divide by the third coordinate for a homography).
    residuals : (K,) float64
        RMS intensity residual (gray levels, 0..255 scale) on the finest
        registration level: input k sampled through ``transforms[k]`` against
        ``gain * reference + offset`` (the gain and offset fitted by least
        squares), over the sampled reference pixels whose point lies inside
        input k. The images compared are the gray images smoothed by the 3 x 3
        binomial. 0 for the reference.
    correlation : (K,) float64
        The normalised cross-correlation at the solution on the same samples
        (the ECC criterion), 1 for the reference.
    iterations : (K,) int64
        Iterations over all pyramid levels (0 for the reference).
    converged : (K,) bool
        The last step on the finest level moved every image corner by less
        than 0.002 px (True for the reference). A registration whose last step
        stays under 0.1 px is still accepted, with False here; beyond that it
        is an error.
    """

    model: str
    reference: int
    transforms: np.ndarray
    residuals: np.ndarray
    correlation: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray


def check_model(model) -> str:
    """Return ``model`` if it is one of ``MODELS``; otherwise raise TexfuseError naming ``align``."""
    if not isinstance(model, str) or model not in MODELS:
        raise TexfuseError(f"`align` must be one of {', '.join(MODELS)}, got {model!r}")
    return model


def register(gray, model: str, *, reference: int = 0, names=None, progress=None) -> Registration:
    """Register every input of a gray stack to the reference input.

    Parameters
    ----------
    gray : (K, H, W) float64
        BT.601 gray images on the 0..255 scale (``texfuse.to_gray``), inputs of
        one surface; they may be focused or lit differently.
    model : {"translation", "similarity", "affine", "homography"}
        The transform model: a shift; shift, rotation and uniform scale; a
        general affine map; a projective map.
    reference : int
        The input whose frame the others are registered to (default 0).
    names : sequence of str, optional
        The inputs' names (their files) for the messages; default "input k".
    progress : optional
        A progress object (``texfuse.progress``): stage ``"align"``, one step
        per input registered.

    Returns
    -------
    Registration
        ``transforms`` (K, 3, 3) float64 mapping reference pixels to input
        pixels (module docstring), ``residuals``, ``correlation``,
        ``iterations``, ``converged``.

    Raises
    ------
    TexfuseError
        A bad ``model`` ("`align` must be one of ..."); images smaller than 16
        pixels a side or constant images (they have nothing to register on);
        a registration that does not converge, ends with a normalised
        correlation below 0.5, or finds a transform outside the plausible range
        (scale of the local linear part outside 0.8..1.25, rotation over 10
        degrees, the image centre moved more than 20 % of the width or height,
        a homography whose third coordinate varies over the image by more than
        0.8..1.25): "`align`: input k could not be registered to input 0 (...)".

    Notes
    -----
    Inverse-compositional Lucas-Kanade (Baker and Matthews 2004) with a global
    gain and offset refitted every iteration (the ECC criterion of Evangelidis
    and Psarakis 2008), coarse to fine over a pyramid of 2 x 2 block means; the
    parameters live in coordinates centred on the image and scaled by half
    its larger side, so the normal equations stay well conditioned at any
    size. Each level samples at most 2**18 reference pixels (every pixel, or
    one pixel at random in each cell of a lattice: a plain lattice aliases);
    the finest level is the full resolution. Registering a 1024 x 1024 pair
    takes about 0.1 s and a 4096 x 4096 pair 0.3 to 0.7 s on two shared cores
    (``bench/align.py``).

    On multi-focus pairs the sharp / blurred mismatch biases the optimum a
    little: 0.04 px RMS over the image corners on average on the 512-pixel
    protocol of ``bench/align.py`` (blur sigma 2 and 3), at most 0.15 px.

    Examples
    --------
    >>> from skimage import data  # doctest: +SKIP
    >>> from scipy import ndimage  # doctest: +SKIP
    >>> a = data.camera().astype(float)  # doctest: +SKIP
    >>> b = ndimage.shift(a, (1.5, -2.25), mode="nearest")  # b(x - 2.25, y + 1.5) = a(x, y)  # doctest: +SKIP
    >>> register(np.stack([a, b]), "translation").transforms[1].round(2)  # doctest: +SKIP
    array([[ 1.  ,  0.  , -2.26],
           [ 0.  ,  1.  ,  1.5 ],
           [ 0.  ,  0.  ,  1.  ]])

    (The 0.01 px left is the bias of bilinear interpolation at a quarter-pixel
    offset.)
    """
    model = check_model(model)
    gray = _check_stack(gray)
    K, H, W = gray.shape
    if not isinstance(reference, (int, np.integer)) or not 0 <= reference < K:
        raise TexfuseError(f"`reference` must be an input index in 0..{K - 1}, got {reference!r}")
    reference = int(reference)

    def label(k):
        return f"input {k} ('{names[k]}')" if names is not None and k < len(names) else f"input {k}"

    transforms = np.tile(np.eye(3), (K, 1, 1))
    residuals = np.zeros(K)
    correlation = np.ones(K)
    iterations = np.zeros(K, dtype=np.int64)
    converged = np.ones(K, dtype=bool)
    others = [k for k in range(K) if k != reference]
    if not others:
        return Registration(model, reference, transforms, residuals, correlation, iterations, converged)
    if min(H, W) < MIN_SIZE:
        raise TexfuseError(f"`align`: the images are {W}x{H}; registration needs at least "
                           f"{MIN_SIZE} pixels a side")
    for k in [reference] + others:
        if np.ptp(gray[k]) == 0:
            raise TexfuseError(f"`align`: {label(k)} is a constant image; there is nothing to register it on")
    frame = _Frame(H, W)
    ref_pyr = _pyramid(gray[reference])
    ref_levels = [_Template(level, frame.normaliser(i), _SAMPLES if i == 0 else _SAMPLES // 4)
                  for i, level in enumerate(ref_pyr)]
    with ensure(progress).stage("align", total=len(others)) as task:
        for k in others:
            try:
                fit = _register_pair(ref_levels, _pyramid(gray[k]), frame, model)
                reason = fit.failure or plausibility(fit.transform, W, H, model)
            except np.linalg.LinAlgError:
                reason = "the normal equations are singular"
                fit = None
            if reason:
                raise TexfuseError(f"`align`: {label(k)} could not be registered to {label(reference)} ({reason})")
            transforms[k] = fit.transform
            residuals[k] = fit.residual
            correlation[k] = fit.correlation
            iterations[k] = fit.iterations
            converged[k] = fit.converged
            task.advance()
    return Registration(model, reference, transforms, residuals, correlation, iterations, converged)


def warp(gray, colour, transforms, *, reference: int = 0):
    """Resample every input (bilinear) into the reference frame.

    Parameters
    ----------
    gray : (K, H, W) float64
        Gray stack.
    colour : (K, H, W, 3) uint8
        Colour stack of the same inputs.
    transforms : (K, 3, 3) float64
        ``transforms[k]`` maps a reference pixel (x, y, 1) to the point of
        input k sampled for it (``Registration.transforms``); a last row other
        than (0, 0, 1) makes it projective (divided by the third coordinate).
    reference : int
        The input whose values fill the pixels another input does not cover.

    Returns
    -------
    gray_w : (K, H, W) float64
    colour_w : (K, H, W, 3) uint8
        Input k sampled at ``transforms[k] @ (x, y, 1)``: bilinear, colour
        interpolated in float and rounded half to even. An input whose
        transform is exactly the identity is copied bit for bit.
    valid : (K, H, W) bool
        True where the sampled point lies inside input k, that is in
        [0, W-1] x [0, H-1] (a projective point with third coordinate <= 0 is
        outside). Where it is False the warped gray and colour are the
        reference input's own values, a fill that the fusion must ignore.

    Examples
    --------
    >>> t = np.tile(np.eye(3), (2, 1, 1)); t[1, 0, 2] = 0.5  # doctest: +SKIP
    >>> g, c, valid = warp(gray, colour, t)  # input 1 half a pixel to the left  # doctest: +SKIP
    >>> valid[1, :, -1].any()  # its last column samples x = W - 0.5: outside  # doctest: +SKIP
    False
    """
    gray = _check_stack(gray)
    K, H, W = gray.shape
    colour = np.asarray(colour)
    if colour.shape != (K, H, W, 3) or colour.dtype != np.uint8:
        raise TexfuseError(f"`colour` must be a ({K}, {H}, {W}, 3) uint8 stack, got {colour.shape} {colour.dtype}")
    transforms = np.asarray(transforms, dtype=np.float64)
    if transforms.shape != (K, 3, 3) or not np.all(np.isfinite(transforms)):
        raise TexfuseError(f"`transforms` must be a finite ({K}, 3, 3) array, got shape {transforms.shape}")
    if not isinstance(reference, (int, np.integer)) or not 0 <= reference < K:
        raise TexfuseError(f"`reference` must be an input index in 0..{K - 1}, got {reference!r}")
    colour = np.ascontiguousarray(colour)
    gray_w = np.empty_like(gray)
    colour_w = np.empty_like(colour)
    valid = np.ones((K, H, W), dtype=bool)
    for k in range(K):
        m = transforms[k]
        if np.array_equal(m, np.eye(3)):
            gray_w[k] = gray[k]
            colour_w[k] = colour[k]
            continue
        projective = bool(m[2, 0] != 0.0 or m[2, 1] != 0.0 or m[2, 2] != 1.0)
        _rows(_k.warp_rows, H, gray[k], colour[k], np.ascontiguousarray(m), projective,
              gray[reference], colour[reference], gray_w[k], colour_w[k], valid[k])
    return gray_w, colour_w, valid


def plausibility(transform, width: int, height: int, model: str = "homography") -> str | None:
    """Why a transform is outside the plausible range of a capture, or None when it is inside.

    Checked in this order: a homography's third coordinate at every corner,
    relative to its value at the centre, must lie in 0.8..1.25 (no strong
    perspective); the local linear part at the image centre (the Jacobian of
    the map, for a homography) must keep the orientation (no mirror), have
    singular values in 0.8..1.25 and rotate by at most 10 degrees; the image
    centre must move by at most 20 % of the width and of the height.
    """
    m = np.asarray(transform, dtype=np.float64)
    c = np.array([(width - 1) / 2.0, (height - 1) / 2.0, 1.0])
    w = m[2] @ c
    if not w > 0:
        return "the centre maps to infinity"
    p = (m @ c)[:2] / w
    jac = (m[:2, :2] - np.outer(p, m[2, :2])) / w  # d(p)/d(x, y) at the centre
    if model == "homography":
        corners = np.array([[0, 0, 1], [width - 1, 0, 1], [0, height - 1, 1], [width - 1, height - 1, 1]], float)
        ratio = (corners @ m[2]) / w
        lo, hi = PLAUSIBLE["perspective"]
        if ratio.min() < lo or ratio.max() > hi:
            return f"perspective too strong (third coordinate {ratio.min():.3g}..{ratio.max():.3g} of the centre's)"
    s = np.linalg.svd(jac, compute_uv=False)
    lo, hi = PLAUSIBLE["scale"]
    if np.linalg.det(jac) <= 0:
        return "the transform mirrors the image"
    if s[-1] < lo or s[0] > hi:
        return f"scale {s[-1]:.3g}..{s[0]:.3g} is outside {lo}..{hi}"
    angle = math.degrees(math.atan2(jac[1, 0] - jac[0, 1], jac[0, 0] + jac[1, 1]))
    if abs(angle) > PLAUSIBLE["rotation"]:
        return f"rotation {angle:.3g} degrees is beyond {PLAUSIBLE['rotation']:g}"
    dx, dy = p - c[:2]
    if abs(dx) > PLAUSIBLE["shift"] * width or abs(dy) > PLAUSIBLE["shift"] * height:
        return f"shift ({dx:.4g}, {dy:.4g}) px is beyond {PLAUSIBLE['shift']:.0%} of the {width}x{height} image"
    return None


# --- internals --------------------------------------------------------------------------------------


def _check_stack(gray) -> np.ndarray:
    """A (K, H, W) finite float64 C-contiguous stack, or TexfuseError naming `gray`."""
    arr = np.asarray(gray)
    if arr.ndim != 3 or 0 in arr.shape:
        raise TexfuseError(f"`gray` must be a (K, H, W) stack of gray images, got shape {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise TexfuseError("`gray` has NaN or infinite values")
    return arr


def _rows(kernel, n, *args, min_chunk=16) -> None:
    """Run ``kernel(lo, hi, *args)`` over rows 0..n-1 in chunks on the shared pool."""
    threads = thread_count()
    chunk = max(min_chunk, -(-n // (threads * 4)))
    map_tasks(lambda lo: kernel(lo, min(n, lo + chunk), *args), range(0, n, chunk))


class _Frame:
    """The normalised coordinates the parameters live in, for every pyramid level.

    A full-resolution pixel x maps to u = (x - cx) / r with cx = (W - 1) / 2
    and r = max(W - 1, H - 1) / 2 (likewise y). Level l's pixel x_l is centred
    on the full-resolution point 2^l x_l + (2^l - 1) / 2 (2 x 2 block means).
    """

    def __init__(self, height: int, width: int):
        self.height, self.width = height, width
        self.cx, self.cy = (width - 1) / 2.0, (height - 1) / 2.0
        self.r = max(width - 1, height - 1) / 2.0

    def normaliser(self, level: int) -> np.ndarray:
        """(3, 3): level-l pixel coordinates -> normalised coordinates."""
        s = float(2 ** level)
        o = (s - 1.0) / 2.0
        return np.array([[s / self.r, 0.0, (o - self.cx) / self.r],
                         [0.0, s / self.r, (o - self.cy) / self.r],
                         [0.0, 0.0, 1.0]])

    def to_pixels(self, m_u: np.ndarray, level: int = 0) -> np.ndarray:
        n = self.normaliser(level)
        return np.linalg.solve(n, m_u @ n)

    def to_normalised(self, m_px: np.ndarray, level: int = 0) -> np.ndarray:
        n = self.normaliser(level)
        return n @ m_px @ np.linalg.inv(n)


def _pyramid(image: np.ndarray) -> list[np.ndarray]:
    """Levels 0 (the image itself) .. L of 2 x 2 block means.

    The coarsest level is the first with at most ``_COARSEST`` pixels a side,
    or the last whose sides stay at least ``MIN_SIZE``. Registration compares
    every level smoothed by the 3 x 3 binomial; the kernels smooth on the fly
    where they sample, so no smoothed copy is made.
    """
    levels = [image]
    while max(levels[-1].shape) > _COARSEST and min(levels[-1].shape) // 2 >= MIN_SIZE:
        h, w = levels[-1].shape
        nxt = np.empty((h // 2, w // 2))
        _rows(_k.downsample_rows, h // 2, levels[-1], nxt)
        levels.append(nxt)
    return levels


def _params_matrix(model: str, p) -> np.ndarray:
    """The 3 x 3 matrix of the model's parameters p (p = 0 is the identity)."""
    m = np.eye(3)
    if model == "translation":
        m[0, 2], m[1, 2] = p
    elif model == "similarity":
        a, b, tx, ty = p
        m[:2] = [[1 + a, -b, tx], [b, 1 + a, ty]]
    else:
        m[:2] = [[1 + p[0], p[1], p[2]], [p[3], 1 + p[4], p[5]]]
        if model == "homography":
            m[2, :2] = p[6], p[7]
    return m


#: the kernels' model codes
_MODEL_CODE = {model: code for code, model in enumerate(MODELS)}
#: parameters of each model
_NPARAMS = {"translation": 2, "similarity": 4, "affine": 6, "homography": 8}


class _Template:
    """One pyramid level of the reference: the sampled pixels and their steepest-descent rows.

    The same samples serve every input at that level; the rows are made for
    each model on first use (``for_model``). The finest level samples up to
    ``_SAMPLES`` pixels, the coarser ones a quarter of that: they only have
    to bring the estimate near enough for the next level.
    """

    def __init__(self, level: np.ndarray, normaliser: np.ndarray, budget: int):
        h, w = level.shape
        stride = max(1, math.ceil(math.sqrt(max(h - 2, 1) * max(w - 2, 1) / budget)))
        ys, xs = np.mgrid[1:h - 1:stride, 1:w - 1:stride]
        if stride > 1:
            # one pixel at random in each stride x stride cell (a lattice aliases), the cells of one row of
            # cells sharing their row, so that the samples are visited row by row through the image
            rng = np.random.default_rng(0)
            ys = np.minimum(ys + rng.integers(0, stride, (ys.shape[0], 1)), h - 2)
            xs = np.minimum(xs + rng.integers(0, stride, xs.shape), w - 2)
        self.image = level
        self.shape = (h, w)
        self.normaliser = normaliser
        self.xs = np.ascontiguousarray(xs.ravel(), dtype=np.int64)
        self.ys = np.ascontiguousarray(ys.ravel(), dtype=np.int64)
        self.t = np.empty(len(self.xs))
        self._rows = {}

    def for_model(self, model: str):
        """(sd (S, n), hessian (n, n)) for the model; fills ``t`` on the way."""
        if model not in self._rows:
            sd = np.empty((len(self.xs), _NPARAMS[model]))
            nm = self.normaliser
            _k.template_rows(self.image, self.xs, self.ys, nm[0, 0], nm[0, 2], nm[1, 2], _MODEL_CODE[model],
                             self.t, sd)
            self._rows[model] = (sd, sd.T @ sd)
        return self._rows[model]


@dataclass
class _Fit:
    transform: np.ndarray  # (3, 3) in full-resolution pixels
    residual: float
    correlation: float
    iterations: int
    converged: bool
    failure: str | None = None


@dataclass
class _Step:
    m_u: np.ndarray
    correlation: float
    residual: float
    iterations: int
    step: float  # the last step's largest corner move, in level pixels
    failure: str | None = None


def _iterate(tpl: _Template, moving: np.ndarray, m_u: np.ndarray, model: str, max_iter: int,
             tol: float) -> _Step:
    """Inverse-compositional iterations on one level, from m_u (normalised coordinates).

    Each iteration samples the moving level at the warped sample points and
    fits I = g T + b over those inside it, then takes the Gauss-Newton step
    dp = H^-1 sd^T (I - g T - b) / g (H over the inside samples) and composes
    m_u <- m_u @ W(dp)^-1. It stops when the step moves every level corner
    by less than ``tol`` pixels.
    """
    sd, hessian = tpl.for_model(model)
    n = sd.shape[1]
    S = len(tpl.t)
    norm, inv_norm = tpl.normaliser, np.linalg.inv(tpl.normaliser)
    h, w = tpl.shape
    corners = np.array([[0, 0, 1], [w - 1, 0, 1], [0, h - 1, 1], [w - 1, h - 1, 1]], float) @ norm.T
    projective = model == "homography"
    chunk = max(8192, -(-S // (thread_count() * 2)))
    bounds = list(range(0, S, chunk))
    partial = np.empty((len(bounds), 6 + 3 * n + n * n))
    rho = resid = 0.0
    step = np.inf
    for it in range(1, max_iter + 1):
        m_l = inv_norm @ m_u @ norm
        m_l = np.ascontiguousarray(m_l / m_l[2, 2]) if projective else np.ascontiguousarray(m_l)
        map_tasks(lambda i: _k.ic_sums(bounds[i], min(S, bounds[i] + chunk), tpl.xs, tpl.ys, tpl.t, sd, m_l,
                                       projective, moving, partial[i]), range(len(bounds)))
        sums = partial.sum(axis=0)
        c = sums[0]
        if c < 0.25 * S:
            return _Step(m_u, rho, resid, it, step, "less than a quarter of the reference overlaps it")
        mi, mt = sums[1] / c, sums[3] / c
        var_i, var_t, cov = sums[2] / c - mi * mi, sums[4] / c - mt * mt, sums[5] / c - mt * mi
        if var_t <= 0 or var_i <= 0:
            return _Step(m_u, 0.0, resid, it, step, "no texture where the images overlap")
        gain = cov / var_t
        rho = cov / math.sqrt(var_t * var_i)
        resid = math.sqrt(max(var_i - gain * cov, 0.0))
        if gain <= 0:
            return _Step(m_u, rho, resid, it, step, f"the images do not correlate (correlation {rho:.2f})")
        offset = mi - gain * mt
        rhs = sums[6:6 + n] - gain * sums[6 + n:6 + 2 * n] - offset * sums[6 + 2 * n:6 + 3 * n]
        h_in = hessian - sums[6 + 3 * n:].reshape(n, n)
        dp = np.linalg.solve(h_in, rhs) / gain
        if not np.all(np.isfinite(dp)):
            return _Step(m_u, rho, resid, it, step, "the step is not finite")
        d = np.linalg.inv(_params_matrix(model, dp))
        m_u = m_u @ d
        moved = corners @ d.T
        moved = moved[:, :2] / moved[:, 2:]
        step = float(np.max(np.hypot(*(moved - corners[:, :2]).T))) / norm[0, 0]
        if step < tol:
            break
    return _Step(m_u, rho, resid, it, step)


def _phase_correlation(ref: np.ndarray, mov: np.ndarray) -> tuple[float, float]:
    """The integer shift (tx, ty) with mov(x + tx, y + ty) ~ ref(x, y): the phase-correlation peak."""
    h, w = ref.shape
    window = np.outer(np.hanning(h), np.hanning(w))
    fa = np.fft.rfft2((ref - ref.mean()) * window)
    fb = np.fft.rfft2((mov - mov.mean()) * window)
    cross = fb * np.conj(fa)
    corr = np.fft.irfft2(cross / np.maximum(np.abs(cross), 1e-12), s=(h, w))
    iy, ix = np.unravel_index(int(np.argmax(corr)), corr.shape)
    return float(ix - w if ix > w // 2 else ix), float(iy - h if iy > h // 2 else iy)


def _register_pair(ref_levels: list[_Template], mov_pyr: list[np.ndarray], frame: _Frame, model: str) -> _Fit:
    """Coarse to fine: the coarsest level from two starts (identity, phase correlation), then every level."""
    top = len(ref_levels) - 1
    tpl = ref_levels[top]
    tx, ty = _phase_correlation(tpl.image, mov_pyr[top])
    iterations = 0
    best = None
    for start in [(0.0, 0.0)] + ([(tx, ty)] if (tx, ty) != (0.0, 0.0) else []):
        m_px = np.eye(3)
        m_px[:2, 2] = start
        trial = _iterate(tpl, mov_pyr[top], frame.to_normalised(m_px, top), "translation", _ITER_COARSE, _TOL_COARSE)
        iterations += trial.iterations
        # the phase-correlation start must do clearly better: a periodic texture matches itself one period
        # away as well, and the smaller motion is the more plausible one
        if trial.failure is None and (best is None or trial.correlation > best.correlation + _PERIODIC_MARGIN):
            best = trial
    if best is None:
        return _Fit(np.eye(3), 0.0, 0.0, iterations, False, trial.failure)
    m_u = best.m_u
    for level in range(top, -1, -1):
        fine = level == 0
        result = _iterate(ref_levels[level], mov_pyr[level], m_u, model,
                          _ITER_FINE if fine else _ITER_COARSE, _TOL_FINE if fine else _TOL_COARSE)
        iterations += result.iterations
        if result.failure:
            return _Fit(frame.to_pixels(result.m_u), result.residual, result.correlation, iterations, False,
                        result.failure)
        m_u = result.m_u
    transform = frame.to_pixels(m_u)
    transform /= transform[2, 2]
    if model != "homography":
        transform[2] = (0.0, 0.0, 1.0)
    converged = result.step < _TOL_FINE
    failure = None
    if result.step > _STEP_FAIL:
        failure = f"no convergence: the last step still moved a corner by {result.step:.2g} px"
    elif result.correlation < MIN_CORRELATION:
        failure = f"correlation {result.correlation:.2f} after alignment is below {MIN_CORRELATION}"
    return _Fit(transform, result.residual, result.correlation, iterations, converged, failure)
