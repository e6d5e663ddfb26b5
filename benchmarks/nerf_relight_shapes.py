"""Relighting a mesh scene from the NeRF alone (``exact``, prior ``none``) against Mitsuba.

    python -m benchmarks.nerf_relight_shapes --ckpt CKPT --data DATA --scene TRUE.toml
        [--views 3] [--res 64] [--k 2] [--light X Y Z] [--albedo R G B]

Given to the relighting: the checkpoint only (its depth, opacity, normals, labels and, for the
shadow rays, its density through `nerf.visibility`); the scene file supplies the light, the
ambient and the materials by object id, never a shape. Held-out views: a seeded hemisphere
stream, kept when >= 5 deg from every training camera of ``DATA/transforms_train.json``.
The scene is relit to ``--light`` with the mesh recoloured to ``--albedo`` and compared with
Mitsuba (`reference.renderer`) at the same k. Prints the composite PSNR per view (display
values), per object region of the reference's mask (pixel-centre ids; ``labels wrong`` = the
pixels whose learned label differs), the plane seen through the mesh's hole (plane points
within the mesh's smallest vertex distance from its axis; for a torus, its hole), the plane in
the reference's shadow (contact shadows)
and analytic ``exact`` on the same views as a control, with the load average. ``+ capture
shading``: the composite with the NeRF's normals refined by its colour under the capture light
(`relight.refine`; given besides: the scene file as it was at capture, its light, ambient and
materials).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

from core.cameras import Camera, hemisphere_views, load_cameras
from core.imageio import srgb_encode
from core.scene import Light, load_scene


def psnr_on(ref: np.ndarray, ours: np.ndarray, where: np.ndarray) -> float:
    """PSNR of display values over the pixels ``where`` (h, w); nan when empty."""
    if not where.any():
        return float("nan")
    a, b = srgb_encode(ref)[where], srgb_encode(ours)[where]
    mse = float(np.mean((a.astype(np.float64) - b) ** 2))
    return float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)


def hole(scene, cam: Camera, k: int, ref: dict) -> np.ndarray:
    """(h, w) plane pixels of ``ref`` whose point lies inside the first mesh's hole: closer
    to its vertical axis (through ``translate``) than any of its vertices."""
    m = scene.meshes[0]
    v = np.asarray(m.vertices, np.float64)
    c = np.asarray(m.translate, np.float64)[:2]
    inner = float(np.linalg.norm(v[:, :2] - c, axis=1).min())
    o, d = cam.rays(1)
    p = o + ref["depth"][..., None] * d / np.linalg.norm(d, axis=-1, keepdims=True)
    return (ref["mask"] == 2) & (np.linalg.norm(p[..., :2] - c, axis=-1) < inner)


def held_out(data: str, n: int, res: int) -> list[Camera]:
    train = [c.c2w for c in load_cameras(f"{data}/transforms_train.json")]
    t = np.stack([np.asarray(m)[:3, 3] / np.linalg.norm(np.asarray(m)[:3, 3]) for m in train])
    out = []
    for m in hemisphere_views(20 * n, seed=1234):
        u = np.asarray(m)[:3, 3] / np.linalg.norm(np.asarray(m)[:3, 3])
        if np.degrees(np.arccos(np.clip(t @ u, -1, 1).max())) >= 5.0:
            out.append(Camera(m, res, res, name=f"v{len(out)}"))
        if len(out) == n:
            break
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--scene", required=True)
    p.add_argument("--views", type=int, default=3)
    p.add_argument("--res", type=int, default=64)
    p.add_argument("--k", type=int, default=2)
    p.add_argument("--light", type=float, nargs=3, default=[-1.5, -2.0, 3.0])
    p.add_argument("--albedo", type=float, nargs=3, default=[0.2, 0.6, 0.3])
    a = p.parse_args()
    import relight
    from reference.renderer import ReferenceRenderer
    from relight.geometry import parse_geometry

    t0 = time.perf_counter()
    capture = scene = load_scene(a.scene)
    scene = dataclasses.replace(
        scene, light=Light(position=tuple(a.light), intensity=scene.light.intensity),
        meshes=tuple(dataclasses.replace(m, albedo=tuple(a.albedo)) for m in scene.meshes))
    names = {ob.id: ob.name for ob in scene.objects()}
    names[0] = "background"
    src = parse_geometry(f"nerf:{a.ckpt}")
    ref_r = ReferenceRenderer(scene)
    cams = held_out(a.data, a.views, a.res)
    print(f"load average {os.getloadavg()[0]:.2f}; {len(cams)} views {a.res}x{a.res}, "
          f"k = {a.k}, light {a.light}, mesh albedo {a.albedo}")
    cols = ["composite", "+ capture shading", "analytic exact", *names.values(), "labels wrong",
            "hole", "plane shadow"]
    print("| view | " + " | ".join(cols) + " | label agree |")
    print("|---|" + "---|" * (len(cols) + 1))
    for cam in cams:
        ref = ref_r.render(cam, k=a.k)
        o, d = cam.rays(a.k, dtype=np.float32)
        maps = src.maps(cam, a.k, "none")
        maps["visibility"] = src.visibility(cam, a.k, maps, scene.light.position)
        ours = relight.relight(scene, o, d, method="exact", prior="none", supersample=a.k,
                               **maps)
        refined = src.maps(cam, a.k, "none", capture=capture)
        refined["visibility"] = src.visibility(cam, a.k, refined, scene.light.position)
        shaded = relight.relight(scene, o, d, method="exact", prior="none", supersample=a.k,
                                 **refined)
        exact = relight.relight(scene, o, d, method="exact", supersample=a.k)
        m = ref["mask"]
        everything = np.ones(m.shape, bool)
        row = [psnr_on(ref["composite"], ours["composite"], everything),
               psnr_on(ref["composite"], shaded["composite"], everything),
               psnr_on(ref["composite"], exact["composite"], everything)]
        row += [psnr_on(ref["composite"], ours["composite"], m == i) for i in names]
        row.append(psnr_on(ref["composite"], ours["composite"], ours["mask"] != m))
        row.append(psnr_on(ref["composite"], ours["composite"], hole(scene, cam, a.k, ref)))
        row.append(psnr_on(ref["composite"], ours["composite"], (m == 2) & (ref["shadow"] < 0.5)))
        agree = float(np.mean(ours["mask"] == m))
        print(f"| {cam.name} | " + " | ".join(f"{v:.1f}" for v in row) + f" | {agree:.3f} |",
              flush=True)
    print(f"{time.perf_counter() - t0:.0f} s; load average after {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
