"""The scene packed for the kernels: one packer, two forms of the same values.

- ``pack(scene, dtype)``: one flat array, the form the one-sphere kernels read (as a tuple
  of registers). Kernels are compiled once per dtype; the scene travels as data, so changing
  the light or a colour never recompiles. Index names below are the layout.
- ``pack_scene(scene)``: a `Packed` of float64 arrays for the any-scene kernel: spheres,
  the plane, the light, and every mesh's triangles in one BVH (`relight.shapes.bvh`, built
  once per mesh geometry and kept in ``_BVH_CACHE``).

Both hold the one material table by object id (`materials`; DESIGN.md: 0 nothing, 1 the
first sphere, 2 the plane, 3, 4, ... other objects, `core.scene.Scene.objects`): row ``i``
is rho (3), the Phong factor k_s (N + 2)/(2 pi) (0: Lambertian, the plane) and N; flat at
``MAT + i * MAT_STRIDE`` (``material(i)``), as ``Packed.mat[i]``. A scene of more objects
(`n_labels`) adds rows 3, 4, ...; the flat array pads its table to a multiple of
`ROW_BLOCK` rows (one kernel signature for scenes of one to four objects), and a method's
extra constants (``extra``, at ``N_BASE``) exist only for one-sphere scenes.

Geometry modes (how a sample's point, normal and visibility are found), passed to every
kernel as one integer: ``ANALYTIC`` (no depth: intersect the known shapes), then the depth
priors ``SHAPES``, ``CENTRE``, ``NONE`` (DESIGN.md "Methods"); ``PRIORS`` maps names to them.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from core.scene import Scene
from relight.shapes.bvh import Bvh, build_bvh

# sphere
CX, CY, CZ, R = 0, 1, 2, 3
SR, SG, SB = 4, 5, 6  # sphere albedo rho
KS, NS = 7, 8  # Phong weight k_s and exponent N
# plane
PH, PE = 9, 10  # height and half side extent
PR, PG, PB = 11, 12, 13  # plane albedo
# light and ambient
LX, LY, LZ = 14, 15, 16
IR, IG, IB = 17, 18, 19  # radiant intensity I
AR, AG, AB = 20, 21, 22  # ambient radiance A
# constants every kernel needs, stored in the kernel's dtype so float32 math stays float32
ZERO, ONE, HALF, TWO, INV_PI, PHONG = 23, 24, 25, 26, 27, 28  # PHONG = k_s (N+2)/(2 pi)
EPS = 29  # smallest positive ray distance accepted as a hit
INV_SAMPLES = 30  # 1/k^2, set per call by the method runner
UNIT_TOL = 31  # |d|^2 within this of 1 counts as unit length (skips a sqrt and a division)
# material table by object id: rho r, g, b, Phong factor, exponent N
MAT, MAT_STRIDE = 32, 5
M_R, M_G, M_B, M_PHONG, M_N = 0, 1, 2, 3, 4  # offsets within a row
N_LABELS = 3  # ids 0 (nothing: black), 1 (first sphere), 2 (plane): one sphere's table
# `pack` pads the table to a whole number of blocks of rows, so that scenes of one to four
# objects pack to one length and share one compiled kernel (a tuple's length is part of a
# kernel's signature); the padding rows are never read
ROW_BLOCK = 4
N_BASE = MAT + ROW_BLOCK * MAT_STRIDE  # a method's extra constants start here (one sphere only)

ANALYTIC, SHAPES, CENTRE, NONE = 0, 1, 2, 3
PRIORS = {"shapes": SHAPES, "centre": CENTRE, "none": NONE}


def material(label: int) -> int:
    """Index in the packed array of object ``label``'s first material value."""
    return MAT + label * MAT_STRIDE


def n_labels(scene: Scene) -> int:
    """Rows of ``scene``'s material table: ids 0 (nothing) .. the last object's."""
    return len(scene.objects()) + 1


def materials(scene: Scene) -> list[float]:
    """The material table's values, (n_labels(scene) * MAT_STRIDE,), rows by object id: 0
    nothing (black), then `Scene.objects` in id order; the plane is Lambertian."""
    vals = [0.0, 0.0, 0.0, 0.0, 1.0]
    for ob in scene.objects():
        if ob.kind == "plane":
            vals += [*ob.shape.albedo, 0.0, 1.0]
        else:
            s = ob.shape
            vals += [*s.albedo, s.specular * (s.shininess + 2.0) / (2.0 * np.pi), s.shininess]
    return vals


def packed_rows(scene: Scene) -> int:
    """Rows of ``scene``'s material table in `pack`: `n_labels` rounded up to `ROW_BLOCK`."""
    return -(-n_labels(scene) // ROW_BLOCK) * ROW_BLOCK


def pack(scene: Scene, dtype=np.float32, extra: np.ndarray | None = None) -> np.ndarray:
    """(MAT + 5 packed_rows + len(extra),) array of ``dtype`` holding the scene, its material
    table padded with rows of nothing; ``extra`` (one-sphere scenes only) is appended at
    ``N_BASE``."""
    if extra is not None and not scene.is_single_sphere:
        raise ValueError("scene: a method's extra constants are defined for one sphere on "
                         "the plane only")
    sp, pl, li, am = scene.sphere, scene.plane, scene.light, scene.ambient
    base = [*sp.center, sp.radius, *sp.albedo, sp.specular, sp.shininess,
            pl.height, pl.extent, *pl.albedo,
            *li.position, *li.intensity, *am.radiance,
            0.0, 1.0, 0.5, 2.0, 1.0 / np.pi, sp.specular * (sp.shininess + 2.0) / (2.0 * np.pi),
            1e-6, 1.0, 1e-6 if np.dtype(dtype) == np.float32 else 1e-12,
            *materials(scene),
            *[0.0, 0.0, 0.0, 0.0, 1.0] * (packed_rows(scene) - n_labels(scene))]
    assert len(base) == MAT + packed_rows(scene) * MAT_STRIDE
    vals = np.asarray(base, dtype=np.float64)
    if extra is not None:
        vals = np.concatenate([vals, np.asarray(extra, dtype=np.float64)])
    return vals.astype(dtype)


class Packed(NamedTuple):
    spheres: np.ndarray  # (S, 4) float64: centre, radius
    sphere_ids: np.ndarray  # (S,) int32 object ids
    mat: np.ndarray  # (n_labels, MAT_STRIDE) float64, `materials` by object id
    light: np.ndarray  # (6,) float64: position, intensity
    ambient: np.ndarray  # (3,) float64
    plane: np.ndarray  # (2,) float64: height, extent
    bvh: Bvh  # every mesh's triangles in one tree
    tri_obj: np.ndarray  # (T,) int32 object id of each stored triangle
    tri_n: np.ndarray  # (T, 3, 3) float64 vertex normals of each stored triangle's corners


_BVH_CACHE: dict[tuple, tuple[Bvh, np.ndarray, np.ndarray]] = {}


def _empty_bvh() -> Bvh:
    z3 = np.zeros((1, 3))
    return Bvh(np.full((1, 3), 1.0), np.full((1, 3), -1.0), np.full(1, -1, np.int32),
               np.zeros(1, np.int32), z3, z3, z3, np.zeros(1, np.int32))


def _mesh_arrays(scene: Scene) -> tuple[Bvh, np.ndarray, np.ndarray]:
    """(BVH, tri_obj, tri_n) of every mesh of ``scene``, cached by mesh geometry."""
    key = tuple((m.digest, m.file, m.translate, m.rotate_z_deg, m.scale) for m in scene.meshes)
    if key in _BVH_CACHE:
        return _BVH_CACHE[key]
    ids = [o.id for o in scene.objects() if o.kind == "mesh"]
    if not scene.meshes:
        out = (_empty_bvh(), np.zeros(1, np.int32), np.zeros((1, 3, 3)))
    else:
        verts, faces, normals, obj, base = [], [], [], [], 0
        for oid, m in zip(ids, scene.meshes, strict=True):
            # Mitsuba's vertices are float32: cast the same way, then compute in float64
            verts.append(m.vertices.astype(np.float32).astype(np.float64))
            faces.append(m.faces + base)
            normals.append(m.normals.astype(np.float32).astype(np.float64))
            obj.append(np.full(len(m.faces), oid, np.int32))
            base += len(m.vertices)
        v, f, n = np.concatenate(verts), np.concatenate(faces), np.concatenate(normals)
        bvh = build_bvh(v, f)
        out = (bvh, np.concatenate(obj)[bvh.tri], np.ascontiguousarray(n[f[bvh.tri]]))
    if len(_BVH_CACHE) > 8:
        _BVH_CACHE.clear()
    _BVH_CACHE[key] = out
    return out


def pack_scene(scene: Scene) -> Packed:
    """The `Packed` arrays of ``scene`` (float64, C-contiguous); only new mesh geometry
    builds a BVH."""
    spheres = [(*o.shape.center, o.shape.radius) for o in scene.objects() if o.kind == "sphere"]
    ids = [o.id for o in scene.objects() if o.kind == "sphere"]
    bvh, tri_obj, tri_n = _mesh_arrays(scene)
    return Packed(np.asarray(spheres, np.float64).reshape(-1, 4), np.asarray(ids, np.int32),
                  np.asarray(materials(scene), np.float64).reshape(-1, MAT_STRIDE),
                  np.asarray([*scene.light.position, *scene.light.intensity], np.float64),
                  np.asarray(scene.ambient.radiance, np.float64),
                  np.asarray([scene.plane.height, scene.plane.extent], np.float64),
                  bvh, tri_obj, tri_n)
