"""Surface normals from the density field: [N, 3] unit world normals per ray.

Four methods (`METHODS`; evidence: ``python -m benchmarks.nerf`` for the angle to the
reference's normals, ``python -m benchmarks.nerf_relight`` for the relit composite):

- ``samples``: the weight-averaged unit -grad(raw density) of the samples along the ray
  (noisy: the trilinear grid's gradient is constant along one axis within a cell);
- ``depth``: -grad(raw density) at the depth point ``o + depth * d`` only;
- ``smoothed``: -grad of the solid opacity grid blurred by a Gaussian of ``blur`` voxels
  (central differences at the grid points, interpolated trilinearly), read at the ray's
  density onset: the blur averages out the voxel-scale wobble of a surface that is a
  density ramp about a voxel thick;
- ``labelled`` (the default; a field with a label head): the same, of the solid opacity
  weighted by the label head's probability of the ray's object, ``alpha * p_L``, each object
  blurred by `LABEL_BLUR_PER_THICKNESS` x its `thickness` (volume over area), within
  `MIN_LABEL_BLUR`-`DEFAULT_LABEL_BLUR` voxels: a wide blur without bleeding in the
  neighbours, a narrower one for a thin object. Rays with no label take ``smoothed``.

The blurred opacity is the **solid opacity** 1 - exp(-sigma x `SOLID_VOXELS`): the images fix
where a ray stops, not how fast the density grows behind it, and a blur of one step's opacity
reads the softer skin of a lit side as a tilt toward the light. The normal is read where the
density first reaches the solid opacity's half level (`onset_distance`), not at the surface
depth a skin behind it; the depth stays at the surface. The figures: docs/decisions.md.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from nerf.field import RadianceField, activate
from nerf.grid import trilinear

METHODS = ("samples", "depth", "smoothed", "labelled")
DEFAULT_METHOD = "labelled"
DEFAULT_BLUR = 1.5  # voxels (Gaussian sigma) for ``smoothed``: the best of 0.5-3 measured
DEFAULT_LABEL_BLUR = 3.0  # voxels: the widest ``labelled`` blur (module docstring)
MIN_LABEL_BLUR = 1.0  # voxels: the narrowest
LABEL_BLUR_PER_THICKNESS = 1.8  # ``labelled``: an object's blur per voxel of its thickness
SOLID_VOXELS = 8.0  # the blurred opacity is that of a segment this long (module docstring)
# where a ray's normal is read (`onset_distance`): the window around its depth, in voxels
ONSET_FROM, ONSET_TO, ONSET_STEP = -3.0, 1.0, 0.25


def unit(v: Tensor) -> Tensor:
    """[..., 3] rows normalised (0 rows stay 0)."""
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def raw_gradient_normals(field: RadianceField, u: Tensor) -> Tensor:
    """[S, 3] unit -grad(raw density) at voxel coords ``u`` [S, 3]."""
    with torch.enable_grad():
        u = u.detach().clone().requires_grad_(True)
        (g,) = torch.autograd.grad(field.raw_density(u).sum(), u)
    return unit(-g)


def _gaussian_blur(vol: Tensor, sigma: float) -> Tensor:
    """(nx, ny, nz) blurred by a separable Gaussian of ``sigma`` voxels (edges replicated)."""
    if sigma <= 0:
        return vol
    r = max(1, int(math.ceil(3 * sigma)))
    x = torch.arange(-r, r + 1, dtype=vol.dtype, device=vol.device)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    k = k / k.sum()
    v = vol[None, None]
    for axis in range(3):
        shape = [1, 1, 1, 1, 1]
        shape[2 + axis] = 2 * r + 1
        pad = [0, 0, 0, 0, 0, 0]
        pad[2 * (2 - axis)] = pad[2 * (2 - axis) + 1] = r
        v = F.conv3d(F.pad(v, pad, mode="replicate"), k.view(shape))
    return v[0, 0]


def _gradient(vol: Tensor, blur: float) -> Tensor:
    """[V, 3] flat central-difference gradient (voxel units) of ``vol`` (nx, ny, nz) blurred
    by ``blur`` voxels, at the grid points (edges replicated)."""
    a = F.pad(_gaussian_blur(vol, blur)[None, None], (1, 1, 1, 1, 1, 1),
              mode="replicate")[0, 0]
    g = torch.stack([(a[2:, 1:-1, 1:-1] - a[:-2, 1:-1, 1:-1]),
                     (a[1:-1, 2:, 1:-1] - a[1:-1, :-2, 1:-1]),
                     (a[1:-1, 1:-1, 2:] - a[1:-1, 1:-1, :-2])], -1) * 0.5
    return g.reshape(-1, 3).contiguous()


def solid_opacity(field: RadianceField, length: float = SOLID_VOXELS) -> Tensor:
    """(nx, ny, nz) opacity of a segment ``length`` voxels long at the grid points,
    1 - exp(-sigma x length): 1 inside whatever is opaque (module docstring)."""
    raw = field.density.detach().view(*field.shape)
    return -torch.expm1(-activate(raw + field.shift) * length)


@torch.no_grad()
def smoothed_gradient_grid(field: RadianceField, blur: float = DEFAULT_BLUR) -> Tensor:
    """[V, 3] flat gradient of the blurred `solid_opacity` grid (voxel units), at the
    field's grid points; cached on the field until its density changes."""
    key = (field.density.data_ptr(), field.density._version, field.shape, float(blur))
    cache = getattr(field, "_normal_grid", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    grid = _gradient(solid_opacity(field), blur)
    field._normal_grid = (key, grid)
    return grid


def thickness(vol: Tensor) -> float:
    """Volume over surface area of an occupancy grid ``vol`` (nx, ny, nz), voxels: the sum
    of ``vol`` over the sum of its gradient's magnitude (r / 3 for a ball of radius r, r / 2
    for a tube; a density ramp a voxel wide reads about 0.6 of that)."""
    g = torch.gradient(vol)
    area = torch.sqrt(g[0] ** 2 + g[1] ** 2 + g[2] ** 2)
    # numpy's float64 sums, not torch's: a torch sum's order follows its thread count, and
    # the blur this sets would move the normals' last bits between a serial run (2 threads)
    # and Dask's one-thread workers (`validation/executors.py`)
    total = float(vol.detach().double().cpu().numpy().sum())
    return total / max(float(area.detach().double().cpu().numpy().sum()), 1e-12)


def label_blurs(field: RadianceField, alpha: Tensor, probs: Tensor) -> list[float]:
    """Per object id 1 .., the ``labelled`` blur (voxels): `LABEL_BLUR_PER_THICKNESS` x its
    `thickness` (of ``alpha``, a step's opacity, times its label probability), within
    [`MIN_LABEL_BLUR`, `DEFAULT_LABEL_BLUR`]."""
    return [min(DEFAULT_LABEL_BLUR, max(MIN_LABEL_BLUR, LABEL_BLUR_PER_THICKNESS * thickness(
        alpha * probs[:, q].view(*field.shape)))) for q in range(probs.shape[1])]


@torch.no_grad()
def label_gradient_grids(field: RadianceField, blur: float | None = None) -> Tensor:
    """[n_labels - 1, V, 3]: per object id L = 1 .., the flat gradient (voxel units) of the
    `solid_opacity` times the label head's probability of L at the grid points, blurred by
    ``blur`` voxels, or with None by each object's `label_blurs` (``labelled`` in the
    module docstring); cached on the field until its density, features or label head
    change. Needs a field with a label head."""
    if not field.has_labels:
        raise ValueError("normals: 'labelled' needs a field with a label head")
    params = [field.density, field.features, *field.label_head.parameters()]
    key = (tuple((p.data_ptr(), p._version) for p in params), field.shape, blur)
    cache = getattr(field, "_label_normal_grids", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    alpha = solid_opacity(field)
    probs = torch.softmax(field.label_head(field.features.detach()), -1)
    # the blur rule reads a step's opacity, which it was tuned on (the solid's lifted fog
    # would read as thickness)
    blurs = (label_blurs(field, solid_opacity(field, field.config.step_ratio), probs)
             if blur is None else [blur] * probs.shape[1])
    grids = torch.stack([_gradient(alpha * probs[:, q].view(*field.shape), b)
                         for q, b in enumerate(blurs)])
    field._label_normal_grids = (key, grids)
    return grids


def gradient_grids(field: RadianceField, method: str = DEFAULT_METHOD,
                   blur: float | None = None) -> Tensor:
    """[G, V, 3]: the gradient grids a ``smoothed`` or ``labelled`` normal reads. Grid 0 is
    `smoothed_gradient_grid` (at ``blur``, None: `DEFAULT_BLUR`; for ``labelled`` always at
    `DEFAULT_BLUR`, the grid of rays with no label); ``labelled`` on a field with a label
    head adds `label_gradient_grids` (``blur``) as grids 1 .., one per object id."""
    if method == "labelled" and field.has_labels:
        return torch.cat([smoothed_gradient_grid(field, DEFAULT_BLUR)[None],
                          label_gradient_grids(field, blur)])
    b = DEFAULT_BLUR if blur is None or method == "labelled" else blur
    return smoothed_gradient_grid(field, b)[None]


def onset_log_sigma() -> float:
    """log of the density (per voxel) at which `solid_opacity` reaches 1/2: ln(ln 2 / L)."""
    return math.log(math.log(2.0) / SOLID_VOXELS)


@torch.no_grad()
def onset_distance(field: RadianceField, rays_o: Tensor, rays_d: Tensor,
                   depth: Tensor) -> Tensor:
    """[N] where each ray's normal is read: the first point at which the density reaches the
    `solid_opacity`'s half level (`onset_log_sigma`), searched from ``ONSET_FROM`` to
    ``ONSET_TO`` voxels around ``depth`` [N] (world) in steps of ``ONSET_STEP``, the log
    density interpolated linearly between the two steps around the crossing; ``depth``
    itself where the window starts above that level or never reaches it. [N, 3] world rays.

    The surface depth lies behind this onset by however fast the density grows (module
    docstring), and on a curved object the normal at a point behind the surface along the
    ray is the normal of another surface point. `nerf.geometry_march` does the same in its
    kernel."""
    offs = torch.arange(ONSET_FROM, ONSET_TO + 1e-9, ONSET_STEP, dtype=torch.float32,
                        device=depth.device) * field.voxel
    ts = depth.float()[:, None] + offs[None]  # [N, K]
    pts = rays_o.float()[:, None] + ts[..., None] * rays_d.float()[:, None]
    x = (field.raw_density(field.to_voxel(pts.reshape(-1, 3))).reshape(ts.shape)
         + field.shift - onset_log_sigma())
    above = x >= 0
    first = torch.where(above.any(1), above.float().argmax(1),
                        torch.zeros(len(depth), dtype=torch.long, device=depth.device))
    ok = first > 0
    rows = torch.nonzero(ok).squeeze(1)
    j = first[ok]
    x0, x1 = x[rows, j - 1], x[rows, j]
    out = depth.float().clone()
    out[rows] = ts[rows, j - 1] + (-x0 / (x1 - x0)).clamp(0, 1) * (ts[rows, j] - ts[rows, j - 1])
    return out


def normals_at(field: RadianceField, points: Tensor, method: str = DEFAULT_METHOD,
               blur: float | None = None, labels: Tensor | None = None) -> Tensor:
    """[N, 3] unit world normals at world ``points`` [N, 3] (``depth``, ``smoothed`` or
    ``labelled``); ``blur`` None is the method's default. ``labelled`` takes each point's
    object id in ``labels`` [N] (0: none, then ``smoothed`` at `DEFAULT_BLUR`); a field
    without a label head, or ``labels`` None, gives ``smoothed``."""
    u = field.to_voxel(points)
    if method == "depth":
        return raw_gradient_normals(field, u)
    if method not in ("smoothed", "labelled"):
        raise ValueError(f"normals: expected one of {', '.join(METHODS[1:])} at points, "
                         f"got {method!r}")
    grids = gradient_grids(field, method, blur)
    g = trilinear(grids[0], field.shape, u)
    if grids.shape[0] > 1 and labels is not None:
        labels = torch.as_tensor(labels, device=g.device).reshape(-1).long()
        for q in range(1, grids.shape[0]):
            sel = labels == q
            if sel.any():
                g[sel] = trilinear(grids[q], field.shape, u[sel])
    return unit(-g)
