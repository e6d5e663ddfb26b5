"""Shadow rays through a dense density grid: transmittance from surface points to a light.

    >>> grid = density_grid(field)                              # once per field
    >>> vis = transmittance(grid, points, light, normals=n)     # (h, w, 3) -> (h, w)

`DensityGrid` holds density per world unit ``sigma`` (nx, ny, nz) on grid points
``lo + voxel * (i, j, k)``, zero outside the box of points. Between points the density is
trilinear in ``sigma`` (``log_interp=False``, the default for a hand-made grid), or
``exp(trilinear(log sigma))`` (``log_interp=True``): what `density_grid` sets, because the
NeRF's renderer interpolates the raw value and then activates it, and exp of a trilinear
raw value is exactly exp of trilinear ``log sigma`` (a point with ``sigma = 0`` zeroes every
cell it is a corner of).

`surface_front` moves points from a ray's surface depth back along that ray (towards the
camera) to the front of the density's skin, where shadow rays are to start (see its
docstring). How far that front lies before each point depends on no light:
`front_offsets` finds it once per view, and `surface_front(..., offsets=)` applies it for
each light.

`transmittance` is exp(-integral of sigma) along the segment from each point, pushed off its
surface by ``offset`` (along the shadow ray by default, or along the normal), to the light,
clipped to the grid's box. One fused numba kernel marches it: midpoint samples ``step`` apart, empty
``MACRO`` x ``MACRO`` x ``MACRO``-cell blocks (no non-zero corner) skipped in one jump to
where the ray leaves them, a sample in a cell without density stepped over without
interpolating it (the samples after it stay where they were), and the march stops once the
transmittance is below ``T_STOP`` (docs/decisions.md, "The skin's front is found once per
view").
"""

from __future__ import annotations

import math
import numbers
import weakref
from dataclasses import dataclass

import numpy as np
from numba import njit

from core.threads import over_rows

MACRO = 4        # cells per empty-space skipping block, per axis
T_STOP = 1e-4    # a ray stops once its transmittance is below this
OFFSET_VOXELS = 1.5  # default push off the surface, in voxels
STEP_VOXELS = 0.5    # default march step, in voxels (the renderer's step_ratio). Against a
                     # 1/40-voxel integration, 1,000 points of an 800 x 800 view of a trained
                     # field: mean |dT| 2e-4, max 3e-2 (grazing rays); 0.25 voxels: 4e-5,
                     # 9e-3, for 1.45 x the time
FRONT_LOG_TAU = -0.5  # `surface_front`: the skin's front is where the optical depth per voxel
                      # (sigma x voxel) reaches exp(-0.5); measured among -0.5 .. -2.45
FRONT_BACK_VOXELS = 1.0  # `surface_front` searches this far before the depth, in voxels
FRONT_STEPS = 16         # ... in this many steps
COS_MIN = 0.25       # push "ray": the shadow ray's start is offset / max(n.l, COS_MIN) out
_LOG_FLOOR = -1e30   # log sigma of a zero point (exp of any positive share of it is 0)
_INNER = 1e-6        # a sample this far inside a cell gives each corner a weight >= 1e-18
_TASKS = 64          # bands of points taken in turn by the threads (`core.threads`: balance)
# fastmath without nnan / ninf: the kernel uses large finite stand-ins, never inf, but keep
# the comparisons honest anyway
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@dataclass(frozen=True, eq=False)
class DensityGrid:
    """Density per world unit on a dense grid.

    - ``sigma``: float32 C-contiguous (nx, ny, nz), >= 0, every n >= 2, at grid points;
    - ``lo``: float64 (3,), world position of point (0, 0, 0);
    - ``voxel``: float > 0, world spacing of the points;
    - ``log_interp``: interpolate log sigma instead of sigma (see the module docstring).
    """

    sigma: np.ndarray
    lo: np.ndarray
    voxel: float
    log_interp: bool = False

    def __post_init__(self) -> None:
        s = np.asarray(self.sigma)
        if s.ndim != 3 or min(s.shape) < 2:
            raise ValueError(f"sigma: expected a (nx, ny, nz) array with every n >= 2, got "
                             f"shape {s.shape}")
        s = np.ascontiguousarray(s, dtype=np.float32)
        if not np.all(np.isfinite(s)) or float(s.min()) < 0:
            raise ValueError("sigma: expected finite values >= 0")
        lo = np.asarray(self.lo, dtype=np.float64)
        if lo.shape != (3,) or not np.all(np.isfinite(lo)):
            raise ValueError(f"lo: expected 3 finite numbers, got {self.lo!r}")
        v = self.voxel
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not (
                math.isfinite(v) and v > 0):
            raise ValueError(f"voxel: expected a finite number > 0, got {v!r}")
        if not isinstance(self.log_interp, (bool, np.bool_)):
            raise ValueError(f"log_interp: expected a bool, got {self.log_interp!r}")
        s.setflags(write=False)
        lo.setflags(write=False)
        object.__setattr__(self, "sigma", s)
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "voxel", float(v))
        object.__setattr__(self, "log_interp", bool(self.log_interp))

    @property
    def hi(self) -> np.ndarray:
        """(3,) world position of the last grid point."""
        return self.lo + self.voxel * (np.array(self.sigma.shape, dtype=np.float64) - 1.0)


def density_grid(field, *, log_interp: bool = True) -> DensityGrid:
    """The `DensityGrid` of a `nerf.field.RadianceField`, as its renderer sees it.

    sigma = exp(min(r + shift, MAX_LOG)) / voxel at every grid point (``nerf.field``'s
    activation of the raw density r), set to 0 at points that are a corner of no cell the
    renderer marches (`RadianceField.occupancy` at the render threshold), so fog the camera
    rays skip does not darken shadow rays either. ``log_interp`` (default) interpolates like
    the renderer (raw value, then activation); False interpolates the activated values.

    The difference, measured on a NeRF of the default scene (60 s, 96-point grid) over 1,500
    surface points of a held-out view (NeRF depth and normals, light (0, 2.5, 1.5)), against
    a 1/10-voxel integration of the density the renderer samples: ``log_interp`` mean
    |dT| 4e-4 (99th percentile 8e-3: the half-voxel step); activated values interpolated
    mean 0.062, and 5.9 % of all the view's surface points flip between lit and shadowed
    (surfaces grow by most of a voxel: exp of a trilinear ramp is below the trilinear ramp
    of exp).
    """
    import torch

    from nerf.grid import MAX_LOG
    from nerf.inference import RENDER_OCC_BLOCK, RENDER_OCC_THRESHOLD

    shape = tuple(int(n) for n in field.shape)
    with torch.no_grad():
        raw = field.density.detach().to("cpu", torch.float64).reshape(shape).numpy()
        occ, _ = field.occupancy(max(RENDER_OCC_THRESHOLD, field.config.occ_threshold),
                                 RENDER_OCC_BLOCK)
    occ = occ.cpu().numpy()
    sigma = np.exp(np.minimum(raw + field.shift, MAX_LOG)) / field.voxel
    keep = np.zeros(shape, dtype=bool)  # a corner of some occupied cell
    for a in (0, 1):
        for b in (0, 1):
            for c in (0, 1):
                keep[a:a + occ.shape[0], b:b + occ.shape[1], c:c + occ.shape[2]] |= occ
    sigma = np.where(keep, sigma, 0.0).astype(np.float32)
    return DensityGrid(sigma, np.asarray(field.lo.detach().cpu(), dtype=np.float64),
                       float(field.voxel), log_interp=log_interp)


# -- kernels ----------------------------------------------------------------------------------

@njit(nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
def _prepare(sigma, block, log_interp):  # pragma: no cover - compiled
    """Block occupancy (uint8, ceil((n - 1) / block) per axis: 1 where a point of the block's
    closure is > 0), cell liveness (uint8 (nx - 1, ny - 1, nz - 1): 1 where the density
    inside the cell can be > 0: with ``log_interp`` every corner > 0, else any corner) and,
    with ``log_interp``, log sigma (_LOG_FLOOR at zeros)."""
    nx, ny, nz = sigma.shape
    mx = (nx - 2) // block + 1
    my = (ny - 2) // block + 1
    mz = (nz - 2) // block + 1
    macro = np.zeros((mx, my, mz), dtype=np.uint8)
    for a in range(mx):
        for b in range(my):
            for c in range(mz):
                hit = 0
                for i in range(a * block, min((a + 1) * block, nx - 1) + 1):
                    for j in range(b * block, min((b + 1) * block, ny - 1) + 1):
                        for k in range(c * block, min((c + 1) * block, nz - 1) + 1):
                            if sigma[i, j, k] > 0.0:
                                hit = 1
                                break
                        if hit:
                            break
                    if hit:
                        break
                macro[a, b, c] = hit
    live = np.zeros((nx - 1, ny - 1, nz - 1), dtype=np.uint8)
    for i in range(nx - 1):
        for j in range(ny - 1):
            for k in range(nz - 1):
                n_pos = 0
                for a in range(2):
                    for b in range(2):
                        for c in range(2):
                            if sigma[i + a, j + b, k + c] > 0.0:
                                n_pos += 1
                live[i, j, k] = 1 if (n_pos == 8 if log_interp else n_pos > 0) else 0
    if log_interp:
        logs = np.empty_like(sigma)
        for i in range(nx):
            for j in range(ny):
                for k in range(nz):
                    v = sigma[i, j, k]
                    logs[i, j, k] = math.log(v) if v > 0.0 else _LOG_FLOOR
    else:
        logs = np.zeros((1, 1, 1), dtype=sigma.dtype)
    return macro, live, logs


@njit(inline="always", cache=True, fastmath=_FAST, error_model="numpy")
def _clip(o, d, e, t0, t1):  # pragma: no cover - compiled
    """[t0, t1] cut to where o + t d lies in [0, e] (empty: t1 < t0)."""
    if abs(d) < 1e-12:
        if o < 0.0 or o > e:
            return t0, -1.0
        return t0, t1
    ta = -o / d
    tb = (e - o) / d
    return max(t0, min(ta, tb)), min(t1, max(ta, tb))


@njit(nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
def _march(sigma, logs, log_interp, macro, live, block, pts, nrm, has_nrm, along_normal, light,
           lo, voxel, offset, step, out):  # pragma: no cover - compiled
    """out[i] = transmittance from pts[i] (N, 3) to light (3,); see `transmittance`."""
    nx, ny, nz = sigma.shape
    ex, ey, ez = nx - 1.0, ny - 1.0, nz - 1.0     # box of points, voxel units
    mx, my, mz = macro.shape
    inv_v = 1.0 / voxel
    lx = (light[0] - lo[0]) * inv_v
    ly = (light[1] - lo[1]) * inv_v
    lz = (light[2] - lo[2]) * inv_v
    off = offset * inv_v
    h = step * inv_v
    tau_stop = -math.log(T_STOP) * inv_v          # in sigma x voxel units
    big = 1e30
    for p in range(pts.shape[0]):
        px = (pts[p, 0] - lo[0]) * inv_v
        py = (pts[p, 1] - lo[1]) * inv_v
        pz = (pts[p, 2] - lo[2]) * inv_v
        dx, dy, dz = lx - px, ly - py, lz - pz
        dl = math.sqrt(dx * dx + dy * dy + dz * dz)
        if dl > 0.0:
            ux, uy, uz = dx / dl, dy / dl, dz / dl
        else:
            ux, uy, uz = 0.0, 0.0, 0.0
        # push off the surface (see `transmittance`)
        qx, qy, qz, s = ux, uy, uz, off
        on_ray = True
        if has_nrm:
            ax, ay, az = nrm[p, 0], nrm[p, 1], nrm[p, 2]
            al = math.sqrt(ax * ax + ay * ay + az * az)
            if al > 0.0:
                ax, ay, az = ax / al, ay / al, az / al
                if along_normal:
                    qx, qy, qz = ax, ay, az
                    on_ray = False
                else:
                    cos = ax * ux + ay * uy + az * uz
                    if cos > 0.0:
                        s = off / max(cos, COS_MIN)
        if on_ray:
            s = min(s, dl)  # not past the light
        ox, oy, oz = px + s * qx, py + s * qy, pz + s * qz
        dx, dy, dz = lx - ox, ly - oy, lz - oz
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not length > 0.0:
            out[p] = 1.0
            continue
        dx, dy, dz = dx / length, dy / length, dz / length
        # clip [0, length] to the box of points, per axis
        t0, t1 = _clip(ox, dx, ex, 0.0, length)
        t0, t1 = _clip(oy, dy, ey, t0, t1)
        t0, t1 = _clip(oz, dz, ez, t0, t1)
        rx = 1.0 / dx if abs(dx) >= 1e-12 else big
        ry = 1.0 / dy if abs(dy) >= 1e-12 else big
        rz = 1.0 / dz if abs(dz) >= 1e-12 else big
        tau = 0.0
        t = t0
        while t < t1:
            x, y, z = ox + t * dx, oy + t * dy, oz + t * dz
            ci = min(max(int(x / block), 0), mx - 1)
            cj = min(max(int(y / block), 0), my - 1)
            ck = min(max(int(z / block), 0), mz - 1)
            if macro[ci, cj, ck] == 0:
                # jump to where the ray leaves this empty block
                bx = (ci + 1.0) * block if dx > 0.0 else ci * 1.0 * block
                by = (cj + 1.0) * block if dy > 0.0 else cj * 1.0 * block
                bz = (ck + 1.0) * block if dz > 0.0 else ck * 1.0 * block
                tx = (bx - ox) * rx if abs(dx) >= 1e-12 else big
                ty = (by - oy) * ry if abs(dy) >= 1e-12 else big
                tz = (bz - oz) * rz if abs(dz) >= 1e-12 else big
                t = max(min(tx, min(ty, tz)), t) + 1e-4
                continue
            dt = min(h, t1 - t)
            tm = t + 0.5 * dt
            x = min(max(ox + tm * dx, 0.0), ex)
            y = min(max(oy + tm * dy, 0.0), ey)
            z = min(max(oz + tm * dz, 0.0), ez)
            i0 = min(int(x), nx - 2)
            j0 = min(int(y), ny - 2)
            k0 = min(int(z), nz - 2)
            fx, fy, fz = x - i0, y - j0, z - k0
            if live[i0, j0, k0] == 0 and (not log_interp or (
                    _INNER < fx < 1.0 - _INNER and _INNER < fy < 1.0 - _INNER
                    and _INNER < fz < 1.0 - _INNER)):
                # no density anywhere in the cell (every corner 0; with log_interp a 0
                # corner of weight > _INNER**3 takes exp below 1e-30): the sample adds
                # exactly 0, as the interpolation below would
                t += dt
                continue
            gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
            g = logs if log_interp else sigma
            v = (gx * (gy * (gz * g[i0, j0, k0] + fz * g[i0, j0, k0 + 1])
                       + fy * (gz * g[i0, j0 + 1, k0] + fz * g[i0, j0 + 1, k0 + 1]))
                 + fx * (gy * (gz * g[i0 + 1, j0, k0] + fz * g[i0 + 1, j0, k0 + 1])
                         + fy * (gz * g[i0 + 1, j0 + 1, k0]
                                 + fz * g[i0 + 1, j0 + 1, k0 + 1])))
            if log_interp:
                v = math.exp(v) if v > -80.0 else 0.0
            tau += v * dt
            t += dt
            if tau > tau_stop:
                break
        out[p] = math.exp(-tau * voxel)
    return out


@njit(nogil=True, cache=True, fastmath=_FAST, error_model="numpy")
def _front(sigma, logs, log_interp, pts, dirs, lo, voxel, level, back, n_steps,
           out):  # pragma: no cover - compiled
    """out[i] = how far to move pts[i] back along -dirs[i] (world): see `surface_front`."""
    nx, ny, nz = sigma.shape
    ex, ey, ez = nx - 1.0, ny - 1.0, nz - 1.0
    inv_v = 1.0 / voxel
    h = back / n_steps
    g = logs if log_interp else sigma
    for p in range(pts.shape[0]):
        px = (pts[p, 0] - lo[0]) * inv_v
        py = (pts[p, 1] - lo[1]) * inv_v
        pz = (pts[p, 2] - lo[2]) * inv_v
        dx, dy, dz = dirs[p, 0], dirs[p, 1], dirs[p, 2]
        dl = math.sqrt(dx * dx + dy * dy + dz * dz)
        if not dl > 0.0:
            out[p] = 0.0
            continue
        dx, dy, dz = dx / dl, dy / dl, dz / dl
        x0 = 0.0
        res = 0.0
        for k in range(n_steps + 1):
            s = back - k * h            # voxels in front of the point (to the camera)
            x = min(max(px - s * dx, 0.0), ex)
            y = min(max(py - s * dy, 0.0), ey)
            z = min(max(pz - s * dz, 0.0), ez)
            i0 = min(int(x), nx - 2)
            j0 = min(int(y), ny - 2)
            k0 = min(int(z), nz - 2)
            fx, fy, fz = x - i0, y - j0, z - k0
            gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
            v = (gx * (gy * (gz * g[i0, j0, k0] + fz * g[i0, j0, k0 + 1])
                       + fy * (gz * g[i0, j0 + 1, k0] + fz * g[i0, j0 + 1, k0 + 1]))
                 + fx * (gy * (gz * g[i0 + 1, j0, k0] + fz * g[i0 + 1, j0, k0 + 1])
                         + fy * (gz * g[i0 + 1, j0 + 1, k0] + fz * g[i0 + 1, j0 + 1, k0 + 1])))
            if not log_interp:
                v = math.log(v) if v > 0.0 else _LOG_FLOOR
            v = v + math.log(voxel) - level   # >= 0: at or above the front's level
            if v >= 0.0:
                if k == 0:  # already inside the density at the search's start: the start
                    res = back
                else:
                    res = s + h - min(max(-x0 / (v - x0), 0.0), 1.0) * h
                break
            x0 = v
        out[p] = res * voxel
    return out


@njit(nogil=True, cache=True, error_model="numpy")
def _to_front(pts, dirs, move, nrm, has_nrm, light, out):  # pragma: no cover - compiled
    """out[i] = float32(pts[i] - m unit(dirs[i])), m = move[i], or 0 where ``has_nrm`` and
    nrm[i] does not face the light: `surface_front`'s arithmetic in IEEE order (no
    fastmath), the same bits as numpy's."""
    for p in range(pts.shape[0]):
        m = move[p]
        if has_nrm:
            cos = (nrm[p, 0] * (light[0] - pts[p, 0]) + nrm[p, 1] * (light[1] - pts[p, 1])
                   + nrm[p, 2] * (light[2] - pts[p, 2]))
            if not cos > 0.0:
                m = 0.0
        dl = math.sqrt(dirs[p, 0] * dirs[p, 0] + dirs[p, 1] * dirs[p, 1]
                       + dirs[p, 2] * dirs[p, 2])
        dl = max(dl, 1e-300)
        for a in range(3):
            out[p, a] = np.float32(pts[p, a] - m * (dirs[p, a] / dl))
    return out


_PREPARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _prepared(grid: DensityGrid) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`_prepare` of ``grid`` (block occupancy, cell liveness, log sigma), once per grid: a
    relight calls `surface_front` and `transmittance` for every light on the same grid."""
    got = _PREPARED.get(grid)
    if got is None:
        got = _PREPARED[grid] = _prepare(grid.sigma, MACRO, grid.log_interp)
    return got


# -- API --------------------------------------------------------------------------------------

def _grid_points(grid, points) -> tuple[np.ndarray, tuple[int, ...]]:
    """``points`` as an array and its leading shape, after checking ``grid`` is a
    `DensityGrid` and ``points`` a numeric (..., 3) array (ValueError naming the argument)."""
    if not isinstance(grid, DensityGrid):
        raise ValueError(f"grid: expected a DensityGrid, got {type(grid).__name__}")
    pts = np.asarray(points)
    if pts.ndim < 1 or pts.shape[-1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise ValueError(f"points: expected a (..., 3) numeric array, got shape {pts.shape}")
    return pts, pts.shape[:-1]


def _light(light) -> np.ndarray:
    """``light`` as a (3,) float64 position, or ValueError naming it."""
    lt = np.asarray(light, dtype=np.float64) if np.ndim(light) == 1 else None
    if lt is None or lt.shape != (3,) or not np.all(np.isfinite(lt)):
        raise ValueError(f"light: expected 3 finite numbers, got {light!r}")
    return lt


def _normals(normals, lead: tuple[int, ...]) -> np.ndarray:
    """``normals`` as an array of shape ``lead + (3,)``, or ValueError naming it."""
    nrm = np.asarray(normals)
    if nrm.shape != lead + (3,) or not np.issubdtype(nrm.dtype, np.number):
        raise ValueError(f"normals: expected shape {lead + (3,)} like points, got {nrm.shape}")
    return nrm


def _positive(name: str, value, default: float) -> float:
    if value is None:
        return default
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(
            value) or value < 0:
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    return float(value)


def transmittance(grid: DensityGrid, points, light, *, normals=None, offset=None,
                  step=None, push: str = "ray") -> np.ndarray:
    """Transmittance from each point to a point light through ``grid``: (...) float32 in [0, 1].

    - ``points``: (..., 3) world positions (surface points);
    - ``light``: (3,) world position of the light;
    - ``normals``: optional (..., 3) surface normals (need not be unit);
    - ``offset``: world distance each point is pushed off its surface before marching
      (default ``OFFSET_VOXELS`` voxels), so that it does not shadow itself;
    - ``step``: world march step (default ``STEP_VOXELS`` voxels), > 0;
    - ``push``: how the point is pushed. ``"ray"`` (default): along the shadow ray itself,
      by ``offset / max(n.l, COS_MIN)`` where the normal faces the light (the start ends up
      ``offset`` above the surface, and the segment stays on the true line to the light),
      by ``offset`` where it faces away or there is no (or a zero) normal; ``"normal"``:
      by ``offset`` along the normal (a zero normal: towards the light). ``"normal"`` moves
      the segment off its line, which moves shadow edges by about the offset (on the
      view `density_grid` describes, points facing the light agreed with the exact shadow
      at T < 0.5 for 99.8 % with ``"ray"``, 98.7 % with ``"normal"``, offset 1.5 voxels).
    Returns exp(-integral of sigma) over the segment from the pushed point to the light.
    """
    pts, lead = _grid_points(grid, points)
    pts = np.ascontiguousarray(pts.reshape(-1, 3), dtype=np.float32)
    if not np.all(np.isfinite(pts)):
        raise ValueError("points: expected finite values")
    lt = _light(light)
    if normals is None:
        nrm, has_nrm = np.zeros((1, 3), dtype=np.float32), False
    else:
        nrm = np.ascontiguousarray(_normals(normals, lead).reshape(-1, 3), dtype=np.float32)
        if not np.all(np.isfinite(nrm)):
            raise ValueError("normals: expected finite values")
        has_nrm = True
    if push not in ("ray", "normal"):
        raise ValueError(f"push: expected 'ray' or 'normal', got {push!r}")
    off = _positive("offset", offset, OFFSET_VOXELS * grid.voxel)
    stp = _positive("step", step, STEP_VOXELS * grid.voxel)
    if not stp > 0:
        raise ValueError(f"step: expected a finite number > 0, got {step!r}")
    macro, live, logs = _prepared(grid)
    out = np.empty(pts.shape[0], dtype=np.float32)
    if pts.shape[0]:
        over_rows(_march, pts.shape[0],
                  (grid.sigma, logs, grid.log_interp, macro, live, MACRO, pts, nrm, has_nrm,
                   push == "normal", lt, grid.lo, grid.voxel, off, stp, out),
                  (0, 0, 0, 0, 0, 0, 1, int(has_nrm), *(0,) * 7, 1),
                  bands=_TASKS)
    return out.reshape(lead)


def front_offsets(grid: DensityGrid, points, dirs, *, level: float = FRONT_LOG_TAU,
                  back: float = FRONT_BACK_VOXELS) -> np.ndarray:
    """How far before each point, along its camera ray, the density's skin begins: (...)
    float64 world distances, in [0, ``back`` voxels]; `surface_front` moves a point by it.

    ``points`` (..., 3), ``dirs`` (..., 3), ``level`` and ``back`` as in `surface_front`.
    It depends on no light, so a relight computes it once per view and hands it to
    `surface_front` (``offsets=``) for every light (`relight.geometry.Nerf.visibility`).
    """
    pts, dr, lead = _points_dirs(grid, points, dirs)
    return _front_move(grid, pts, dr, *_level_back(level, back)).reshape(lead)


def _level_back(level, back) -> tuple[float, float]:
    """`surface_front`'s ``level`` and ``back`` (None: the default), checked."""
    if isinstance(level, bool) or not isinstance(level, numbers.Real) or not math.isfinite(
            level):
        raise ValueError(f"level: expected a finite number, got {level!r}")
    return float(level), _positive("back", back, FRONT_BACK_VOXELS)


def _front_move(grid: DensityGrid, pts: np.ndarray, dr: np.ndarray, level: float,
                back: float) -> np.ndarray:
    """`_front` over checked (n, 3) float64 ``pts`` and ``dr``: (n,) float64."""
    logs = _prepared(grid)[2]
    move = np.zeros(pts.shape[0], dtype=np.float64)
    if pts.shape[0] and back > 0:
        over_rows(_front, pts.shape[0],
                  (grid.sigma, logs, grid.log_interp, pts, dr, grid.lo, grid.voxel,
                   level, back, FRONT_STEPS, move), (0, 0, 0, 1, 1, *(0,) * 5, 1),
                  bands=_TASKS)
    return move


def _points_dirs(grid, points, dirs) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """``points`` and ``dirs`` as C-contiguous float64 (n, 3) and their leading shape, after
    checking both (ValueError naming the argument)."""
    pts, lead = _grid_points(grid, points)
    dr = np.asarray(dirs)
    if dr.shape != pts.shape or not np.issubdtype(dr.dtype, np.number):
        raise ValueError(f"dirs: expected shape {pts.shape} like points, got {dr.shape}")
    pts = np.ascontiguousarray(pts.reshape(-1, 3), dtype=np.float64)
    dr = np.ascontiguousarray(dr.reshape(-1, 3), dtype=np.float64)
    if not (np.all(np.isfinite(pts)) and np.all(np.isfinite(dr))):
        raise ValueError("points, dirs: expected finite values")
    return pts, dr, lead


def surface_front(grid: DensityGrid, points, dirs, *, normals=None, light=None,
                  level: float = FRONT_LOG_TAU, back: float = FRONT_BACK_VOXELS,
                  offsets=None) -> np.ndarray:
    """Each point moved back along its camera ray (towards the camera) to the front of the
    density's skin, where shadow rays from a ray's surface point are to start: (..., 3) float32.

    - ``points``: (..., 3) surface points ``o + depth d`` (`nerf.render`'s depth: where the
      ray's opacity reaches 0.3);
    - ``dirs``: (..., 3) the rays' directions ``d`` (need not be unit; a zero one leaves its
      point);
    - ``normals`` (..., 3) and ``light`` (3,), both or neither: only points whose normal faces
      the light (n . (light - p) > 0) move; the others keep their place;
    - ``level``: log of the optical depth per voxel (sigma x voxel) that marks the front;
    - ``back``: how far before the point (towards the camera) the search starts, in voxels;
    - ``offsets``: (...) `front_offsets` of these points and dirs at this ``level`` and
      ``back``, computed before (once per view: it depends on no light); None computes it.

    The front is the first point, from ``back`` voxels in front of the point (towards the
    camera) up to the point in ``FRONT_STEPS`` steps, at which log(sigma x voxel) reaches
    ``level``, the log density interpolated linearly between the two steps around the
    crossing (as the grid interpolates it); the search's start where the density is already
    above the level there (a point more than ``back`` voxels inside the density: on the
    shapes preset's torus-scene NeRF 5 % of the plane's points, which their own plane then
    shadows: composite 29.25 dB with those points left in place, 32.55 moved), the point
    itself where the density never reaches the level. Why: the opacity-0.3 depth
    lies behind the surface that the training images show, by however fast the density
    grows through its skin (about a third of a voxel on a trained field), and a shadow ray
    from a point that far behind the surface runs parallel to the true one, moving a cast
    shadow's edge on the plane by up to a few sub-samples and a sphere's terminator by
    about as much, and on a thin object (a torus's tube) starts inside its own skin, which
    shadows it; the front at ``FRONT_LOG_TAU`` lies about a tenth of a voxel behind the true
    surface (median; at -1.0 nearer still, but a soft occluder's shadows then shrink with it:
    docs/decisions.md). The search is one voxel long, so a ray that grazes another object's
    fringe before its own surface keeps its own surface's front, not the fringe's.

    A point whose normal faces away from the light is lit only where its shadow ray is clear
    (`relight.methods.exact`'s ``VISIBLE_LIT``), and that ray runs into its own object: moved
    to the front, the ray's push off the surface (`transmittance`) crosses more of a thin
    object's tube, which then lights its self-shadowed side (the hidden torus: 146 of 3,496
    such points lit from the depth point, 713 from the front), so with ``normals`` and
    ``light`` those points stay where they are.
    """
    pts, dr, lead = _points_dirs(grid, points, dirs)
    level, back = _level_back(level, back)
    if offsets is None:
        move = _front_move(grid, pts, dr, level, back)
    else:
        move = np.asarray(offsets, dtype=np.float64)
        if move.shape != lead:
            raise ValueError(f"offsets: expected shape {lead} like the points, got "
                             f"{move.shape}")
        move = move.reshape(-1)
    if (normals is None) != (light is None):
        raise ValueError("normals, light: expected both or neither")
    if normals is None:
        nrm, lt = np.zeros((1, 3), dtype=np.float32), np.zeros(3)
    else:
        nrm = _normals(normals, lead).reshape(-1, 3)
        if nrm.dtype not in (np.float32, np.float64):
            nrm = nrm.astype(np.float64)
        nrm = np.ascontiguousarray(nrm)
        lt = _light(light)
    out = np.empty(pts.shape, dtype=np.float32)
    if pts.shape[0]:
        over_rows(_to_front, pts.shape[0], (pts, dr, move, nrm, normals is not None, lt, out),
                  (1, 1, 1, int(normals is not None), 0, 0, 1), bands=_TASKS)
    return out.reshape(lead + (3,))
