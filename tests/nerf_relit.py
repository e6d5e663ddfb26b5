"""The relit composite (or shadow) of a trained NeRF against Mitsuba, shared by the NeRF-path
floors (tests/test_nerf_relight_floor.py, tests/test_nerf_relight_mesh.py,
tests/test_nerf_shadow_front.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.nerf_relight import pooled_psnr, transmittance

K = 2  # supersampling of the floors' renders
MESH_SCENE = Path(__file__).resolve().parent / "mesh_scene.toml"  # a torus and a sphere
MESH_LIGHT = (1.8, -1.6, 2.8)  # the other side of the scene from the training light
MESH_ALBEDO = (0.15, 0.55, 0.8)  # the torus recoloured (object 3, mesh[0])
MESH_RES = 48  # the relit views' side


def mesh_relit(trained_nerf, *, views: int, res: int, steps: int,
               components: tuple[str, ...] = ("composite",), k: int = K):
    """(scene, cameras, truths, source, maps) for `relit_psnr`: a NeRF of ``MESH_SCENE``
    (`trained_nerf`: ``views`` Mitsuba views of ``res`` px, the default recipe for ``steps``
    steps, RGBA and labels only), two views 5-15 degrees from every training camera at
    ``MESH_RES``, the truth under ``MESH_LIGHT`` with the torus recoloured ``MESH_ALBEDO``
    ({component: image} of ``components``), and the NeRF's prior-``none`` maps."""
    from dataclasses import replace

    from benchmarks.nerf_relight import unseen_cameras
    from core.cameras import load_cameras
    from core.scene import load_scene
    from nerf.config import PRIORS
    from reference.renderer import ReferenceRenderer
    from relight.geometry import parse_geometry

    scene = load_scene(MESH_SCENE)
    root, stats = trained_nerf(scene, views=views, res=res, k=2, seed=0, steps=steps,
                               config=PRIORS)
    print(f"trained {stats['steps']} steps in {stats['seconds']:.1f} s")
    assert stats["inputs"] == {"rgba": True, "depth": False, "labels": True}
    train = load_cameras(root / "data" / "transforms_train.json")
    cams = [c for c, _ in unseen_cameras(train, 2, MESH_RES)]
    lit = scene.replace(light_position=MESH_LIGHT)
    lit = replace(lit, meshes=(replace(lit.meshes[0], albedo=MESH_ALBEDO),))
    ren = ReferenceRenderer(lit)
    truths = [ren.render(c, k=k, components=components) for c in cams]
    src = parse_geometry(f"nerf:{root / 'm.pt'}")
    maps = [src.maps(c, k, "none") for c in cams]
    return lit, cams, truths, src, maps


def turn(n: np.ndarray, deg: float) -> np.ndarray:
    """(..., 3) unit normals each turned by ``deg`` degrees (about an axis normal to it)."""
    a = np.cross(n, np.array([0.3, -0.5, 0.81]))
    a /= np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
    t = np.radians(deg)
    out = n * np.cos(t) + np.cross(a, n) * np.sin(t)
    return np.where(np.linalg.norm(n, axis=-1, keepdims=True) > 0.5, out, n).astype(np.float32)


def relit_psnr(relit, perturb: str | None = None, k: int = K, capture=None,
               component: str = "composite", depth_scale: float = 1.05) -> float:
    """Pooled ``component`` PSNR of ``relit`` (scene, cameras, truths: {component: image}
    or the composite alone, source, maps) relit with ``exact`` + prior ``none`` at
    supersampling ``k``, the maps perturbed as ``perturb`` says (None, "depth": x
    ``depth_scale``,
    "normal": turned 10 degrees, "no front": the shadow rays from the depth points, not the
    skin's front), the transmittance recomputed; with ``capture`` (a scene) the normals refined
    by the capture's shading (`relight.refine`)."""
    import relight

    scene, cams, truths, src, maps = relit
    if capture is not None:
        maps = [src.maps(c, k, "none", capture=capture) for c in cams]
    pairs = []
    for cam, truth, m in zip(cams, truths, maps, strict=True):
        m = dict(m)
        if perturb == "depth":
            m["depth"] = (m["depth"] * depth_scale).astype(np.float32)
        elif perturb == "normal":
            m["normal"] = turn(m["normal"], 10.0)
        if perturb == "no front":  # the benchmark's transmittance from the depth points
            m["visibility"] = transmittance(src, *cam.rays(k), m, scene.light.position,
                                            front=False)
        else:
            m["visibility"] = src.visibility(cam, k, m, scene.light.position)
        o, d = cam.rays(k, dtype=np.float32)
        out = relight.relight(scene, o, d, method="exact", prior="none", supersample=k, **m)
        pairs.append((truth[component] if isinstance(truth, dict) else truth, out[component]))
    return pooled_psnr(pairs, component)
