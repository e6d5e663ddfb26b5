"""What a relighting method is: one compiled ``sample`` function; one pixel loop serves all.

A method writes only ``sample`` (as Mitsuba's integrators write only ``sample()`` and the base
owns ``render()``): a scalar ``@njit(**relight.jit.SCALAR)`` function

    sample(ox, oy, oz, dx, dy, dz, mode, t, a, nx, ny, nz, label, vis, prm)
      -> (region, ambient rgb, diffuse rgb, specular rgb, lit)   # 11 scalars

for one sub-sample ray (origin o, unit direction d) with its inputs: ``mode`` (the geometry
mode, `relight.params.ANALYTIC` or a depth prior), depth ``t``, opacity ``a`` (1 without an
opacity map), and, for prior ``none`` only, the source's normal n, object id ``label`` and
visibility ``vis`` in [0, 1] (otherwise 0, 0, 0, 0 and 1). ``prm`` is the method's packed scene
(``params(scene, dtype, rays_d)``, `relight.params.pack` plus its own constants) as a tuple:
plain registers to LLVM, never reloaded after the kernel's stores (an array could alias the
outputs). ``domain_warnings(scene)`` says where the scene leaves the method's validity domain
(empty: valid); ``priors``, the depth priors it implements. Output is finite.

The loop (`_pixels1` for k = 1, `_pixels` box-averaging k x k sub-samples) is written once
here, runs serially over its rows (`KernelMethod.run` hands bands of rows to threads,
`core.threads.over_rows`) and is compiled per binding (`bind`): a new function object over
the same code, its global ``sample`` and `HOOKS` the binding's, named ``pixels_<name>_<hash
of the sample's file>``, so numba inlines them and caches each kernel in its own file. The
any-scene ``exact`` binds `_pixels` with hooks of its own (`relight.methods.exact.ANY`:
float64 rays, a BVH stack per row, the scene's arrays, hit depth and normal kept). The mode
is a runtime argument: every prior runs in one kernel (evidence: ``benchmarks.relight``,
``benchmarks.shapes``)."""

from __future__ import annotations

import hashlib
import inspect
import types
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from core.scene import Scene
from core.threads import over_rows
from relight.arrays import readonly
from relight.intersect import unit
from relight.jit import KERNEL, SCALAR
from relight.methods.store import add, store, store_sample
from relight.params import ANALYTIC, INV_SAMPLES, NONE, ONE, PRIORS, ZERO


@njit(**SCALAR)
def inputs(o, d, depth, opacity, normal, labels, vis, mode, has_opacity, y, x, prm):
    """The sample arguments of the ray at (y, x) of the (H*k, W*k) grids; d normalised; ``o``
    either such a grid or (1, 1, 3), one origin for every ray (an axis of length 1 is read
    at 0, as numpy broadcasts it)."""
    dx, dy, dz = unit(d[y, x, 0], d[y, x, 1], d[y, x, 2], prm)
    oy = y if o.shape[0] > 1 else 0
    ox = x if o.shape[1] > 1 else 0
    z = prm[ZERO]
    t = depth[y, x] if mode != ANALYTIC else z
    a = opacity[y, x] if has_opacity else prm[ONE]
    if mode == NONE:
        nx, ny, nz = normal[y, x, 0], normal[y, x, 1], normal[y, x, 2]
        label, v = np.int64(labels[y, x]), vis[y, x]
    else:
        nx, ny, nz = z, z, z
        label, v = np.int64(0), prm[ONE]
    return o[oy, ox, 0], o[oy, ox, 1], o[oy, ox, 2], dx, dy, dz, t, a, nx, ny, nz, label, v


@njit(**SCALAR)
def begin_row(prm, scratch, i):
    """Row i's scratch handed to every ``shade_sample`` of it (a binding's BVH stack and shadow
    hint, views of ``scratch``); the one-sphere methods need none: (0, 0)."""
    return 0, 0


@njit(**SCALAR)
def shade_sample(ray, mode, prm, sph, sph_id, mat, light, ambient, plane, lo, hi, first, count,
                 v0, e1, e2, tri_obj, tri_n, stack, hint):
    """One sub-sample: the method's ``sample`` (``bind`` rebinds this function's global to
    it) on ``ray``, `inputs`' 13 values; the scene arrays and scratch unused. (A call of
    more than 30 arguments compiles to a star-args call, which numba cannot inline.)"""
    ox, oy, oz, dx, dy, dz, t, a, nx, ny, nz, label, vis = ray
    return sample(ox, oy, oz, dx, dy, dz, mode, t, a, nx, ny, nz, label, vis, prm)  # noqa: F821 (bound)


@njit(**SCALAR)
def zero(prm):
    """The zero a pixel's sums in `_pixels` start from, in prm's dtype."""
    return prm[ZERO]


@njit(**SCALAR)
def blank(z):
    """What `_pixels` keeps of the (k//2, k//2) sub-sample before it is shaded: region 0."""
    return 0


@njit(**SCALAR)
def pick(s, i, j, mask, hit_t, hit_n):
    """What `_pixels` keeps of the (k//2, k//2) sub-sample: its region (stored by `finish`;
    ``mask``, ``hit_t``, ``hit_n`` unused)."""
    return s[0]


@njit(**SCALAR)
def finish(acc, scale, keep, i, j, amb, dif, spe, com, shd, mask, hit_t, hit_n):
    """Store the pixel: the sums ``acc`` times ``scale``, region ``keep``; ``hit_t``,
    ``hit_n`` unused."""
    store(acc, scale, keep, i, j, amb, dif, spe, com, shd, mask)


HOOKS = ("inputs", "begin_row", "shade_sample", "zero", "blank", "pick", "finish")
NO_SCENE = (0,) * 15  # the scene arrays of a binding that reads none (one-sphere methods)


def _pixels1(o, d, depth, opacity, normal, labels, vis, mode, has_opacity, prm,
             amb, dif, spe, com, shd, mask):
    """k = 1, the one-sphere methods: o, d (H, W, 3); depth, opacity, vis (H, W), normal
    (H, W, 3), labels (H, W) uint8, or (1, 1[, 3]) dummies where ``mode``/``has_opacity`` say
    they are unused; outputs amb, dif, spe, com (H, W, 3), shd (H, W), mask (H, W) uint8,
    written in place. `_pixels` less its hooks (which cost this kernel compile time)."""
    h, w = shd.shape
    for i in range(h):
        for j in range(w):
            ox, oy, oz, dx, dy, dz, t, a, nx, ny, nz, lab, v = inputs(
                o, d, depth, opacity, normal, labels, vis, mode, has_opacity, i, j, prm)
            s = sample(ox, oy, oz, dx, dy, dz, mode, t, a, nx, ny, nz, lab, v, prm)  # noqa: F821 (bound per method)
            store_sample(s, i, j, amb, dif, spe, com, shd, mask)


def _pixels(o, d, depth, opacity, normal, labels, vis, mode, has_opacity, k, prm,
            sph, sph_id, mat, light, ambient, plane, lo, hi, first, count, v0, e1, e2,
            tri_obj, tri_n, amb, dif, spe, com, shd, mask, hit_t, hit_n, scratch):
    """Shade k x k sub-samples per pixel and box-average: inputs as `_pixels1`'s at
    (H*k, W*k); ``sph`` .. ``tri_n`` the scene arrays of `relight.params.Packed`, arguments
    of their own (0 each where unused; a tuple of arrays is slower, docs/decisions.md);
    ``pick`` sees the (k//2, k//2) sub-sample: it keeps its region, or stores what the
    binding records of it in ``mask``, ``hit_t`` (H, W) and ``hit_n`` (H, W, 3) (0 when
    unused); ``scratch`` what `begin_row` makes each row's scratch of (0 when unused: the
    kernels allocate nothing, `relight.jit`)."""
    h, w = shd.shape
    mid = k // 2
    for i in range(h):
        stack, hint = begin_row(prm, scratch, i)
        for j in range(w):
            z = zero(prm)
            acc = (z, z, z, z, z, z, z, z, z, z)
            keep = blank(z)
            for a in range(k):
                for b in range(k):
                    ray = inputs(o, d, depth, opacity, normal, labels, vis, mode, has_opacity,
                                 i * k + a, j * k + b, prm)
                    s = shade_sample(ray, mode, prm, sph, sph_id, mat, light, ambient, plane, lo,
                                     hi, first, count, v0, e1, e2, tri_obj, tri_n, stack, hint)
                    acc = add(acc, s)
                    if a == mid and b == mid:
                        keep = pick(s, i, j, mask, hit_t, hit_n)
            finish(acc, prm[INV_SAMPLES], keep, i, j, amb, dif, spe, com, shd, mask, hit_t,
                   hit_n)


_BOUND: dict[tuple[str, str, int], Callable[..., None]] = {}


def bind(template: Callable[..., None], name: str, sample: Callable[..., tuple],
         hooks: dict[str, Callable] | None = None, options: dict | None = None):
    """``template`` (`_pixels1` or `_pixels`) compiled with ``sample`` and ``hooks`` (names
    of `HOOKS`; the rest stay this module's) as its globals, under numba ``options``
    (`relight.jit.KERNEL`): lazily, once per process, cached on disk under a name of its own
    (module docstring)."""
    key = (template.__name__, name, id(sample))
    if key not in _BOUND:
        src = inspect.getsourcefile(getattr(sample, "py_func", sample))
        try:
            with open(src or "", "rb") as f:
                digest = hashlib.sha256(f.read()).hexdigest()[:12]
        except OSError:
            digest = "nosource"
        qual = f"{template.__name__.strip('_')}_{name}_{digest}"
        g = dict(template.__globals__)
        g["sample"] = sample
        g["shade_sample"] = njit(**SCALAR)(types.FunctionType(shade_sample.py_func.__code__, g,
                                                              "shade_sample"))
        for hook, fn in (hooks or {}).items():
            if hook not in HOOKS:
                raise ValueError(f"hooks: {hook!r} is not one of {', '.join(HOOKS)}")
            g[hook] = fn
        fn = types.FunctionType(template.__code__, g, qual)
        fn.__qualname__ = qual
        fn.__doc__ = template.__doc__
        _BOUND[key] = njit(**(options or KERNEL))(fn)
    return _BOUND[key]


@dataclass(frozen=True)
class KernelMethod:
    name: str
    sample: Callable[..., tuple]  # the scalar sample function (module docstring)
    params: Callable[[Scene, type, np.ndarray], np.ndarray]
    domain_warnings: Callable[[Scene], list[str]]
    priors: tuple[str, ...] = ("shapes",)  # depth priors the method implements
    summary: str = ""
    # scenes that are not one sphere on the plane: None refuses them (the method is defined
    # for one sphere); else the renderer of analytic geometry for any scene,
    # (scene, o, d, k, out) -> None filling `relight.api.allocate`'s arrays, with depth only
    # ``any_priors`` accepted (the depth priors that take no shape from the scene file)
    any_scene: Callable[..., None] | None = None
    any_priors: tuple[str, ...] = ()
    # numba options of the one-sphere kernels (`bind`'s ``options``; None: `relight.jit.KERNEL`)
    options: dict | None = None
    # every sub-sample is the contract's shading (`relight.shading.shade`), so ambient and
    # diffuse are linear in each object's albedo and nothing else depends on it
    # (`validation.colour_basis` composes colours from two relights on that)
    albedo_linear: bool = False

    def check_scene(self, scene: Scene, prior: str, with_depth: bool) -> None:
        """ValueError, one line naming ``scene`` or ``prior``, where this method is not
        defined for ``scene`` (module docstring of `relight.methods.exact`)."""
        if scene.is_single_sphere:
            return
        n = len(scene.objects())
        if self.any_scene is None:
            raise ValueError(f"scene: method {self.name!r} is defined for one sphere on the "
                             f"plane only (its tricks are sphere-only); this scene has {n} "
                             f"objects; use method 'exact'")
        if with_depth and prior not in self.any_priors:
            raise ValueError(f"prior: {prior!r} uses the scene file's single sphere; on a "
                             f"scene of {n} objects method {self.name!r} takes prior "
                             f"{', '.join(self.any_priors)} only")

    def run(self, scene: Scene, o: np.ndarray, d: np.ndarray, maps: dict, mode: int, k: int,
            out: dict[str, np.ndarray]) -> None:
        """Fill ``out`` (the arrays of `relight.api.allocate`) in place.

        o, d: (H*k, W*k, 3) C-contiguous, one float dtype (o may be (1, 1, 3): one origin
        for every ray, read once a sample instead of a grid of copies); ``maps``:
        C-contiguous (H*k, W*k) ``depth``, ``opacity``, ``visibility`` of that dtype,
        ``labels`` uint8 and ``normal`` (H*k, W*k, 3), each optional (no opacity: 1 wherever
        depth > 0); ``mode`` a `relight.params` geometry mode.
        """
        if not scene.is_single_sphere and mode == ANALYTIC:
            self.check_scene(scene, "shapes", False)
            self.any_scene(scene, o, d, k, out)
            return
        if not scene.is_single_sphere:
            self.check_scene(scene, next(p for p, v in PRIORS.items() if v == mode), True)
        prm = self.params(scene, d.dtype, d)
        prm[INV_SAMPLES] = 1.0 / (k * k)
        dummy = np.zeros((1, 1), d.dtype)

        def get(key, fallback):  # read-only, as o and d: one kernel variant per dtype
            v = maps.get(key)
            return readonly(fallback if v is None else v)

        o, d = readonly(o), readonly(d)
        args = (get("depth", dummy), get("opacity", dummy),
                get("normal", np.zeros((1, 1, 3), d.dtype)),
                get("labels", np.zeros((1, 1), np.uint8)), get("visibility", dummy),
                int(mode), maps.get("opacity") is not None)
        outs = (out["ambient"], out["diffuse"], out["specular"], out["composite"],
                out["shadow"], out["mask"])
        inputs = (o, d, *args[:5])  # per sub-sample: sliced k rows a row where not a dummy
        scale = tuple(k if a.shape[0] == d.shape[0] else 0 for a in inputs)
        h = outs[0].shape[0]
        if k == 1:
            over_rows(bind(_pixels1, self.name, self.sample, options=self.options), h,
                      (*inputs, *args[5:], tuple(prm), *outs), (*scale, 0, 0, 0, *(1,) * 6))
        else:
            over_rows(bind(_pixels, self.name, self.sample, options=self.options), h,
                      (*inputs, *args[5:], k, tuple(prm), *NO_SCENE, *outs, 0, 0, 0),
                      (*scale, 0, 0, 0, 0, *(0,) * 15, *(1,) * 6, 0, 0, 0))
