"""An independent numpy closed form of the shading model of ``docs/DESIGN.md``.

The independent check of the truth: written from the formulas of the contract, sharing no
code with the rest of `reference` or with `relight` (only the camera rays of `core.cameras`,
which are the contract's convention), and importing neither Mitsuba nor torch. The tests and
``benchmarks/reference.py`` measure Mitsuba's renders and `relight` against it. Everything in
float64; any number of spheres and the plane (no meshes).

For a hit point x with normal n, albedo rho, view direction v (towards the camera):
l = (p_L - x)/|p_L - x|, d = |p_L - x|, V = 1 if x -> p_L is unblocked (only a sphere can
block it: the light and the spheres are above the plane; a sphere never blocks its own lit
side, so a sphere point is tested against the other spheres), E = I max(0, n.l) / d^2 V,
r = 2 (n.l) n - l, and

    ambient = rho A,  diffuse = rho / pi E,  specular = k_s (N + 2)/(2 pi) max(0, r.v)^N E
    (spheres only), composite = their sum, shadow = [hit and V = 1 and n.l > 0].

Any number of spheres (`core.scene.Scene.spheres`), each with its own material; the mask
holds the object ids of `core.scene.Scene.objects` (1 first sphere, 2 plane, 3, ... others).
Meshes are not in this closed form (`trace` refuses a scene with one).

`render` box-averages k x k sub-samples (the pixel centres of the k-times-larger image) and
takes depth, normal and mask from the pixel-centre rays.
"""

from __future__ import annotations

import numpy as np

from core.cameras import Camera, box_downsample


def intersect_sphere(o: np.ndarray, d: np.ndarray, center, radius: float,
                     t_min: float = 0.0) -> np.ndarray:
    """Nearest t > t_min of o + t d on the sphere; inf on a miss. o, d: (..., 3) -> (...)."""
    oc = o - np.asarray(center, dtype=np.float64)
    b = np.sum(oc * d, axis=-1)
    c = np.sum(oc * oc, axis=-1) - radius * radius
    a = np.sum(d * d, axis=-1)
    disc = b * b - a * c
    sq = np.sqrt(np.maximum(disc, 0.0))
    t0, t1 = (-b - sq) / a, (-b + sq) / a
    t = np.where(t0 > t_min, t0, np.where(t1 > t_min, t1, np.inf))
    return np.where(disc >= 0.0, t, np.inf)


def intersect_plane(o: np.ndarray, d: np.ndarray, height: float, extent: float) -> np.ndarray:
    """t > 0 of o + t d on the square |x|, |y| <= extent at z = height; inf on a miss."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - o[..., 2]) / d[..., 2]
    p = o + t[..., None] * d
    ok = (t > 0.0) & (np.abs(p[..., 0]) <= extent) & (np.abs(p[..., 1]) <= extent)
    return np.where(ok, t, np.inf)


def _spheres(scene) -> list[tuple[int, object]]:
    """(object id, sphere) of every sphere; refuses meshes."""
    if getattr(scene, "meshes", ()):
        raise ValueError("closed_form: spheres and the plane only, the scene has meshes")
    return [(o.id, o.shape) for o in scene.objects() if o.kind == "sphere"]


def trace(scene, o: np.ndarray, d: np.ndarray) -> dict[str, np.ndarray]:
    """First hit: ``t`` (inf on a miss), ``mask`` (object id, 0 none), ``x``, ``n``."""
    pl = scene.plane
    t = intersect_plane(o, d, pl.height, pl.extent)
    mask = np.where(np.isfinite(t), 2, 0)
    n = np.zeros(o.shape[:-1] + (3,))
    for oid, sp in _spheres(scene):
        ts = intersect_sphere(o, d, sp.center, sp.radius)
        nearer = ts <= t
        t = np.where(nearer, ts, t)
        mask = np.where(nearer & np.isfinite(ts), oid, mask)
    hit = mask > 0
    x = o + np.where(hit, t, 0.0)[..., None] * d
    for oid, sp in _spheres(scene):
        n = np.where((mask == oid)[..., None], (x - np.asarray(sp.center)) / sp.radius, n)
    n = np.where((mask == 2)[..., None], np.array([0.0, 0.0, 1.0]), n)
    return {"t": t, "mask": mask, "x": x, "n": n}


def shade_rays(scene, o: np.ndarray, d: np.ndarray,
               occluders: tuple[int, ...] | None = None) -> dict[str, np.ndarray]:
    """Every component per ray: RGB (..., 3) and ``shadow`` (...); geometry too.
    ``occluders``: the sphere ids whose shadows count (default all; tests drop some to show
    what a missing shadow costs)."""
    pl, li = scene.plane, scene.light
    g = trace(scene, o, d)
    mask, x, n = g["mask"], g["x"], g["n"]
    hit = mask > 0
    rho = np.where(hit[..., None], np.asarray(pl.albedo), 0.0)
    lobe_k = np.zeros(mask.shape)
    lobe_n = np.ones(mask.shape)
    for oid, sp in _spheres(scene):
        on = mask == oid
        rho = np.where(on[..., None], np.asarray(sp.albedo), rho)
        lobe_k = np.where(on, sp.specular * (sp.shininess + 2.0) / (2.0 * np.pi), lobe_k)
        lobe_n = np.where(on, sp.shininess, lobe_n)

    to_light = np.asarray(li.position) - x
    dist = np.linalg.norm(to_light, axis=-1)
    l = to_light / dist[..., None]
    n_dot_l = np.sum(n * l, axis=-1)
    # Shadow ray x -> p_L against every sphere but the one the point lies on.
    blocked = np.zeros(mask.shape, dtype=bool)
    for oid, sp in _spheres(scene):
        if occluders is not None and oid not in occluders:
            continue
        t_block = intersect_sphere(x, l, sp.center, sp.radius, t_min=1e-6)
        blocked |= hit & (mask != oid) & (t_block < dist)
    V = (~blocked).astype(np.float64)
    E = np.asarray(li.intensity) * (np.maximum(n_dot_l, 0.0) * V / dist**2)[..., None]
    E = np.where(hit[..., None], E, 0.0)

    v = -d / np.linalg.norm(d, axis=-1, keepdims=True)
    r = 2.0 * n_dot_l[..., None] * n - l
    r_dot_v = np.maximum(np.sum(r * v, axis=-1), 0.0)
    lobe = lobe_k * r_dot_v**lobe_n

    ambient = rho * np.asarray(scene.ambient.radiance)
    diffuse = rho / np.pi * E
    specular = lobe[..., None] * E
    shadow = (hit & (V > 0) & (n_dot_l > 0)).astype(np.float64)
    return {"ambient": ambient, "diffuse": diffuse, "specular": specular,
            "composite": ambient + diffuse + specular, "shadow": shadow,
            "depth": np.where(hit, g["t"], 0.0), "normal": n, "mask": mask}


def render(scene, camera: Camera, k: int = 3,
           occluders: tuple[int, ...] | None = None) -> dict[str, np.ndarray]:
    """Closed-form image of ``camera``: shading box-averaged over k x k, geometry at the
    pixel centre. Same names and shapes as `reference.renderer.ReferenceRenderer.render`."""
    o, d = camera.rays(k)
    sub = shade_rays(scene, o, d, occluders)
    out = {c: box_downsample(sub[c], k)
           for c in ("ambient", "diffuse", "specular", "composite", "shadow")}
    o1, d1 = camera.rays(1)
    centre = shade_rays(scene, o1, d1)
    out.update({c: centre[c] for c in ("depth", "normal", "mask")})
    return out


def interior(scene, camera: Camera) -> np.ndarray:
    """(h, w) True where the pixel-centre ray is not on a silhouette: the four rays a quarter
    pixel away (the k = 2 sub-samples) hit the same shape as the centre."""
    o1, d1 = camera.rays(1)
    centre = trace(scene, o1, d1)["mask"]
    o2, d2 = camera.rays(2)
    m2 = trace(scene, o2, d2)["mask"].reshape(camera.h, 2, camera.w, 2)
    return np.all(m2 == centre[:, None, :, None], axis=(1, 3))
