"""The parametric shapes from surface points: a sphere and a horizontal ground plane.

- `fit_sphere`: RANSAC over algebraic 4-point spheres (|x|^2 = 2 c.x + r^2 - |c|^2, linear
  in c and r^2 - |c|^2) for the start, then Gauss-Newton with skipped-Huber weights (IRLS:
  Huber within ``REJECT`` robust scales, 0 beyond) on the geometric residual |x - c| - r, the
  scale from the residuals' median absolute deviation. Floaters and mislabelled points of a
  NeRF are thereby ignored, not averaged in.
- `fit_height`: the skipped-Huber location of the points' z (IRLS from the median).
- `fit_extent`: the half side of the square plane from where the images show its edge:
  above the furthest plane point seen, below the nearest point where a ray that hit nothing
  crosses the plane's height; `refine_extent` then matches the coverage of the edge pixels.
- `refine_radius`: the radius that best explains the alpha of the sphere's silhouette
  against the background (a NeRF's depth is biased along the ray; the silhouette is not).
- `label_points`: labels for a source without a label map: the plane is the dominant
  height of upward-facing points, the sphere the points above it.
Points are (P, 3) float64.
"""

from __future__ import annotations

import numpy as np

from relight.fit.errors import FitError

HUBER_K = 1.345  # Huber's constant for 95% efficiency, in units of the robust scale
MIN_POINTS = 50
REJECT = 4.0  # residuals beyond this many robust scales get no weight
RANSAC_TRIALS = 400
RANSAC_TOL = 0.01  # world units: an inlier of a RANSAC candidate


def _robust_scale(res: np.ndarray) -> float:
    return max(1.4826 * float(np.median(np.abs(res - np.median(res)))), 1e-6)


def _near_scale(res: np.ndarray, near: float = 5 * RANSAC_TOL) -> float:
    """The robust scale of the residuals within ``near`` (all of them if too few are)."""
    sel = res[np.abs(res) < near]
    return _robust_scale(sel if len(sel) >= MIN_POINTS else res)


def _huber_w(res: np.ndarray, scale: float) -> np.ndarray:
    a = np.abs(res) / (HUBER_K * scale)
    w = np.where(a <= 1.0, 1.0, 1.0 / np.maximum(a, 1e-12))
    return np.where(np.abs(res) <= REJECT * scale, w, 0.0)


def _ransac_sphere(x: np.ndarray, seed: int = 0) -> tuple[np.ndarray, float]:
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(x), (RANSAC_TRIALS, 4))
    p = x[pick]  # (T, 4, 3)
    a = np.concatenate([2.0 * p, np.ones((RANSAC_TRIALS, 4, 1))], axis=-1)
    b = np.einsum("tki,tki->tk", p, p)
    ok = np.abs(np.linalg.det(a)) > 1e-9
    sol = np.linalg.solve(a[ok], b[ok][..., None])[..., 0]  # (T', 4)
    c = sol[:, :3]
    r2 = sol[:, 3] + np.einsum("ti,ti->t", c, c)
    ok2 = r2 > 0
    c, r = c[ok2], np.sqrt(r2[ok2])
    sub = x if len(x) <= 5000 else x[rng.choice(len(x), 5000, replace=False)]
    res = np.abs(np.linalg.norm(sub[None] - c[:, None], axis=-1) - r[:, None])
    best = int(np.argmax((res < RANSAC_TOL).sum(1)))
    return c[best], float(r[best])


def fit_sphere(points: np.ndarray, iters: int = 30) -> tuple[np.ndarray, float, float]:
    """(centre (3,), radius, robust rms of |x - c| - r) of (P, 3) points on a sphere."""
    if len(points) < MIN_POINTS:
        raise FitError(f"sphere: only {len(points)} surface points seen (need at least "
                       f"{MIN_POINTS}) to fit its centre and radius")
    x = np.asarray(points, np.float64)
    c, r = _ransac_sphere(x)
    for _ in range(iters):
        diff = x - c
        dist = np.linalg.norm(diff, axis=1)
        res = dist - r
        w = _huber_w(res, _near_scale(res))
        u = diff / np.maximum(dist, 1e-12)[:, None]
        jac = np.column_stack([-u, -np.ones(len(x))])  # d res / d (c, r)
        jw = jac * w[:, None]
        step = np.linalg.solve(jw.T @ jac + 1e-12 * np.eye(4), -jw.T @ res)
        c, r = c + step[:3], r + float(step[3])
        if np.abs(step).max() < 1e-10:
            break
    res = np.linalg.norm(x - c, axis=1) - r
    return c, float(r), _near_scale(res)


def fit_height(z: np.ndarray, iters: int = 50) -> tuple[float, float]:
    """(height, robust scale) of the plane from the (P,) z of its points."""
    if len(z) < MIN_POINTS:
        raise FitError(f"plane: only {len(z)} surface points seen (need at least "
                       f"{MIN_POINTS}) to fit its height")
    z = np.asarray(z, np.float64)
    h = float(np.median(z))
    s = _robust_scale(z - h)
    for _ in range(iters):
        w = _huber_w(z - h, s)
        h_new = float(np.sum(w * z) / np.sum(w))
        if abs(h_new - h) < 1e-12:
            break
        h = h_new
    return h, s


def fit_extent(plane_points: np.ndarray, empty_o: np.ndarray, empty_d: np.ndarray,
               height: float) -> tuple[float, float]:
    """(lower, upper) bounds on the half side of the plane; upper is inf where no image
    shows the edge. Chebyshev distances from the plane's centre (0, 0, height)."""
    lower = float(np.max(np.abs(plane_points[:, :2]))) if len(plane_points) else 0.0
    dz = empty_d[:, 2]
    down = dz < -1e-9
    if not down.any():
        return lower, np.inf
    t = (height - empty_o[down, 2]) / dz[down]
    p = empty_o[down, :2] + t[:, None] * empty_d[down, :2]
    cheb = np.max(np.abs(p), axis=1)
    cheb = cheb[(t > 0) & (cheb > lower)]
    return lower, float(cheb.min()) if len(cheb) else np.inf


def label_points(points: np.ndarray, normals: np.ndarray, tol: float = 0.03) -> np.ndarray:
    """(P,) uint8 labels, 2 plane / 1 sphere / 0 neither, from geometry alone."""
    up = normals[:, 2] > 0.95
    if up.sum() < MIN_POINTS:
        raise FitError("plane: no upward-facing surface seen to label as the ground")
    z = points[up, 2]
    hist, edges = np.histogram(z, bins=np.arange(z.min(), z.max() + 0.01, 0.005))
    h0 = float(edges[np.argmax(hist)] + 0.0025)
    lab = np.zeros(len(points), np.uint8)
    lab[points[:, 2] > h0 + tol] = 1
    lab[(np.abs(points[:, 2] - h0) <= tol) & (normals[:, 2] > 0.8)] = 2
    return lab


def refine_extent(views, height: float, centre, radius: float, lo: float, hi: float,
                  k: int = 4, steps: int = 400) -> float:
    """The half side that best explains the coverage (alpha) of the pixels on the plane's
    edge: each pixel's predicted alpha is the fraction of its k x k sub-sample rays that
    cross the plane's height inside the square; pixels whose sub-samples see the sphere are
    left out. Searched on ``steps`` values in [lo, hi] (finite bounds from `fit_extent`)."""
    from relight.intersect import sphere_t_np

    cheb_all, alpha_all = [], []
    for v in views:
        o, d = v.camera.rays(k)
        hk, wk = d.shape[:2]
        dz = d[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz < -1e-9, (height - o[..., 2]) / dz, np.inf)
        p = o[..., :2] + np.where(np.isfinite(t), t, 0.0)[..., None] * d[..., :2]
        cheb = np.where(np.isfinite(t), np.max(np.abs(p), axis=-1), np.inf)
        hits_sphere = np.isfinite(sphere_t_np(o, d, centre, radius))
        cheb = cheb.reshape(hk // k, k, wk // k, k).transpose(0, 2, 1, 3).reshape(
            hk // k, wk // k, k * k)
        sph = hits_sphere.reshape(hk // k, k, wk // k, k).any(axis=(1, 3))
        near = (cheb.min(-1) <= hi) & (cheb.max(-1) >= lo) & ~sph
        cheb_all.append(cheb[near])
        alpha_all.append(v.alpha[near])
    cheb, alpha = np.concatenate(cheb_all), np.concatenate(alpha_all)
    if not len(cheb):
        return 0.5 * (lo + hi)
    es = np.linspace(lo, hi, steps)
    cost = [float(np.sum(((cheb <= e).mean(-1) - alpha) ** 2)) for e in es]
    best = np.flatnonzero(np.asarray(cost) <= min(cost) + 1e-12)
    return float(es[best].mean())


def _blocks(a: np.ndarray, k: int) -> np.ndarray:
    """(h*k, w*k) sub-sample values -> (h, w, k*k) per pixel."""
    hk, wk = a.shape[:2]
    return a.reshape(hk // k, k, wk // k, k).transpose(0, 2, 1, 3).reshape(hk // k, wk // k,
                                                                           k * k)


def refine_radius(views, centre, radius: float, height: float, extent: float, k: int = 4,
                  span: float = 0.06, steps: int = 241) -> tuple[float, int]:
    """(radius, pixels used): the radius that best explains the coverage (alpha) of pixels on
    the sphere's silhouette against the background, the centre kept. A sub-sample ray is
    covered where it passes within the radius of the centre or hits the plane; only pixels
    with a sub-sample within ``span`` of the silhouette, and none of those on the plane,
    count. Depth from a NeRF is biased along the ray; the silhouette is not. Returns the
    given radius and 0 when no such pixel is seen."""
    from relight.intersect import plane_t_np

    c = np.asarray(centre, np.float64)
    qs, pls, als = [], [], []
    for v in views:
        o, d = v.camera.rays(k)
        oc = o - c
        b = np.einsum("...i,...i->...", oc, d)
        q = np.linalg.norm(oc - b[..., None] * d, axis=-1)
        q = np.where(b < 0.0, q, np.inf)  # the centre in front of the camera
        pl = np.isfinite(plane_t_np(o, d, height, extent))
        qb, pb = _blocks(q, k), _blocks(pl, k)
        edge = np.abs(qb - radius) < span
        use = edge.any(-1) & ~(edge & pb).any(-1)
        qs.append(qb[use])
        pls.append(pb[use])
        als.append(v.alpha[use])
    q, pl, alpha = np.concatenate(qs), np.concatenate(pls), np.concatenate(als)
    if len(q) < MIN_POINTS:
        return radius, int(len(q))
    rs = np.linspace(radius - span, radius + span, steps)
    cost = [float(np.sum((((q <= rr) | pl).mean(-1) - alpha) ** 2)) for rr in rs]
    best = np.flatnonzero(np.asarray(cost) <= min(cost) + 1e-12)
    return float(rs[best].mean()), int(len(q))


def _blocks3(a: np.ndarray, k: int) -> np.ndarray:
    hk, wk, c = a.shape
    return a.reshape(hk // k, k, wk // k, k, c).transpose(0, 2, 1, 3, 4).reshape(
        hk // k, wk // k, k * k, c)


def fit_plane_edge(views, centre, radius: float, h0: float, e0: float, k: int = 4,
                   span_h: float = 0.2, span_e: float = 0.6):
    """(height, half side, edge pixels used) of the square plane that best explain the
    coverage (alpha) of the pixels on its edge against the background, searched jointly
    (coarse-to-fine grids around ``h0``, ``e0``). Views from different elevations see the
    edge move differently with the height and the half side, so both are pinned by alpha
    alone (a NeRF's depth of a plane is biased; its silhouette is not). None when fewer than
    ``MIN_POINTS`` such pixels are seen."""
    from relight.intersect import sphere_t_np

    os_, ds, als = [], [], []
    for v in views:
        part = (v.alpha > 0.5 / 255.0) & (v.alpha < 254.5 / 255.0)
        if not part.any():
            continue
        hh, ww = part.shape
        pad = np.pad(part, 1)
        band = np.zeros_like(part)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                band |= pad[dy:dy + hh, dx:dx + ww]
        o, d = v.camera.rays(k)
        near_sph = _blocks(np.isfinite(sphere_t_np(o, d, centre, radius + 0.1)), k).any(-1)
        use = band & ~near_sph
        os_.append(_blocks3(o, k)[use])
        ds.append(_blocks3(d, k)[use])
        als.append(v.alpha[use])
    if not os_ or sum(len(a) for a in als) < MIN_POINTS:
        return None
    o, d, alpha = np.concatenate(os_), np.concatenate(ds), np.concatenate(als)
    down = d[..., 2] < -1e-9

    def cheb_at(h: float) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(down, (h - o[..., 2]) / d[..., 2], np.inf)
        p = o[..., :2] + np.where(np.isfinite(t) & (t > 0), t, 0.0)[..., None] * d[..., :2]
        return np.where(np.isfinite(t) & (t > 0), np.max(np.abs(p), axis=-1), np.inf)

    def best_e(h: float, es: np.ndarray) -> tuple[float, float]:
        ch = np.sort(cheb_at(h), axis=-1)  # (N, K)
        cover = np.stack([np.searchsorted(row, es, side="right") for row in ch])  # (N, E)
        cost = (((cover / ch.shape[1]) - alpha[:, None]) ** 2).sum(0)
        i = int(np.argmin(cost))
        return float(cost[i]), float(es[i])

    h_best, e_best = h0, e0
    for step_h, step_e, n in ((span_h / 10, span_e / 30, 10), (span_h / 100, span_e / 300, 10)):
        hs = h_best + step_h * np.arange(-n, n + 1)
        es = e_best + step_e * np.arange(-30, 31)
        res = [best_e(h, es) for h in hs]
        i = int(np.argmin([c for c, _ in res]))
        h_best, e_best = float(hs[i]), res[i][1]
    return h_best, e_best, int(len(alpha))
