"""`ReferenceRenderer`: Mitsuba 3 ground truth for every component, kernels compiled once.

    >>> r = ReferenceRenderer(scene)
    >>> out = r.render(camera, k=3)          # dict of float32 arrays
    >>> r.set_scene(scene.replace(light_position=(1.0, 2.0, 3.0)))   # no rebuild, no compile
    >>> out2 = r.render(camera, k=3)

Components (``out[name]``): ``ambient``, ``diffuse``, ``specular``, ``composite`` (h, w, 3);
``shadow`` (h, w), the fraction of the k x k sub-samples that hit and are lit; geometry of the
pixel-centre ray: ``depth`` (h, w) Euclidean distance (0 where nothing is hit), ``normal``
(h, w, 3), ``mask`` (h, w): 0 none, 1 the first sphere, 2 the plane, 3, 4, ... the other
spheres and then the meshes (`core.scene.Scene.objects`).

How: one pass of `reference.integrator.ComponentIntegrator` with the ``stratified`` sampler
(``jitter = false``, ``k * k`` samples per pixel) and a ``box`` filter gives ``albedo``,
``diffuse``, ``specular``, ``shadow``; ambient is ``albedo * A``, composite the sum. For k > 1
the geometry comes from a second, 1 spp pass (the pixel-centre ray). Depth is Mitsuba's hit
distance plus ``near_clip / cos`` (its rays start on the near plane).

Kernels: the scene is built once per geometry. Light and colours change through
`mitsuba.traverse` + ``update()`` on opaque parameters, and one sensor per image size is kept
and moved with its ``to_world``, so renders after the first of a given size and k compile
nothing (``tests/test_reference_kernels.py`` checks it with Dr.Jit's kernel history). New
shapes or another set of objects rebuild the scene and compile one kernel for it.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from core.cameras import Camera
from core.mitsuba_env import import_drjit, import_mitsuba
from core.scene import Scene
from reference import mitsuba_scene as ms
from reference.integrator import aov_layout

mi = import_mitsuba()
dr = import_drjit()

SHADING = ("ambient", "diffuse", "specular", "shadow", "composite")
GEOMETRY = ("depth", "normal", "mask")
COMPONENTS = SHADING + GEOMETRY


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= 64:
        raise ValueError(f"supersample: expected an integer k in [1, 64], got {k!r}")
    return int(k)


def _check_components(components: Iterable[str] | None) -> tuple[str, ...]:
    if components is None:
        return COMPONENTS
    if isinstance(components, str):
        components = (components,)
    names = tuple(components)
    bad = [c for c in names if c not in COMPONENTS]
    if bad or not names:
        raise ValueError(f"components: unknown {bad or 'empty list'}; expected some of "
                         f"{', '.join(COMPONENTS)}")
    return names


class ReferenceRenderer:
    """Mitsuba ground truth for one scene geometry; light and colours change cheaply."""

    def __init__(self, scene: Scene) -> None:
        if not isinstance(scene, Scene):
            raise ValueError(f"scene: expected a core.scene.Scene, got {type(scene).__name__}")
        self._sensors: dict[tuple, object] = {}
        self._direct = None
        self.builds = 0  # how many times a Mitsuba scene was built (geometry changes)
        self._build(scene)

    # -- scene --------------------------------------------------------------------------------
    def _build(self, scene: Scene) -> None:
        self._mi_scene = mi.load_dict(ms.scene_dict(scene))
        self._params = mi.traverse(self._mi_scene)
        by_name = {s.id(): s for s in self._mi_scene.shapes()}
        objects = {oid: by_name[name] for oid, name in ms.shape_ids(scene).items()}
        self._integrators = {}
        for outputs in ("all", "shading", "geometry"):
            integ = mi.load_dict({"type": "components", "outputs": outputs})
            integ.set_objects(objects)
            self._integrators[outputs] = integ
        self._geometry = ms.geometry_key(scene)
        self._values = {}
        self.scene = scene
        self._update(scene)
        self.builds += 1

    def _update(self, scene: Scene) -> None:
        changed = False
        for key, value in ms.param_values(scene).items():
            plain = tuple(np.ravel(np.array(value, dtype=np.float32)).tolist())
            if self._values.get(key) != plain:
                self._params[key] = value
                self._values[key] = plain
                changed = True
        if changed:
            self._params.update()
            # Keep every changed value in memory (not a literal baked into the kernel).
            for key in self._values:
                dr.make_opaque(self._params[key])

    def set_scene(self, scene: Scene) -> None:
        """Switch to ``scene``: cheap (no rebuild, no new kernel) if only the light, the
        colours, k_s, N or A differ; a rebuild if a sphere, a mesh or the plane moved or
        resized, or the objects are others."""
        if not isinstance(scene, Scene):
            raise ValueError(f"scene: expected a core.scene.Scene, got {type(scene).__name__}")
        if ms.geometry_key(scene) != self._geometry:
            self._build(scene)
        else:
            self._update(scene)
            self.scene = scene

    # -- cameras ------------------------------------------------------------------------------
    def _sensor(self, camera: Camera, k: int):
        key = (camera.w, camera.h, float(camera.camera_angle_x), k)
        sensor = self._sensors.get(key)
        if sensor is None:
            sensor = mi.load_dict(ms.sensor_dict(camera, k))
            self._sensors[key] = sensor
        params = mi.traverse(sensor)
        params["to_world"] = mi.AffineTransform4f(ms.sensor_to_world(camera).tolist())
        params.update()
        dr.make_opaque(params["to_world"])
        return sensor

    def _pass(self, camera: Camera, k: int, outputs: str = "all") -> dict[str, np.ndarray]:
        """One render at k x k samples per pixel: (h, w, c) float32 arrays by AOV name."""
        img = mi.render(self._mi_scene, sensor=self._sensor(camera, k),
                        integrator=self._integrators[outputs], spp=k * k, seed=0)
        img = np.array(img, dtype=np.float32)
        return {name: img[..., sl] for name, sl in aov_layout(outputs).items()}

    # -- rendering ----------------------------------------------------------------------------
    def render_direct(self, camera: Camera, k: int = 3) -> np.ndarray:
        """(h, w, 3) float32 of Mitsuba's own ``direct`` integrator (``emitter_samples = 1,
        bsdf_samples = 0``), same sensor and sampler: the literal ground truth of
        ``diffuse + specular``, to check `reference.integrator` against."""
        k = _check_k(k)
        if self._direct is None:
            self._direct = mi.load_dict({"type": "direct", "emitter_samples": 1,
                                         "bsdf_samples": 0})
        img = mi.render(self._mi_scene, sensor=self._sensor(camera, k),
                        integrator=self._direct, spp=k * k, seed=0)
        return np.array(img, dtype=np.float32)[..., :3]

    def render(self, camera: Camera, k: int = 3,
               components: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Render ``camera`` with k x k sub-samples per pixel (spp = k * k).

        Returns float32 arrays by name (see the module docstring); ``components`` picks a
        subset (default all). Geometry is always that of the pixel-centre ray.
        """
        if not isinstance(camera, Camera):
            raise ValueError(f"camera: expected a core.cameras.Camera, "
                             f"got {type(camera).__name__}")
        k = _check_k(k)
        names = _check_components(components)
        out: dict[str, np.ndarray] = {}
        want_shading = any(n in SHADING for n in names)
        want_geometry = any(n in GEOMETRY for n in names)
        shade = geo = None
        if k == 1 and want_shading and want_geometry:
            shade = geo = self._pass(camera, 1, "all")  # one pass: the sample is the centre
        else:
            if want_shading:
                shade = self._pass(camera, k, "shading")
            if want_geometry:
                geo = self._pass(camera, 1, "geometry")
        if shade is not None:
            ambient = shade["albedo"] * np.asarray(self.scene.ambient.radiance, np.float32)
            parts = {"ambient": ambient, "diffuse": shade["diffuse"],
                     "specular": shade["specular"], "shadow": shade["shadow"][..., 0],
                     "composite": ambient + shade["diffuse"] + shade["specular"]}
            out.update({n: parts[n] for n in names if n in parts})
        if geo is not None:
            mask = np.rint(geo["mask"][..., 0])
            depth = np.where(mask > 0, geo["depth"][..., 0] + ms.depth_correction(camera),
                             np.float32(0.0))
            parts = {"depth": depth, "normal": geo["normal"], "mask": mask}
            out.update({n: parts[n] for n in names if n in parts})
        return {n: np.ascontiguousarray(out[n], dtype=np.float32) for n in names}
