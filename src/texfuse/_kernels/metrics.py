"""Kernel of the fusion metrics (SPEC 11): the gradient sums behind SF, AG and Q^AB/F, row by row.

``texfuse.metrics`` takes the images a block of rows at a time, as float64
gray images with one row of context above and below, and runs
``gradient_rows`` over the block's rows on the shared pool; the histograms
(EN, MI, QMI) and SD stay in NumPy.
"""

import math

import numpy as np

from . import leafjit, least, most, ngjit


@leafjit
def sobel_at(g, i, j):
    """(s_x, s_y) of the 3 x 3 Sobel filter of ``g`` at (i, j), rows and columns clamped (replicated borders).

    The operations of ``scipy.ndimage.sobel`` in its order: the central
    difference along the derivative's axis, then the 1-2-1 sum across it.
    """
    H, W = g.shape
    i0, i2 = most(i - 1, 0), least(i + 1, H - 1)
    j0, j2 = most(j - 1, 0), least(j + 1, W - 1)
    sx = 2.0 * (g[i, j2] - g[i, j0]) + ((g[i0, j2] - g[i0, j0]) + (g[i2, j2] - g[i2, j0]))
    sy = 2.0 * (g[i2, j] - g[i0, j]) + ((g[i2, j0] - g[i0, j0]) + (g[i2, j2] - g[i0, j2]))
    return sx, sy


@ngjit
def gradient_rows(lo, hi, top, fused, sources, constants, rf2, cf2, ag, q_num, q_den):
    """Row sums of the squared differences, of the average gradient and of Q^AB/F's terms.

    Parameters
    ----------
    lo, hi : int
        The rows to sum, counted from ``top``: block row ``top + i`` for i in lo..hi-1.
    top : int
        The block row of the first summed row (1 when the block has a row of
        context above it, else 0).
    fused : (n, W) float64
        The fused gray image's block of rows (context included). A summed
        row with no row below it in the block is the image's last row.
    sources : (K, n, W) float64
        The sources' gray blocks.
    constants : (6,) float64
        Gamma_g, kappa_g, sigma_g, Gamma_a, kappa_a, sigma_a.
    rf2, cf2, ag : (m,) float64, output
        Per summed row: the sum of the squared differences to the right
        neighbour, to the neighbour below (0 on the last image row), and of
        ``sqrt((dx^2 + dy^2) / 2)`` with forward differences (0 across the
        last column and the last row).
    q_num, q_den : (K, m) float64, output
        Per source and row: ``sum_p Q^{SF}(p) g_S(p)`` and ``sum_p g_S(p)``.
    """
    n, W = fused.shape
    K = sources.shape[0]
    gamma_g, kappa_g, sigma_g, gamma_a, kappa_a, sigma_a = (constants[0], constants[1], constants[2],
                                                            constants[3], constants[4], constants[5])
    half_pi = np.pi / 2
    for i in range(lo, hi):
        b = top + i
        below = b + 1 < n
        r_sum = c_sum = a_sum = 0.0
        for k in range(K):
            q_num[k, i] = 0.0
            q_den[k, i] = 0.0
        for j in range(W):
            dx = fused[b, j + 1] - fused[b, j] if j + 1 < W else 0.0
            dy = fused[b + 1, j] - fused[b, j] if below else 0.0
            r_sum += dx * dx
            c_sum += dy * dy
            a_sum += np.sqrt((dx * dx + dy * dy) / 2.0)
            sx, sy = sobel_at(fused, b, j)
            g_f = np.sqrt(sx * sx + sy * sy)
            a_f = math.atan(sy / sx) if sx != 0.0 else half_pi
            for k in range(K):
                sx, sy = sobel_at(sources[k], b, j)
                g_s = np.sqrt(sx * sx + sy * sy)
                a_s = math.atan(sy / sx) if sx != 0.0 else half_pi
                high = most(g_s, g_f)
                G = least(g_s, g_f) / high if high > 0.0 else 1.0  # g_F / g_S if g_S > g_F else g_S / g_F
                A = 1.0 - abs(a_s - a_f) / half_pi
                q_g = gamma_g / (1.0 + np.exp(kappa_g * (G - sigma_g)))
                q_a = gamma_a / (1.0 + np.exp(kappa_a * (A - sigma_a)))
                q_num[k, i] += q_g * q_a * g_s
                q_den[k, i] += g_s
        rf2[i] = r_sum
        cf2[i] = c_sum
        ag[i] = a_sum
