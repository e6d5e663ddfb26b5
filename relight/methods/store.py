"""Accumulating and storing one pixel's components: compiled helpers shared by kernels.

A sample is the 11-tuple (region, ambient rgb, diffuse rgb, specular rgb, lit); an
accumulator is its 10 float sums. Outputs: amb, dif, spe, com (H, W, 3), shd, mask (H, W).
"""

from __future__ import annotations

from numba import njit

from relight.jit import SCALAR


@njit(**SCALAR)
def add(acc, s):
    return (acc[0] + s[1], acc[1] + s[2], acc[2] + s[3], acc[3] + s[4], acc[4] + s[5],
            acc[5] + s[6], acc[6] + s[7], acc[7] + s[8], acc[8] + s[9], acc[9] + s[10])


@njit(**SCALAR)
def store(acc, scale, region, i, j, amb, dif, spe, com, shd, mask):
    a0, a1, a2 = acc[0] * scale, acc[1] * scale, acc[2] * scale
    f0, f1, f2 = acc[3] * scale, acc[4] * scale, acc[5] * scale
    s0, s1, s2 = acc[6] * scale, acc[7] * scale, acc[8] * scale
    amb[i, j, 0], amb[i, j, 1], amb[i, j, 2] = a0, a1, a2
    dif[i, j, 0], dif[i, j, 1], dif[i, j, 2] = f0, f1, f2
    spe[i, j, 0], spe[i, j, 1], spe[i, j, 2] = s0, s1, s2
    com[i, j, 0], com[i, j, 1], com[i, j, 2] = a0 + f0 + s0, a1 + f1 + s1, a2 + f2 + s2
    shd[i, j] = acc[9] * scale
    mask[i, j] = region


@njit(**SCALAR)
def store_sample(s, i, j, amb, dif, spe, com, shd, mask):
    """Store one sample as the pixel (k = 1: nothing to average)."""
    amb[i, j, 0], amb[i, j, 1], amb[i, j, 2] = s[1], s[2], s[3]
    dif[i, j, 0], dif[i, j, 1], dif[i, j, 2] = s[4], s[5], s[6]
    spe[i, j, 0], spe[i, j, 1], spe[i, j, 2] = s[7], s[8], s[9]
    com[i, j, 0] = s[1] + s[4] + s[7]
    com[i, j, 1] = s[2] + s[5] + s[8]
    com[i, j, 2] = s[3] + s[6] + s[9]
    shd[i, j] = s[10]
    mask[i, j] = s[0]
