"""What of a configuration a scene supports: variants kept, variants left out (with why).

`variants` are the (method, geometry, prior) triples a configuration asks for; one sphere on
the plane takes every one of them. Other scenes (more spheres, meshes) take what `relight`
defines for them (DESIGN.md "Methods"): ``exact`` with analytic geometry, and ``exact`` with
prior ``none`` from a NeRF. The rest is left out of the matrix with the reason the report
states:

- ``approx`` and ``stylized``: their view cone, terminator plane and shadow ellipse are the
  one sphere's;
- priors ``shapes`` and ``centre``: they snap depth onto, or take normals and shadows from,
  the scene file's single sphere.

The stability sweeps move the light about the sphere, change its exponent and snap noisy
depth onto it: a run refuses them on other scenes (`check`) instead of measuring nonsense.
The rule is written here from the contract, not by calling `relight` (reading a config
imports no renderer); ``tests/test_shapes_preset.py`` checks that it agrees with
`relight`'s own refusals.
"""

from __future__ import annotations

from core.conditions import resolve
from core.scene import Scene
from validation.config import NERF_SOURCES, MatrixConfig

Variant = tuple[str, str, str]  # method, geometry, prior

WHY_METHOD = ("defined for one sphere on the plane only (its view cone, terminator plane "
              "and shadow ellipse are the sphere's)")
WHY_PRIOR = ("takes the scene file's single sphere (it snaps depth onto the known shapes or "
             "takes normals and shadows from the sphere's centre)")


def variants(cfg: MatrixConfig) -> list[Variant]:
    """(method, geometry, prior) triples of one matrix cell, in report order. A prior other
    than ``shapes`` applies to depth-based geometry and the exact method; ``none`` needs a
    field to march (a NeRF)."""
    out = []
    for m in cfg.methods:
        for g in cfg.geometries:
            for p in cfg.priors:
                if p != "shapes" and (g == "analytic" or m != "exact"):
                    continue
                if p == "none" and g not in NERF_SOURCES:
                    continue
                out.append((m, g, p))
    if not out:
        raise ValueError("matrix.priors: no method x geometry takes these priors")
    return out


def why_not(scene: Scene, method: str, geometry: str, prior: str) -> str | None:
    """None if ``scene`` takes this variant, else the reason it is left out (one phrase)."""
    if scene.is_single_sphere:
        return None
    n = len(scene.objects())
    if method != "exact":
        return f"method {method}: {WHY_METHOD}; this scene has {n} objects"
    if geometry != "analytic" and prior != "none":
        return f"prior {prior}: {WHY_PRIOR}; this scene has {n} objects"
    if geometry != "analytic" and geometry not in NERF_SOURCES:  # prior none: a field only
        return f"geometry {geometry}: prior none needs a field to march (a NeRF)"
    return None


def scene_variants(cfg: MatrixConfig, scene: Scene) -> tuple[list[Variant], list[dict]]:
    """(the variants ``scene`` takes, in report order; [{"method", "geometry", "prior",
    "reason"}] for those left out). ValueError naming ``matrix.methods`` if none is left."""
    kept, skipped = [], []
    for m, g, p in variants(cfg):
        why = why_not(scene, m, g, p)
        if why is None:
            kept.append((m, g, p))
        else:
            skipped.append({"method": m, "geometry": g, "prior": p, "reason": why})
    if not kept:
        raise ValueError(f"matrix.methods: scene {cfg.scene} takes none of these variants "
                         f"({skipped[0]['reason']})")
    return kept, skipped


def check(cfg: MatrixConfig, scene: Scene) -> None:
    """Refuse (ValueError naming the field) what ``scene`` cannot run: no variant left, a
    colour's ``object`` the scene lacks, sweeps on a scene that is not one sphere."""
    scene_variants(cfg, scene)
    for i, c in enumerate(cfg.colours):
        resolve(scene, c.object, f"colours[{i}].object")
    if cfg.sweeps.enabled and not scene.is_single_sphere:
        raise ValueError(f"sweeps.enabled: the stability sweeps move the light about one "
                         f"sphere and snap depth onto it; scene {cfg.scene} has "
                         f"{len(scene.objects())} objects; set enabled = false")
