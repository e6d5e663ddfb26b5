"""The scene's objects as the matrix sees them: which one a colour recolours, and their regions.

    >>> resolve(scene, "mesh[0]")           # SceneObject(id=4, kind='mesh', ...) (or by id: 4)
    >>> recolour(scene, 4, (0.9, 0.2, 0.1))  # a copy with that object's albedo changed
    >>> object_regions(scene)               # ["object_1", "object_2", "object_3", ...]

A ``[[colours]]`` entry recolours one object (``object``: an id or a field name of
`core.scene.Scene.objects`; default the first sphere, id 1), and only that one: the others
keep the scene file's albedo. On a scene with more than the first sphere and the plane the
matrix also measures one region per object, ``object_<id>`` (the truth's mask equal to that
id; ``sphere`` and ``plane`` stay as they were, so ``object_1`` and ``object_2`` repeat them),
for every object of the scene whether a view sees it or not (an unseen one gives NaN), and
the regions where a NeRF-only relight is expected to fail, ``contact`` and ``hole`` where the
scene has them (`validation.failure_regions`).
"""

from __future__ import annotations

import numpy as np

from core.cameras import Camera
from core.scene import Scene
from validation.failure_regions import CONTACT_DIST, failure_masks, footprint
from validation.metrics import object_masks, region_masks

Albedo = tuple[float, float, float]


def materials(scene: Scene) -> tuple[Albedo, ...]:
    """Every object's albedo in id order (what a colour changes)."""
    return tuple(tuple(o.shape.albedo) for o in scene.objects())


def has_objects(scene: Scene) -> bool:
    """More than the first sphere and the plane: the matrix measures ``object_<id>``."""
    return len(scene.objects()) > 2


def object_regions(scene: Scene) -> list[str]:
    """The per-object region names of ``scene`` (empty for one sphere on the plane)."""
    return [f"object_{o.id}" for o in scene.objects()] if has_objects(scene) else []


def regions(scene: Scene, mask: np.ndarray, camera: Camera | None = None,
            depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """{region: (h, w) bool} for the truth ``mask`` (h, w) of ``scene``: all, sphere, plane
    and, on a scene with more objects, ``object_<id>`` for every object of the scene and,
    given the ``camera`` and the truth's ``depth`` (h, w), the scene's failure regions
    (``contact``, ``hole``: `validation.failure_regions`)."""
    out = region_masks(mask)
    if has_objects(scene):
        out.update(object_masks(mask, [o.id for o in scene.objects()]))
        if camera is not None and depth is not None:
            out.update(failure_masks(footprint(scene), camera, depth, mask))
    return out


FAILURE_KINDS = {"contact": f"plane within {CONTACT_DIST:g} of an object",
                 "hole": "plane seen through an object"}


def describe(scene: Scene) -> list[dict]:
    """[{"id", "kind", "name", "region"}] for the report (region: the row's region name),
    then, on a scene of more objects, its failure regions (`validation.failure_regions`;
    id "")."""
    per = has_objects(scene)
    out = [{"id": o.id, "kind": o.kind, "name": o.name,
            "region": f"object_{o.id}" if per else ("sphere" if o.id == 1 else "plane")}
           for o in scene.objects()]
    if per:
        out += [{"id": "", "kind": FAILURE_KINDS[n], "name": n, "region": n}
                for n in footprint(scene).names]
    return out
