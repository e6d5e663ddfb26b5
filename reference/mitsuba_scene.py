"""The one place a `core.scene.Scene` and a `core.cameras.Camera` become Mitsuba objects.

Scene: every sphere a ``sphere`` and every mesh an `mitsuba.Mesh` built from the scene's
world-space arrays (`core.mesh.Mesh`: the same float32 vertices and faces, and its vertex
normals: the PLY's own, or Mitsuba's ``recompute_vertex_normals`` when the PLY has none),
each with the ``normalised_phong`` BSDF (`reference.phong`); a ``rectangle`` of half side
``plane.extent`` at ``z = plane.height`` (normal +z) with the ``diffuse`` BSDF, a ``point``
light of radiant intensity ``light.intensity``, no environment (black background). The
ambient term is not part of the Mitsuba scene: it is rho * A, from the albedo AOV.
Shape ids in the Mitsuba scene (`shape_ids`): ``sphere`` (the first), ``plane``, ``sphere_1``,
... (the others by file index), ``mesh_0``, ...; `object_ids` maps them to the mask values.

Sensor: ``perspective`` with ``to_world = c2w @ diag(-1, 1, -1, 1)``, ``fov_axis = 'x'``,
``fov = degrees(camera_angle_x)``, a tiny ``near_clip`` (`NEAR_CLIP`, corrected for in depth),
an ``hdrfilm`` with a ``box`` filter and the ``stratified`` sampler, ``jitter = false``,
``k * k`` samples per pixel: sub-samples at (i + (a + 0.5)/k, j + (b + 0.5)/k).

Names in `mitsuba.traverse` of the scene (`PARAM_KEYS` for the first sphere, `param_values`
for every object) let the renderer change the light and the colours without rebuilding.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from core.cameras import Camera
from core.mitsuba_env import import_drjit, import_mitsuba
from core.scene import Scene

mi = import_mitsuba()
dr = import_drjit()

import reference.integrator  # noqa: E402,F401  (registers "components")
import reference.phong  # noqa: E402,F401  (registers "normalised_phong")

NEAR_CLIP = 1e-4
FAR_CLIP = 1e4
OPENGL_TO_MITSUBA = np.diag([-1.0, 1.0, -1.0, 1.0])

# traverse() keys of the values that may change without a rebuild.
PARAM_KEYS = {
    "light_position": "light.position",
    "light_intensity": "light.intensity.value",
    "sphere_albedo": "sphere.bsdf.reflectance",
    "sphere_specular": "sphere.bsdf.specular",
    "sphere_shininess": "sphere.bsdf.shininess",
    "plane_albedo": "plane.bsdf.reflectance.value",
}


def shape_ids(scene: Scene) -> dict[int, str]:
    """Object id (mask value) -> the shape's id in the Mitsuba scene dictionary."""
    out = {}
    for obj in scene.objects():
        if obj.kind == "mesh":
            out[obj.id] = "mesh_" + obj.name[len("mesh["):-1]
        elif obj.name.startswith("sphere["):
            out[obj.id] = "sphere_" + obj.name[len("sphere["):-1]
        else:
            out[obj.id] = obj.name
    return out


def geometry_key(scene: Scene) -> tuple:
    """What forces a rebuild when it changes: the shapes (colours and light do not)."""
    return (tuple((s.center, s.radius) for s in scene.spheres), scene.plane.height,
            scene.plane.extent,
            tuple((m.digest, m.file, m.translate, m.rotate_z_deg, m.scale)
                  for m in scene.meshes))


def _opaque(cls, *values: float):
    """A ``cls`` whose entries live in memory, never kernel literals (a literal would be
    baked into, and so recompile, every kernel that reads it)."""
    parts = [dr.opaque(mi.Float, float(v)) for v in values]
    return parts[0] if cls is mi.Float else cls(*parts)


def param_values(scene: Scene) -> dict[str, object]:
    """``traverse`` key -> opaque value for every cheaply changeable field of ``scene``."""
    out = {
        PARAM_KEYS["light_position"]: _opaque(mi.Point3f, *scene.light.position),
        PARAM_KEYS["light_intensity"]: _opaque(mi.Color3f, *scene.light.intensity),
        PARAM_KEYS["plane_albedo"]: _opaque(mi.Color3f, *scene.plane.albedo),
    }
    ids = shape_ids(scene)
    for obj in scene.objects():
        if obj.kind == "plane":
            continue
        sid = ids[obj.id]
        out[f"{sid}.bsdf.reflectance"] = _opaque(mi.Color3f, *obj.shape.albedo)
        out[f"{sid}.bsdf.specular"] = _opaque(mi.Float, obj.shape.specular)
        out[f"{sid}.bsdf.shininess"] = _opaque(mi.Float, obj.shape.shininess)
    return out


def _phong(shape) -> dict:
    return {"type": reference.phong.PLUGIN_NAME, "reflectance": mi.ScalarColor3f(*shape.albedo),
            "specular": float(shape.specular), "shininess": float(shape.shininess)}


def mesh_shape(mesh, name: str):
    """An `mitsuba.Mesh` of a `core.mesh.Mesh`: its world vertices and faces (float32,
    uint32) with the ``normalised_phong`` BSDF; vertex normals the PLY's own or, when it has
    none, Mitsuba's ``recompute_vertex_normals``."""
    props = mi.Properties()
    props["bsdf"] = mi.load_dict(_phong(mesh))
    shape = mi.Mesh(name, len(mesh.vertices), len(mesh.faces), props=props,
                    has_vertex_normals=True)
    params = mi.traverse(shape)
    params["vertex_positions"] = mi.Float(np.ravel(mesh.vertices.astype(np.float32)))
    params["faces"] = mi.UInt32(np.ravel(mesh.faces.astype(np.uint32)))
    if mesh.has_normals:
        params["vertex_normals"] = mi.Float(np.ravel(mesh.normals.astype(np.float32)))
    params.update()
    if not mesh.has_normals:
        shape.recompute_vertex_normals()
    return shape


def scene_dict(scene: Scene) -> dict:
    """The Mitsuba scene dictionary of ``scene`` (no sensor, no integrator)."""
    T = mi.ScalarTransform4f
    pl, li = scene.plane, scene.light
    ids = shape_ids(scene)
    out = {"type": "scene"}
    for obj in scene.objects():
        if obj.kind == "sphere":
            out[ids[obj.id]] = {"type": "sphere", "center": mi.ScalarPoint3f(*obj.shape.center),
                                "radius": float(obj.shape.radius), "bsdf": _phong(obj.shape)}
        elif obj.kind == "mesh":
            out[ids[obj.id]] = mesh_shape(obj.shape, ids[obj.id])
    return {
        **out,
        "plane": {
            "type": "rectangle",
            "to_world": T().translate([0.0, 0.0, pl.height]).scale([pl.extent, pl.extent, 1.0]),
            "bsdf": {"type": "diffuse",
                     "reflectance": {"type": "rgb", "value": list(pl.albedo)}},
        },
        "light": {
            "type": "point",
            "position": list(li.position),
            "intensity": {"type": "rgb", "value": list(li.intensity)},
        },
    }


def sensor_to_world(camera: Camera) -> np.ndarray:
    """(4, 4) Mitsuba ``to_world`` of an OpenGL camera-to-world matrix."""
    return np.asarray(camera.c2w, dtype=np.float64) @ OPENGL_TO_MITSUBA


def sensor_dict(camera: Camera, k: int = 1) -> dict:
    """A perspective sensor for ``camera`` with k x k stratified, unjittered sub-samples."""
    return {
        "type": "perspective",
        "to_world": mi.ScalarTransform4f(sensor_to_world(camera).tolist()),
        "fov_axis": "x",
        "fov": math.degrees(camera.camera_angle_x),
        "near_clip": NEAR_CLIP,
        "far_clip": FAR_CLIP,
        "film": {"type": "hdrfilm", "width": int(camera.w), "height": int(camera.h),
                 "pixel_format": "rgb", "component_format": "float32",
                 "rfilter": {"type": "box"}},
        "sampler": {"type": "stratified", "sample_count": int(k * k), "jitter": False},
    }


def depth_correction(camera: Camera) -> np.ndarray:
    """(h, w) float32 ``near_clip / cos(angle to the optical axis)`` of every pixel-centre ray.

    Mitsuba's camera rays start on the near plane, so its hit distance is short by this.
    With x = (u - w/2)/f, y = (v - h/2)/f the pixel's camera-space direction is
    (x, -y, -1)/|.|, so 1 / cos = sqrt(1 + x^2 + y^2).
    """
    return _depth_correction(int(camera.w), int(camera.h), float(camera.camera_angle_x))


@functools.lru_cache(maxsize=16)
def _depth_correction(w: int, h: int, camera_angle_x: float) -> np.ndarray:
    f = w / (2.0 * math.tan(0.5 * camera_angle_x))
    x = (np.arange(w, dtype=np.float64) + 0.5 - 0.5 * w) / f
    y = (np.arange(h, dtype=np.float64) + 0.5 - 0.5 * h) / f
    out = (NEAR_CLIP * np.sqrt(1.0 + x[None, :] ** 2 + y[:, None] ** 2)).astype(np.float32)
    out.setflags(write=False)
    return out
