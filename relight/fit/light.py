"""A coarse-to-fine search for the light's position, before the gradient fit.

For a candidate position p, every pixel's diffuse shading is linear in the unknowns of its
object: L = rho A + rho / pi I g with g = max(0, n.l) V / d^2, so per object and channel the
best (rho A, rho) is a closed-form line fit of L against g, and the candidate's score is the
residual left (plane pixels, and sphere pixels without the brightest ones, where the
highlight is). Candidates: the sphere's centre plus 10 distances (1.2 r to 15) times 300
directions on a Fibonacci sphere, kept above the plane; then four shrinking local grids
around the best.
The hard shadow of the sphere is in g, so the cast shadow's place on the plane is matched.
"""

from __future__ import annotations

import numpy as np

CHUNK = 64


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5 ** 0.5) * i
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)


def geometric_term(cands: np.ndarray, x: np.ndarray, n: np.ndarray, plane: np.ndarray,
                   centre: np.ndarray, radius: float) -> np.ndarray:
    """(C, P) g = max(0, n.l) V / d^2 for candidate lights (C, 3) at points x (P, 3)."""
    lv = cands[:, None, :] - x[None]
    d2 = np.einsum("cpi,cpi->cp", lv, lv)
    ndl = np.einsum("cpi,pi->cp", lv, n) / np.sqrt(d2)
    s = np.clip(np.einsum("cpi,pi->cp", lv, centre - x) / d2, 0.0, 1.0)
    q = x[None] + s[..., None] * lv
    blocked = plane[None] & (np.linalg.norm(q - centre, axis=-1) < radius)
    return np.where(blocked, 0.0, np.maximum(ndl, 0.0) / d2)


def score(cands: np.ndarray, x: np.ndarray, n: np.ndarray, radiance: np.ndarray,
          plane: np.ndarray, centre: np.ndarray, radius: float) -> np.ndarray:
    """(C,) residual sum of squares of the per-object, per-channel line fits."""
    out = np.zeros(len(cands))
    for s in range(0, len(cands), CHUNK):
        g = geometric_term(cands[s:s + CHUNK], x, n, plane, centre, radius)
        for obj in (plane, ~plane):
            if not obj.any():
                continue
            go, lo = g[:, obj], radiance[obj]  # (C, P_o), (P_o, 3)
            gm = go.mean(1, keepdims=True)
            gc = go - gm
            var = (gc * gc).mean(1)  # (C,)
            lc = lo - lo.mean(0)
            cov = gc @ lc / obj.sum()  # (C, 3)
            beta = np.where(var[:, None] > 1e-18, cov / np.maximum(var[:, None], 1e-18), 0.0)
            beta = np.maximum(beta, 0.0)  # albedo >= 0
            res = lc[None] - beta[:, None, :] * gc[..., None]
            out[s:s + CHUNK] += (res * res).sum((1, 2))
    return out


def search(x: np.ndarray, n: np.ndarray, radiance: np.ndarray, plane: np.ndarray,
           centre: np.ndarray, radius: float, height: float) -> np.ndarray:
    """(3,) the best light position found (module docstring)."""
    dirs = _fibonacci(300)
    dists = np.geomspace(1.2 * radius, 15.0, 10)
    cands = (centre + dists[:, None, None] * dirs[None]).reshape(-1, 3)
    cands = cands[cands[:, 2] > height + 0.05]
    best = cands[np.argmin(score(cands, x, n, radiance, plane, centre, radius))]
    step = 0.25 * max(np.linalg.norm(best - centre), 1.0) * 0.35
    for _ in range(4):
        g = np.arange(-3, 4) * step
        local = best + np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
        local = local[(local[:, 2] > height + 0.05)
                      & (np.linalg.norm(local - centre, axis=1) > 1.05 * radius)]
        best = local[np.argmin(score(local, x, n, radiance, plane, centre, radius))]
        step /= 3.0
    return best
