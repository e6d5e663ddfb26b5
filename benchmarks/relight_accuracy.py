"""Accuracy of each relighting method against Mitsuba, per component and region.

    python -m benchmarks.relight_accuracy [--res 200] [--views 3] [--k 3]

For the report's two lights, (0, 0, 5) and (0, 2.5, 1.5), and a distant light far along
(1, 1, 2) (intensity scaled by distance^2 so the scene is as bright as with a light 3 units
away), renders the reference (`reference.renderer`, k x k supersampled) and relights the same
views with every method from analytic geometry and from the reference's own depth at
sub-sample resolution (oracle; for ``exact`` with each depth prior: ``oracle`` = prior
``shapes``, ``oracle+centre``, and ``oracle+none*``, fed the reference's normal and mask AOVs
as normal and labels, and, having no field to march, the 0/1 visibility of the segment to the
light against the sphere). Prints mean PSNR over the views, on display values (sRGB,
clipped to [0, 1], data_range 1; shadow as it is), for the regions all / sphere / plane of the
reference's mask, and each method's domain warnings.
"""

from __future__ import annotations

import argparse

import numpy as np

from core.cameras import Camera, hemisphere_views
from core.imageio import srgb_encode
from core.scene import Scene

DIST = 100.0
DISTANT = tuple(float(x) for x in DIST * np.array([1.0, 1.0, 2.0]) / np.sqrt(6.0))
LIGHTS = {
    "(0,0,5)": ((0.0, 0.0, 5.0), (8.0, 8.0, 8.0)),
    "(0,2.5,1.5)": ((0.0, 2.5, 1.5), (8.0, 8.0, 8.0)),
    "distant(1,1,2)": (DISTANT, (8.0 * DIST ** 2 / 9.0,) * 3),
}
COMPONENTS = ("composite", "ambient", "diffuse", "specular", "shadow")
REGIONS = {"all": None, "sphere": 1, "plane": 2}


def psnr(ref: np.ndarray, test: np.ndarray, comp: str, sel: np.ndarray | None) -> float:
    from skimage.metrics import peak_signal_noise_ratio

    f = (lambda x: np.asarray(x, np.float64)) if comp == "shadow" else srgb_encode
    a, b = f(ref), f(np.asarray(test))
    if sel is not None:
        a, b = a[sel], b[sel]
    if a.size == 0:
        return float("nan")
    if np.array_equal(a, b):
        return float("inf")
    return float(peak_signal_noise_ratio(a, b, data_range=1.0))


def main() -> None:
    import relight
    from reference.renderer import ReferenceRenderer

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--res", type=int, default=200)
    ap.add_argument("--views", type=int, default=3)
    ap.add_argument("--k", type=int, default=3)
    args = ap.parse_args()
    k = args.k
    cams = [Camera(m, args.res, args.res, name=f"v{i}")
            for i, m in enumerate(hemisphere_views(args.views, seed=11))]
    base = Scene()
    ren = ReferenceRenderer(base)
    print(f"# {args.views} views, {args.res}x{args.res}, k = {k}; mean PSNR (dB) over views")
    print(f"{'light':15} {'method':8} {'geometry':13} {'component':9} "
          f"{'all':>7} {'sphere':>7} {'plane':>7}")
    for lname, (pos, inten) in LIGHTS.items():
        scene = base.replace(light_position=pos, light_intensity=inten)
        ren.set_scene(scene)
        truths, geos = [], []
        for cam in cams:
            truths.append(ren.render(cam, k=k))
            geos.append(ren.render(cam.scaled(k), k=1, components=("depth", "normal", "mask")))
        for method in ("exact", "approx", "stylized"):
            geometries = ["analytic", "oracle"]
            if method == "exact":
                geometries += ["oracle+centre", "oracle+none*"]
            for geo in geometries:
                acc = {(c, r): [] for c in COMPONENTS for r in REGIONS}
                for cam, truth, g in zip(cams, truths, geos, strict=True):
                    o, d = cam.rays(k, dtype=np.float32)
                    kw = _inputs(scene, geo, g, o, d)
                    out = relight.relight(scene, o, d, method=method, supersample=k, **kw)
                    for c in COMPONENTS:
                        for r, val in REGIONS.items():
                            sel = None if val is None else truth["mask"] == val
                            acc[c, r].append(psnr(truth[c], out[c], c, sel))
                for c in COMPONENTS:
                    vals = [np.mean(acc[c, r]) for r in REGIONS]
                    print(f"{lname:15} {method:8} {geo:13} {c:9} " +
                          " ".join(f"{v:7.1f}" for v in vals))
        for method in ("approx", "stylized"):
            for w in relight.methods.get(method).domain_warnings(scene):
                print(f"# {lname}: {w}")


def _inputs(scene: Scene, geo: str, g: dict, o: np.ndarray, d: np.ndarray) -> dict:
    """`relight.relight` keywords for geometry ``geo`` from the reference AOVs ``g``."""
    if geo == "analytic":
        return {}
    kw = {"depth": g["depth"]}
    if geo == "oracle+centre":
        kw["prior"] = "centre"
    elif geo == "oracle+none*":
        x = o + g["depth"][..., None] * d
        to_light = np.asarray(scene.light.position, np.float32) - x
        dist = np.linalg.norm(to_light, axis=-1)
        u = to_light / np.maximum(dist, 1e-12)[..., None]
        oc = x - np.asarray(scene.sphere.center, np.float32)
        b = np.einsum("...i,...i", oc, u)
        q = oc - b[..., None] * u
        blocked = (b < 0) & (-b < dist) & (np.einsum("...i,...i", q, q) < scene.sphere.radius ** 2)
        blocked &= g["mask"] == 2  # a sphere point's own shadow is n.l <= 0
        kw.update(prior="none", normal=g["normal"], labels=np.rint(g["mask"]),
                  visibility=np.where(blocked, 0.0, 1.0).astype(np.float32))
    return kw


if __name__ == "__main__":
    main()
