"""Relighting from a NeRF on unseen views, against Mitsuba, for each depth prior.

    python -m benchmarks.nerf_relight --data DIR --ckpt CKPT --scene TRUE.toml \
        [--res 100 --k 2 --views 4 --diagnose --improve --check]

Given: the NeRF checkpoint (trained on whatever its ``inputs`` say), the dataset's training
cameras (to pick unseen views) and the true scene (the materials and the truth). Evaluation
cameras lie on the training cameras' radius, each at least ``--min-angle`` (5) and at most 15
degrees from the nearest training camera (printed per view): unseen, between training views.
Relit to 3 new lights and, under the first of them, one new sphere colour (4 conditions, none
of them the training light). The truth is `reference.renderer` (Mitsuba) at the same k; the
relight is ``exact`` from ``nerf:CKPT`` with prior ``shapes``, ``centre`` and ``none``, and
``none + capture shading``: prior ``none`` with the field's normals refined by its colour under
the capture's light (`relight.refine`; given besides: the true scene's light, ambient and
materials as they were at capture, which the training images were rendered under).

Columns: composite, diffuse and shadow PSNR pooled over views x conditions (display values:
sRGB-encoded, clipped to [0, 1], skimage, data_range 1; shadow as it is), the worst view's
composite (pooled over its conditions), sphere and plane normal error (mean angle in degrees
against the truth's normal AOV at the sub-samples the truth marks sphere / plane and the source
gives a normal; prior ``shapes`` snaps onto the shapes: '-'), mean absolute depth error over
the truth's foreground sub-samples, and the seconds a user waits per view: NeRF render + shadow
rays + relight for the first light, then shadow rays + relight for each further light with the
geometry cached (load average printed: timings under load).

``--diagnose`` adds, per light, where the NeRF's shadow edges are (`shadow_edges`: its
occluder's outline from the truth's points, and how far its own points move each shadow ray
toward the sphere), per view the plane's normal error by how many training views sample the
ground there (`coverage`), prior ``none`` with the shadow rays started from the depth points
themselves instead of the skin's front (`nerf.visibility.surface_front`: the rejected
alternative), then prior ``none`` with one NeRF input at a time (and two pairs) replaced by
the truth's (depth, normal, labels, visibility: the truth's 0/1 segment test against the
sphere; otherwise the NeRF's transmittance is recomputed from the points and normals given,
from the skin's front of the NeRF's own depth, from the truth's depth points as they are);
``--check`` adds the capture check (`relight.consistency`: the training views relit under the
capture's light against their PNGs, a figure that needs no truth), to set beside the table;
``--improve`` the variants measured to improve it from the NeRF's own data: normals (and
points) from a robust local plane or sphere fit of the depth points (`nerf.fit_normals`),
shadow-ray start offsets. A fit's seconds are in t1 of the first row that computes it; rows
that reuse it (the same window and model) have it cached.

Over captures and training seeds, with the default recipe, `benchmarks.nerf_seeds` runs
this evaluation and writes its page (docs/results/nerf_seeds.md); the figures that chose the
recipe, the shadow-ray start and the normals are in docs/decisions.md.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

from core.cameras import Camera, hemisphere_views, load_cameras
from core.imageio import srgb_encode
from core.metrics import psnr
from core.scene import Scene

LIGHTS = (((0.0, 0.0, 4.5), (9.0, 9.0, 9.0)),
          ((-2.2, 1.6, 2.0), (8.0, 8.0, 8.0)),
          ((2.4, 2.0, 1.6), (8.0, 8.0, 8.0)))
NEW_SPHERE_ALBEDO = (0.15, 0.45, 0.8)
PRIORS = ("shapes", "centre", "none")


def conditions(scene: Scene) -> list[tuple[str, Scene]]:
    """The relighting targets: 3 new lights, then a new sphere colour under the first."""
    out = []
    for i, (pos, inten) in enumerate(LIGHTS):
        if np.allclose(pos, scene.light.position):
            raise ValueError(f"scene: light.position {pos} is one of the evaluation lights")
        out.append((f"L{i + 1}", scene.replace(light_position=pos, light_intensity=inten)))
    out.append(("L1+col", out[0][1].replace(sphere_albedo=NEW_SPHERE_ALBEDO)))
    return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles in degrees between rows of (..., 3) ``a`` and (m, 3) ``b``: (..., m)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip(a @ b.T, -1.0, 1.0)))


def unseen_cameras(train: list[Camera], n: int, res: int, *, min_angle: float = 5.0,
                   max_angle: float = 15.0, seed: int = 123) -> list[tuple[Camera, float]]:
    """``n`` cameras at the training cameras' mean radius (about the origin), each at least
    ``min_angle`` degrees from every training camera and at most ``max_angle`` from the
    nearest (between training views, not beyond them): [(camera, min angle)]."""
    origins = np.stack([c.origin for c in train])
    radius = float(np.linalg.norm(origins, axis=1).mean())
    out = []
    for m in hemisphere_views(64 * n, radius=radius, seed=seed):
        ang = float(angle_deg(m[:3, 3], origins).min())
        if min_angle <= ang <= max_angle:
            out.append((Camera(m, res, res, train[0].camera_angle_x, f"e{len(out)}"), ang))
            if len(out) == n:
                return out
    raise ValueError(f"views: found only {len(out)} cameras {min_angle} degrees from training")


def display(x: np.ndarray, comp: str) -> np.ndarray:
    x = np.asarray(x, np.float64)
    return x if comp == "shadow" else srgb_encode(x)


def pooled_psnr(pairs: list[tuple[np.ndarray, np.ndarray]], comp: str) -> float:
    """PSNR (dB) of all pixels of (truth, test) pairs together (display values,
    data_range 1): 10 log10(1 / pooled MSE), `core.metrics.psnr` (skimage's) of the
    concatenation."""
    a = np.concatenate([display(t, comp).ravel() for t, _ in pairs])
    b = np.concatenate([np.clip(display(x, comp), 0.0, 1.0).ravel() for _, x in pairs])
    return psnr(a, b, data_range=1.0)


def normal_error(normal: np.ndarray, truth_normal: np.ndarray, sel: np.ndarray) -> float:
    """Mean angle (degrees) between (h, w, 3) normals over ``sel`` where ``normal`` != 0."""
    sel = sel & (np.linalg.norm(normal, axis=-1) > 0.5)
    if not sel.any():
        return float("nan")
    c = np.einsum("ni,ni->n", normal[sel], truth_normal[sel])
    c = c / np.linalg.norm(normal[sel], axis=-1) / np.linalg.norm(truth_normal[sel], axis=-1)
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))).mean())


def centre_normals(scene: Scene, o, d, depth, labels) -> np.ndarray:
    """Prior ``centre``'s normals: sphere points (by label) from the known centre, plane +z."""
    p = o + depth[..., None] * d
    n = np.zeros_like(p)
    sph = p - np.asarray(scene.sphere.center)
    n[labels == 1] = (sph / np.linalg.norm(sph, axis=-1, keepdims=True))[labels == 1]
    n[labels == 2] = (0.0, 0.0, 1.0)
    return n


def exact_visibility(scene: Scene, o, d, depth, mask) -> np.ndarray:
    """0/1 transmittance of the segment from each depth point (labelled > 0) to the light
    through the true sphere: the truth's visibility as prior ``none`` takes it, the sphere's
    own surface included (a sphere point facing away from the light is behind it)."""
    x = (o + depth[..., None] * d).reshape(-1, 3)
    miss, between = miss_distance(scene, x, scene.light.position)
    blocked = ((miss < 0) & between).reshape(depth.shape)
    return np.where(blocked & (mask > 0), 0.0, 1.0).astype(np.float32)


def fit_normals(maps: dict, o: np.ndarray, d: np.ndarray, window: int,
                model: str = "plane") -> tuple[np.ndarray, np.ndarray]:
    """`nerf.fit_normals.depth_fit_normals` of the maps' depth points (per label):
    (normals (h, w, 3), depth shift onto the fit (h, w))."""
    from nerf.fit_normals import depth_fit_normals

    depth = maps["depth"]
    valid = (depth > 0) & (maps["labels"] > 0)
    return depth_fit_normals(o + depth[..., None] * d, valid, d, maps["labels"],
                             window=window, model=model, surface=True)


def transmittance(src, o, d, maps: dict, light, offset: float | None = None,
                  front: bool = True) -> np.ndarray:
    """The NeRF's transmittance from the depth points of ``maps`` to ``light``, (h, w); with
    ``front`` (what `relight.geometry.Nerf.visibility` does) each point first moved back to
    the front of the density's skin (`nerf.visibility.surface_front`), without it from the
    point itself (the truth's depth, or the rejected start at the NeRF's depth)."""
    import nerf.visibility as nv

    grid = src.grid()
    depth = maps["depth"]
    hit = depth > 0
    vis = np.ones(depth.shape, np.float32)
    pts = o[hit] + depth[hit][:, None] * d[hit]
    light = np.asarray(light, np.float64)
    if front:
        pts = nv.surface_front(grid, pts, d[hit], normals=maps["normal"][hit], light=light)
    vis[hit] = nv.transmittance(grid, pts, light, normals=maps["normal"][hit],
                                offset=None if offset is None else offset * grid.voxel)
    return vis


class Views:
    """Per evaluation view: the truth (per condition, at k), the truth's geometry at the
    sub-samples, and the NeRF's maps (rendered once, timed)."""

    def __init__(self, scene: Scene, conds, cams, k: int, src):
        from reference.renderer import ReferenceRenderer

        ren = ReferenceRenderer(scene)
        self.k, self.cams, self.conds, self.src = k, cams, conds, src
        self.geo, self.truth, self.maps, self.refined, self.snap = [], [], [], [], []
        self.render_s = {"none": [], "depth": [], "refined": []}
        for cam in cams:
            self.geo.append(ren.render(cam.scaled(k), k=1, components=("depth", "normal", "mask")))
        for _, sc in conds:
            ren.set_scene(sc)
            self.truth.append([ren.render(cam, k=k, components=("composite", "diffuse",
                                                                 "shadow", "mask"))
                               for cam in cams])
        src.model()
        src.maps(cams[0], k, "none")  # warm-up (kernels, normal grid), not timed
        src.maps(cams[0], k, "shapes")
        src.maps(cams[0], k, "none", capture=scene)
        self._warm(scene, cams[0], k)
        for cam in cams:  # the source's maps for prior none, and depth + opacity for the others
            t = time.perf_counter()
            self.maps.append(src.maps(cam, k, "none"))
            self.render_s["none"].append(time.perf_counter() - t)
            t = time.perf_counter()  # prior shapes' depth: the median (what a ray hits)
            self.snap.append(src.maps(cam, k, "shapes"))
            self.render_s["depth"].append(time.perf_counter() - t)
            t = time.perf_counter()  # the capture scene (the one trained on) refines them
            self.refined.append(src.maps(cam, k, "none", capture=scene))
            self.render_s["refined"].append(time.perf_counter() - t)


    def _warm(self, scene: Scene, cam: Camera, k: int) -> None:
        """One untimed relight per prior and a shadow march (numba kernels load or compile)."""
        import relight

        o, d = cam.rays(k, dtype=np.float32)
        m = self.src.maps(cam, k, "none")
        vis = self.src.visibility(cam, k, m, scene.light.position)
        for prior in PRIORS:
            kw = dict(m, visibility=vis) if prior == "none" else {
                "depth": m["depth"], "opacity": m["opacity"]}
            relight.relight(scene, o, d, method="exact", prior=prior, supersample=k, **kw)


def relight_views(v: Views, prior: str, variant=None, refined: bool = False) -> dict:
    """Relight every view x condition; ``variant(i, cam, o, d, maps, geo, scene) -> kwargs``
    replaces prior ``none``'s inputs; ``refined``: prior ``none`` with the normals refined by
    the capture's shading (`relight.refine`). Returns the table row's numbers."""
    import relight

    pairs = {c: [] for c in ("composite", "diffuse", "shadow")}
    per_view = [[] for _ in v.cams]
    t_first, t_next = [], []
    nerr = {1: [], 2: []}
    derr = []
    for i, cam in enumerate(v.cams):
        o, d = cam.rays(v.k, dtype=np.float32)
        maps, geo = (v.refined if refined else v.maps)[i], v.geo[i]
        fg = geo["mask"] > 0
        for j, (_, sc) in enumerate(v.conds):
            t = time.perf_counter()
            if prior == "none":
                if variant is None:
                    kw = dict(maps)
                    kw["visibility"] = v.src.visibility(cam, v.k, maps, sc.light.position)
                else:
                    kw = variant(i, cam, o, d, maps, geo, sc)
            else:
                m = v.snap[i] if prior == "shapes" else maps
                kw = {"depth": m["depth"], "opacity": m["opacity"]}
            out = relight.relight(sc, o, d, method="exact", prior=prior, supersample=v.k,
                                  **{n: kw[n] for n in ("depth", "opacity", "normal",
                                                        "labels", "visibility") if n in kw})
            dt = time.perf_counter() - t
            render = v.render_s["refined" if refined else
                                "none" if prior == "none" else "depth"][i]
            (t_first if j == 0 else t_next).append(dt + (render if j == 0 else 0.0))
            truth = v.truth[j][i]
            for c in pairs:
                pairs[c].append((truth[c], out[c]))
            per_view[i].append((truth["composite"], out["composite"]))
            if j == 0:
                kw0 = kw
        dep = kw0["depth"]
        derr.append(np.abs(dep[fg] - geo["depth"][fg]))
        if prior != "shapes":
            n = (kw0["normal"] if prior == "none" else
                 centre_normals(v.conds[0][1], o, d, dep, maps["labels"]))
            for lab in nerr:
                nerr[lab].append(normal_error(n, geo["normal"], geo["mask"] == lab))
    return {
        "composite": pooled_psnr(pairs["composite"], "composite"),
        "worst": min(pooled_psnr(p, "composite") for p in per_view),
        "diffuse": pooled_psnr(pairs["diffuse"], "diffuse"),
        "shadow": pooled_psnr(pairs["shadow"], "shadow"),
        "n_sphere": float(np.mean(nerr[1])) if nerr[1] else float("nan"),
        "n_plane": float(np.mean(nerr[2])) if nerr[2] else float("nan"),
        "depth": float(np.concatenate(derr).mean()),
        "t_first": float(np.mean(t_first)), "t_next": float(np.mean(t_next)),
    }


HEAD = (f"{'prior / inputs':34} {'comp':>6} {'worst':>6} {'diff':>6} {'shadow':>6} "
        f"{'n_sph':>6} {'n_pl':>6} {'depth':>6} {'t1 s':>6} {'t+ s':>6}")


def row(name: str, r: dict) -> str:
    def f(x):
        return "     -" if not np.isfinite(x) else f"{x:6.2f}"
    return (f"{name:34} {r['composite']:6.2f} {r['worst']:6.2f} {r['diffuse']:6.2f} "
            f"{r['shadow']:6.2f} {f(r['n_sphere'])} {f(r['n_plane'])} {r['depth']:6.3f} "
            f"{r['t_first']:6.2f} {r['t_next']:6.2f}")


def swap(what: str):
    """A prior-``none`` variant: one NeRF input replaced by the truth's."""
    def variant(i, cam, o, d, maps, geo, sc):
        kw = dict(maps)
        parts = ("depth", "normal", "labels", "visibility") if what == "all" else what.split("+")
        if "depth" in parts:
            kw["depth"] = geo["depth"]
        if "normal" in parts:
            kw["normal"] = geo["normal"]
        if "labels" in parts:
            kw["labels"] = np.rint(geo["mask"]).astype(np.uint8)
        if "visibility" in parts:
            kw["visibility"] = exact_visibility(sc, o, d, kw["depth"], kw["labels"])
        else:  # the truth's depth is the surface itself: no front to look for
            kw["visibility"] = transmittance(_SRC[0], o, d, kw, sc.light.position,
                                             front="depth" not in parts)
        return kw
    return variant


def no_front(i, cam, o, d, maps, geo, sc):
    """Prior ``none`` with the shadow rays started from the NeRF's depth points themselves,
    not the skin's front (`nerf.visibility.surface_front`): the rejected alternative."""
    return dict(maps, visibility=transmittance(_SRC[0], o, d, maps, sc.light.position,
                                               front=False))


def miss_distance(scene: Scene, x: np.ndarray, light) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance (n,) by which the segment from each point of (n, 3) ``x`` to ``light``
    misses the sphere's surface (< 0: it passes through the sphere), and whether the sphere
    lies between the point and the light along it (n,) bool."""
    u = np.asarray(light, np.float64) - x
    dist = np.linalg.norm(u, axis=-1)
    u = u / np.maximum(dist, 1e-12)[:, None]
    oc = x - np.asarray(scene.sphere.center)
    b = np.einsum("ni,ni->n", oc, u)
    q = oc - b[:, None] * u
    return np.linalg.norm(q, axis=-1) - scene.sphere.radius, (b < 0) & (-b < dist)


def half_level(miss: np.ndarray, vis: np.ndarray, lo: float = -0.1, hi: float = 0.1,
               bins: int = 20) -> float:
    """The miss distance at which the mean of ``vis`` over bins of ``miss`` crosses 1/2."""
    edges = np.linspace(lo, hi, bins + 1)
    idx = np.digitize(miss, edges)
    prof = np.array([vis[idx == k].mean() if (idx == k).any() else np.nan
                     for k in range(1, bins + 1)])
    cen = 0.5 * (edges[1:] + edges[:-1])
    ok = np.isfinite(prof)
    return float(np.interp(0.5, prof[ok], cen[ok])) if ok.sum() > 1 else float("nan")


def truth_plane(v: Views, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """View ``i``'s plane sub-samples (the truth's plane where the NeRF hit something): their
    mask (h*k, w*k), their true points (n, 3), and the rays' o, d (h*k, w*k, 3)."""
    geo, maps = v.geo[i], v.maps[i]
    o, d = v.cams[i].rays(v.k)
    sel = (np.rint(geo["mask"]) == 2) & (maps["depth"] > 0)
    return sel, (o + geo["depth"][..., None] * d)[sel], o, d


def shadow_edges(v: Views) -> list[str]:
    """Per light, over plane sub-samples whose true shadow segment passes within 0.1 of the
    sphere: the miss distance at which the NeRF's transmittance from the truth's points
    crosses 1/2 (its occluder's calibration: 0 is the true outline), and the median change
    of the miss distance from the truth's points to the NeRF's (its points' share of a
    shadow's size: < 0 moves the rays toward the sphere, which grows its shadows)."""
    import nerf.visibility as nv

    grid = v.src.grid()
    lines = []
    for name, sc in v.conds[:3]:  # the three lights (L1+col is L1's geometry)
        m_truth, shift = [], []
        t_truth = []
        for i in range(len(v.cams)):
            geo, maps = v.geo[i], v.maps[i]
            sel, xt, o, d = truth_plane(v, i)
            xn = (o + maps["depth"][..., None] * d)[sel]
            mt, between = miss_distance(sc, xt, sc.light.position)
            mn, _ = miss_distance(sc, xn, sc.light.position)
            near = between & (np.abs(mt) < 0.1)
            m_truth.append(mt[near])
            shift.append(mn[near] - mt[near])
            t_truth.append(nv.transmittance(grid, xt[near], np.asarray(sc.light.position,
                                            np.float64), normals=geo["normal"][sel][near]))
        mt, dm, tt = (np.concatenate(a) for a in (m_truth, shift, t_truth))
        lines.append(f"# {name}: {mt.size} plane sub-samples near a shadow edge; the NeRF's "
                     f"transmittance from the truth's points is 1/2 at miss "
                     f"{half_level(mt, tt):+.4f}; the NeRF's points move the miss by "
                     f"{np.median(dm):+.4f} (median)")
    return lines


COVERAGE_EDGES = (0, 6, 12, 24)  # bins of how many training views sample a point


def coverage(v: Views, train: list[Camera]) -> list[str]:
    """Per view, the plane's normal error (degrees, the field's normal against the truth's)
    binned by how many training views sample the true point (`nerf.carve.sampling_views`:
    frustum beyond the field's near, nearest grid point): the share of the plane's
    sub-samples in each bin, their mean error and their share of the summed squared error.
    Where few views sample the ground the field's surface there is least constrained."""
    from nerf import carve

    f = v.src.model()  # the field the maps came from, loaded once
    count = carve.sampling_views(f, train)
    lo, vox, top = f.lo.numpy().astype(np.float64), f.voxel, np.array(count.shape) - 1
    lines = []
    for i, cam in enumerate(v.cams):
        geo, maps = v.geo[i], v.maps[i]
        sel, p, _, _ = truth_plane(v, i)
        g = np.clip(np.round((p - lo) / vox).astype(int), 0, top)
        c = count[g[:, 0], g[:, 1], g[:, 2]]
        err = np.degrees(np.arccos(np.clip(
            (maps["normal"][sel].astype(np.float64) * geo["normal"][sel]).sum(-1), -1.0, 1.0)))
        total = float((err ** 2).sum()) or 1.0
        parts = []
        for a, b in zip(COVERAGE_EDGES, (*COVERAGE_EDGES[1:], None), strict=True):
            s = (c >= a) & (c < b) if b is not None else c >= a
            if s.any():
                parts.append(f"{a}-{b - 1 if b else ''} views: {s.mean():.2f} of the plane, "
                             f"{err[s].mean():.1f} deg, {(err[s] ** 2).sum() / total:.2f} of "
                             f"the squared error")
        lines.append(f"# {cam.name}: plane normal error {err.mean():.2f} deg; " +
                     "; ".join(parts))
    return lines


_FITS: dict = {}


def improved(window: int | None = None, offset: float | None = None, model: str = "plane",
             depth: bool = False):
    """A prior-``none`` variant from the NeRF's own maps: normals (and with ``depth`` the
    points, moved along the ray onto the fit) from a robust local fit of the depth points,
    and/or another shadow-ray offset (voxels)."""
    def variant(i, cam, o, d, maps, geo, sc):
        kw = dict(maps)
        if window is not None:
            key = (i, window, model)
            if key not in _FITS:
                _FITS[key] = fit_normals(maps, o.astype(np.float64), d.astype(np.float64),
                                         window, model)
            kw["normal"] = _FITS[key][0]
            if depth:
                kw["depth"] = np.where(maps["depth"] > 0, np.maximum(
                    maps["depth"] + _FITS[key][1], 1e-3), 0.0).astype(np.float32)
        kw["visibility"] = transmittance(_SRC[0], o, d, kw, sc.light.position, offset)
        return kw
    return variant


_SRC: list = []


def main(argv: list[str] | None = None) -> int:
    from core.scene import load_scene
    from relight.geometry import parse_geometry

    ap = argparse.ArgumentParser(prog="python -m benchmarks.nerf_relight",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument("--ckpt", required=True, type=Path)
    ap.add_argument("--scene", required=True, type=Path)
    ap.add_argument("--res", type=int, default=100)
    ap.add_argument("--k", type=int, default=2)
    ap.add_argument("--views", type=int, default=4)
    ap.add_argument("--min-angle", type=float, default=5.0)
    ap.add_argument("--diagnose", action="store_true",
                    help="prior none with one NeRF input at a time from the truth")
    ap.add_argument("--improve", action="store_true",
                    help="prior none with the variants from the NeRF's own maps")
    ap.add_argument("--check", action="store_true",
                    help="also the capture check over the training views (python -m relight "
                         "check: no truth)")
    args = ap.parse_args(argv)
    for name in ("res", "k", "views"):
        if getattr(args, name) < 1:
            print(f"{name}: expected a positive integer", file=sys.stderr)
            return 2
    try:
        scene = load_scene(args.scene)
        train = load_cameras(args.data / "transforms_train.json")
        src = parse_geometry(f"nerf:{args.ckpt}")
        src.check("none")
        conds = conditions(scene)
        cams = unseen_cameras(train, args.views, args.res, min_angle=args.min_angle)
    except (ValueError, FileNotFoundError) as e:
        print(str(e).splitlines()[0], file=sys.stderr)
        return 2
    _SRC[:] = [src]
    import nerf

    ck = nerf.checkpoint.read_checkpoint(args.ckpt)
    print(f"# checkpoint {args.ckpt}: {ck['stats'].get('steps', '?')} steps, trained on "
          f"{ck.get('inputs', '?')}")
    print(f"# {len(cams)} views {args.res}x{args.res}, k = {args.k}, min angle to training "
          f"(deg): " + ", ".join(f"{c.name} {a:.1f}" for c, a in cams))
    print("# conditions: " + "; ".join(f"{n} light {tuple(s.light.position)}"
                                       for n, s in conds) + f"; L1+col sphere albedo "
          f"{NEW_SPHERE_ALBEDO}")
    v = Views(scene, conds, [c for c, _ in cams], args.k, src)
    print(f"# load average {os.getloadavg()[0]:.2f}; NeRF maps {np.mean(v.render_s['none']):.2f}"
          f" s a view for prior none (depth, opacity, normal, labels), "
          f"{np.mean(v.render_s['depth']):.2f} s for depth + opacity (timings under that load)")
    print(HEAD)
    for prior in PRIORS:
        print(row(prior, relight_views(v, prior)), flush=True)
    print(row("none + capture shading", relight_views(v, "none", refined=True)), flush=True)
    if args.check:
        from nerf.data import load_split
        from relight.consistency import capture_check

        split = load_split(args.data, "train")
        t = time.perf_counter()
        r = capture_check(src, scene, split.cameras, split.display, split.alpha, k=args.k)
        print(f"# capture check (no truth: the {len(r.views)} training views relit under the "
              f"capture's light against their PNGs): {r.psnr:.2f} dB, "
              f"{time.perf_counter() - t:.1f} s", flush=True)
    if args.diagnose:
        print("# shadow edges: the occluder against the NeRF's points (miss distances from "
              "the true sphere's surface, world units)")
        for line in shadow_edges(v):
            print(line, flush=True)
        print(row("none, shadow rays from the depth", relight_views(v, "none", no_front)),
              flush=True)
        print("# coverage: the plane's normal error by the training views that sample the "
              "true point")
        for line in coverage(v, train):
            print(line, flush=True)
        print("# prior none, one input from the truth (the rest the NeRF's)")
        for what in ("depth", "normal", "labels", "visibility", "depth+visibility",
                     "normal+visibility", "all"):
            print(row(f"none, truth {what}", relight_views(v, "none", swap(what))), flush=True)
    if args.improve:
        print("# prior none from the NeRF's own maps: normals (+ points) from a robust local "
              "plane / sphere fit of the depth points (window px at the sub-samples), "
              "shadow-ray offset (voxels; default 1.5)")
        for name, var in (("plane fit normals w9", improved(9)),
                          ("plane fit normals w15", improved(15)),
                          ("sphere fit normals w15", improved(15, model="sphere")),
                          ("sphere fit normals+depth w15", improved(15, model="sphere",
                                                                   depth=True)),
                          ("sphere fit normals w21", improved(21, model="sphere")),
                          ("sphere fit normals+depth w21", improved(21, model="sphere",
                                                                   depth=True)),
                          ("offset 0.75", improved(None, 0.75)),
                          ("offset 3.0", improved(None, 3.0))):
            print(row(f"none, {name}", relight_views(v, "none", var)), flush=True)
    print(f"# load average {os.getloadavg()[0]:.2f} at the end")
    return 0


if __name__ == "__main__":
    sys.exit(main())
