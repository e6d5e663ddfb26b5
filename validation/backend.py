"""The one place the harness touches `reference`, `relight` and `nerf`.

The matrix and the sweeps talk to a `Backend`; `RealBackend` forwards to the three packages
(imported on first use, so reading a config imports neither Mitsuba nor torch). Unit tests
pass a small fake with the same methods. `compile_kernels` is what its ``warm_up`` runs:
`validation.executors.start_warm_up` runs it where the cells will run, ahead of them.

Shapes: a camera of w x h at supersample k has (h*k, w*k) sub-sample geometry maps; every
image that comes back from `reference_render` or `relight` is (h, w[, 3]) float.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from core.cameras import Camera, box_downsample
from core.scene import Scene
from core.source_digest import source_digest as _code_digest

REPO_ROOT = Path(__file__).resolve().parent.parent
CONVERTED_MAX = 16  # converted copies of geometry maps kept, the least recently used dropped
                    # first: a view's maps of two NeRF sources (8), its ones, and each
                    # source's visibility of the current light
# A NeRF's geometry is relit in float64, as the controls (analytic geometry, oracle depth,
# which agree with the reference to 60-180 dB, where float32 shows): one dtype, so a fresh run
# compiles each method's pixel kernel once, not twice (about 18 s of CPU; python -m
# benchmarks.compile). float32 would relight one source's five cases of an 800x800 view at
# k = 3 in 0.33-0.40 s against 0.47-0.49 s (docs/decisions.md).
NERF_DTYPE = np.dtype(np.float64)
WARM_UP_PARTS = ("relight", "metrics", "nerf")  # what `compile_kernels` can compile


class Backend(Protocol):
    def reference(self, scene: Scene) -> Any: ...
    def reference_render(self, ref: Any, scene: Scene, camera: Camera, k: int,
                         reuse_geometry: bool = True) -> dict[str, np.ndarray]: ...
    def oracle_depth(self, ref: Any, camera: Camera, k: int) -> np.ndarray: ...
    def oracle_normal(self, ref: Any, camera: Camera, k: int) -> np.ndarray: ...
    def training_views(self, views: int, seed: int) -> list[np.ndarray]: ...
    def relight(self, scene: Scene, camera: Camera, k: int, method: str,
                geometry: dict[str, np.ndarray] | None, prior: str = "shapes"
                ) -> dict[str, np.ndarray]: ...
    def visibility(self, model: Any, scene: Scene, geometry: dict[str, np.ndarray],
                   camera: Camera, k: int) -> np.ndarray | None: ...
    def domain_warnings(self, scene: Scene, method: str) -> list[str]: ...
    def albedo_linear(self, method: str) -> bool: ...
    def build_dataset(self, scene: Scene, views: int, res: int, seed: int, out: Path
                      ) -> None: ...
    def train_nerf(self, data_dir: Path, out_path: Path, budget_s: float, seed: int,
                   config: dict[str, Any], snapshots: dict[float, Path] | None = None
                   ) -> dict[str, Any]: ...
    def load_nerf(self, path: Path) -> Any: ...
    def render_nerf(self, model: Any, camera: Camera, k: int) -> dict[str, np.ndarray]: ...
    def source_digest(self, packages: tuple[str, ...]) -> str: ...
    # the scene fit (`validation.sources`; only called when [fit] is enabled)
    def has_labels(self, model: Any) -> bool: ...
    def fit_scene(self, checkpoint: Path, data_dir: Path, intensity: tuple[float, ...],
                  views: int) -> dict[str, Any]: ...


def source_digest(packages: tuple[str, ...], root: Path = REPO_ROOT) -> str:
    """`core.source_digest.source_digest` of ``packages`` under ``root``: code is part of what
    produced a cached result, its docstrings and comments are not."""
    return _code_digest([root / pkg for pkg in packages], root)


class RealBackend:
    """Forwards to `reference.renderer`, `relight` and `nerf`."""

    def __init__(self, *, progress: bool = True) -> None:
        self._ref = None
        self.progress = progress  # the NeRF trainer's progress bar
        self._ray_key: tuple | None = None
        self._ray_val: dict[np.dtype, tuple[np.ndarray, np.ndarray]] = {}
        self._conv: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._truth_geo_key: tuple | None = None  # the last view's reference geometry
        self._truth_geo: dict[str, np.ndarray] = {}

    def __getstate__(self) -> dict[str, Any]:  # sent to Dask workers: settings only
        return {"progress": self.progress}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(**state)

    # -- reference -------------------------------------------------------------------------
    def reference(self, scene: Scene):
        """The process's one `ReferenceRenderer` (its kernels compile once), set to
        ``scene``."""
        from reference.renderer import ReferenceRenderer

        if self._ref is None:
            self._ref = ReferenceRenderer(scene)
        else:
            self._ref.set_scene(scene)
        return self._ref

    def set_threads(self, n: int) -> None:
        """Compute threads of this process (numba, Dr.Jit, torch)."""
        import drjit as dr
        import numba
        import torch

        numba.set_num_threads(max(1, min(n, numba.config.NUMBA_NUM_THREADS)))
        dr.set_thread_count(n)
        torch.set_num_threads(n)

    def warm_up(self, methods: tuple[str, ...], parts: tuple[str, ...] = WARM_UP_PARTS,
                resolution: int | None = None) -> None:
        """Import Mitsuba, torch, nerf and relight, and compile (or load from numba's disk
        cache) the kernels of ``parts`` for ``methods`` (`compile_kernels`)."""
        import nerf  # noqa: F401
        import reference.renderer  # noqa: F401

        compile_kernels(list(methods), resolution, tuple(parts))

    def reference_render(self, ref, scene: Scene, camera: Camera, k: int,
                         reuse_geometry: bool = True) -> dict[str, np.ndarray]:
        """Every component. For k > 1 the geometry pass (depth, normal, mask: the
        pixel-centre ray, one sample a pixel) depends on neither the light nor the colours,
        so with ``reuse_geometry`` it is rendered once per view and Mitsuba scene (45 ms at
        800x800) and reused by the view's other cells; k = 1 renders all in one pass."""
        from reference.renderer import GEOMETRY, SHADING

        ref.set_scene(scene)
        if k == 1:
            return ref.render(camera, k=k)
        out = ref.render(camera, k=k, components=SHADING)
        key = (id(ref), ref.builds, camera.name, camera.w, camera.h,
               float(camera.camera_angle_x), camera.c2w.tobytes(), k)
        if self._truth_geo_key != key or not reuse_geometry:
            self._truth_geo_key = key
            self._truth_geo = ref.render(camera, k=k, components=GEOMETRY)
        return {**out, **self._truth_geo}

    def oracle_depth(self, ref, camera: Camera, k: int) -> np.ndarray:
        """(h*k, w*k) Euclidean depth at the sub-samples (a render k times larger)."""
        return np.asarray(ref.render(camera.scaled(k), k=1, components=("depth",))["depth"])

    def oracle_normal(self, ref, camera: Camera, k: int) -> np.ndarray:
        """(h*k, w*k, 3) Mitsuba's world normals at the sub-samples (0 where nothing)."""
        return np.asarray(ref.render(camera.scaled(k), k=1, components=("normal",))["normal"])

    def training_views(self, views: int, seed: int) -> list[np.ndarray]:
        """(4, 4) c2w of every view of the NeRF's dataset (train, val and test)."""
        from reference.dataset import dataset_cameras

        return [c.c2w for cams in dataset_cameras(views, 8, seed).values() for c in cams]

    # -- relight ---------------------------------------------------------------------------
    def _rays(self, camera: Camera, k: int, dtype=np.float64
              ) -> tuple[np.ndarray, np.ndarray]:
        """The camera's centre (3,) and sub-sample ray directions (h*k, w*k, 3), built once
        per camera (every case of a cell), in float64 or another ``dtype`` (a copy, made once
        too): one origin, which `relight` reads for every ray."""
        key = (camera.name, camera.w, camera.h, camera.camera_angle_x, k,
               camera.c2w.tobytes())
        if self._ray_key != key:
            self._ray_key = key
            self._ray_val = {np.dtype(np.float64): (camera.origin, camera.rays(k)[1])}
            self._conv.clear()  # another view: its maps are other arrays
        dt = np.dtype(dtype)
        if dt not in self._ray_val:
            o, d = self._ray_val[np.dtype(np.float64)]
            self._ray_val[dt] = (o.astype(dt), d.astype(dt))
        return self._ray_val[dt]

    def _as(self, a: np.ndarray, dtype: np.dtype) -> np.ndarray:
        """``a`` as C-contiguous ``dtype``, converted once per array object of this view (the
        cases of a cell, and the cells of a view, pass the same geometry maps: a NeRF's
        float32 maps are converted once per view)."""
        a = np.asarray(a)
        if a.dtype == dtype and a.flags.c_contiguous:
            return a
        # the source is kept beside its copy, so its id is not reused while the entry lives
        return self._kept((id(a), a.shape, dtype.str), a,
                          lambda: np.ascontiguousarray(a, dtype=dtype))

    def _ones(self, shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
        """Ones of ``shape`` (the opacity of oracle depth), made once per view."""
        return self._kept(("ones", shape, dtype.str), None, lambda: np.ones(shape, dtype))

    def _kept(self, key: tuple, source: Any, make: Callable[[], np.ndarray]) -> np.ndarray:
        """``make()``, kept under ``key`` (beside ``source``, the array it is made from) for
        this view; the ``CONVERTED_MAX`` most recently used are kept."""
        got = self._conv.pop(key, None)
        if got is None or got[0] is not source:
            while len(self._conv) >= CONVERTED_MAX:
                self._conv.pop(next(iter(self._conv)))  # the least recently used
            got = (source, make())
        self._conv[key] = got  # now the most recently used
        return got[1]

    def relight(self, scene: Scene, camera: Camera, k: int, method: str,
                geometry: dict[str, np.ndarray] | None, prior: str = "shapes"
                ) -> dict[str, np.ndarray]:
        """The relit pixels (h, w[, 3]). ``geometry``: {"depth", "opacity", and for the
        priors that use them "normal", "labels", "visibility"} at sub-samples; a NeRF's maps
        (they come with an opacity) are relit in ``NERF_DTYPE``, analytic geometry and
        oracle depth in float64."""
        import relight

        dt = NERF_DTYPE if geometry is not None and "opacity" in geometry else \
            np.dtype(np.float64)
        o, d = self._rays(camera, k, dt)
        kw: dict[str, Any] = {}
        if prior != "shapes":
            params = inspect.signature(relight.relight).parameters
            if "prior" not in params:
                raise ValueError(f"matrix.priors: this relight has no prior {prior!r} "
                                 f"(only the shapes snap)")
            kw["prior"] = prior
            if prior == "none":  # the source's own normal, labels and transmittance
                for name in ("normal", "labels", "visibility"):
                    if geometry is not None and name in geometry:
                        kw[name] = (geometry[name] if name == "labels" else
                                    self._as(geometry[name], dt))
        if geometry is not None:
            # C-contiguous in the rays' dtype, opacity always given (ones for oracle
            # depth): every depth-based call then has one signature, so relight's compiled
            # kernels are compiled once for oracle and NeRF geometry alike.
            kw["depth"] = self._as(geometry["depth"], dt)
            opa = geometry.get("opacity")
            kw["opacity"] = (self._ones(kw["depth"].shape, dt) if opa is None else
                             self._as(opa, dt))
        out = relight.relight(scene, o, d, method=method, supersample=k, **kw)
        return {c: _to_pixels(np.asarray(v), camera, k) for c, v in out.items()}

    def albedo_linear(self, method: str) -> bool:
        """True if ``method``'s ambient and diffuse are linear in an object's albedo and
        nothing else depends on it (`validation.colour_basis`)."""
        from relight import methods

        return bool(methods.get(method).albedo_linear)

    def domain_warnings(self, scene: Scene, method: str) -> list[str]:
        from relight import methods

        return list(methods.get(method).domain_warnings(scene))

    # -- nerf ------------------------------------------------------------------------------
    def build_dataset(self, scene: Scene, views: int, res: int, seed: int, out: Path) -> None:
        """`reference.dataset.write_dataset` into ``out``, with the last renderer made by
        `reference` (its kernels are already compiled)."""
        from reference.dataset import write_dataset

        write_dataset(scene, out, views=views, res=res, seed=seed, renderer=self._ref)

    def train_nerf(self, data_dir: Path, out_path: Path, budget_s: float, seed: int,
                   config: dict[str, Any], snapshots: dict[float, Path] | None = None
                   ) -> dict[str, Any]:
        """nerf.train; ``config["steps"]`` is the fixed step count, ``budget_s`` a cap (0:
        none), ``snapshots`` {seconds: path} the checkpoints of shorter budgets taken from
        the same run. Passed as ``steps=``/``depth_weight=`` where nerf.train takes them."""
        import nerf

        kw: dict[str, Any] = {}
        params = inspect.signature(nerf.train).parameters
        config = dict(config)
        for name in ("steps", "depth_weight"):
            if name in params and name in config:
                kw[name] = config.pop(name)
        budget = budget_s or None
        if "steps" in config and "steps" not in params:
            # this nerf.train lets the clock drive the schedule whenever a budget is given:
            # the fixed step count alone keeps training reproducible (no cap)
            budget = None
        if snapshots:
            kw["snapshots"] = snapshots
        stats = nerf.train(data_dir, out_path, budget_s=budget, seed=seed, config=config,
                           progress=self.progress, **kw)
        return _jsonable(stats)

    def warm_train(self, data_dir: Path, config: dict[str, Any], seed: int) -> None:
        """Compile (or load from numba's disk cache) the trainer's kernels: `train_nerf` for
        two steps of ``config`` into a temporary folder. Run before the processes that
        train side by side start, so that they load the kernels instead of each compiling
        them (``python -m benchmarks.compile``)."""
        import tempfile

        with tempfile.TemporaryDirectory(prefix="warm-train-") as tmp:
            progress, self.progress = self.progress, False
            try:
                self.train_nerf(data_dir, Path(tmp) / "m.pt", 0, seed, {**config, "steps": 2})
            finally:
                self.progress = progress

    def load_nerf(self, path: Path):
        """The NeRF at ``path`` as relighting reads it: a `relight.geometry.Nerf` (its field
        loaded now, its shadow-ray density grid built once, on first use)."""
        from relight.geometry import Nerf

        nerf = Nerf(Path(path))
        nerf.model()
        return nerf

    def render_nerf(self, model, camera: Camera, k: int) -> dict[str, np.ndarray]:
        """Every prior's maps from one fused density march (`relight.geometry.Nerf.render`:
        ``depth``, ``median_depth``, ``opacity`` (h*k, w*k), ``normal`` (h*k, w*k, 3) and,
        with a label head, ``labels``), and ``rgb`` (h, w, 3): the NeRF's colour with one
        ray a pixel, at pixel centres, as NeRFs are evaluated."""
        out = model.render(camera, k)
        out["rgb"] = model.render(camera, 1, ("rgb",))["rgb"]
        return out

    def visibility(self, model, scene: Scene, geometry: dict[str, np.ndarray],
                   camera: Camera, k: int) -> np.ndarray | None:
        """(h*k, w*k) transmittance from each surface point to the light through the
        field's density grid (`relight.geometry.Nerf.visibility`)."""
        return model.visibility(camera, k, geometry, scene.light.position)

    def source_digest(self, packages: tuple[str, ...]) -> str:
        return source_digest(packages)

    # -- the scene fit -----------------------------------------------------------------------
    def has_labels(self, model) -> bool:
        """True if the loaded NeRF has a label head (the fit needs its object ids)."""
        return bool(model.has_labels)

    def fit_scene(self, checkpoint: Path, data_dir: Path, intensity: tuple[float, ...],
                  views: int) -> dict[str, Any]:
        """`relight.fit.fit_scene` from the NeRF at ``checkpoint`` and its RGBA dataset,
        ``views`` training views, the training light's ``intensity`` given: {"toml": the
        scene file text, "notes": [...], "stats": {...}}, or {"error": one line} where the
        fit refuses the capture."""
        from relight.fit import FitError, NerfMaps, fit_scene

        try:
            res = fit_scene(data_dir, NerfMaps(Path(checkpoint)), intensity=tuple(intensity),
                            max_views=views)
        except FitError as e:
            return {"error": str(e)}
        return {"toml": res.scene.to_toml(), "notes": list(res.notes),
                "stats": _jsonable(res.stats)}


def _to_pixels(img: np.ndarray, camera: Camera, k: int) -> np.ndarray:
    """Accept (h, w[, 3]) or sub-sample (h*k, w*k[, 3]) output; return (h, w[, 3])."""
    if img.shape[:2] == (camera.h, camera.w):
        return img
    if img.shape[:2] == (camera.h * k, camera.w * k):
        return box_downsample(img.astype(np.float64), k)
    raise ValueError(f"relight: output of shape {img.shape} fits neither {camera.h}x"
                     f"{camera.w} nor its {k}x supersampled grid")


def _jsonable(x):
    """Stats from training, made JSON-serialisable (numpy scalars and arrays to lists)."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if hasattr(x, "__dataclass_fields__"):
        from dataclasses import asdict

        return _jsonable(asdict(x))
    if isinstance(x, (str, int, float, bool)) or x is None:
        return x
    return str(x)


def compile_kernels(methods: list[str], resolution: int | None = None,
                    parts: tuple[str, ...] = WARM_UP_PARTS) -> None:
    """Compile (or load from numba's disk cache) what the matrix's cells run, on inputs of
    a few pixels with the argument types the matrix uses; ``parts`` says which of three:
    ``relight``, every method on 8x8 pixels at supersample 2, without and with depth
    (float64 rays, depth and opacity, and with depth in ``NERF_DTYPE`` too: a NeRF's maps);
    ``metrics``, the metrics' kernels (`validation.metrics.compile_kernels`); ``nerf``, where it
    imports, the fused NeRF march with colour and labels and the shadow-ray march, on an
    untrained field. A fresh clone's first cell spent 47 s compiling the last two while the
    NeRFs trained."""
    from core.cameras import look_at
    from relight.methods import get

    if unknown := set(parts) - set(WARM_UP_PARTS):
        raise ValueError(f"parts: unknown {sorted(unknown)}; expected relight, metrics, nerf")
    for m in methods:  # every part refuses an unknown method before it compiles anything
        get(m)
    cam = Camera(look_at((3.0, -2.0, 2.0)), 8, 8)
    o, d = cam.rays(2)
    depth = np.full(o.shape[:2], 4.0)
    if "relight" in parts:
        import relight

        for m in methods:
            relight.relight(Scene(), o, d, method=m, supersample=2)
            for dt in dict.fromkeys((np.dtype(np.float64), NERF_DTYPE)):  # each dtype once
                relight.relight(Scene(), o.astype(dt), d.astype(dt), method=m, supersample=2,
                                depth=depth.astype(dt), opacity=np.ones_like(depth, dtype=dt))
    if "metrics" in parts:
        from validation.metrics import compile_kernels as compile_metric_kernels

        compile_metric_kernels(resolution)
    if "nerf" not in parts:
        return
    try:
        import nerf
        from nerf.bounds import Box
        from nerf.config import NerfConfig
        from nerf.field import RadianceField
        from nerf.visibility import density_grid, transmittance
    except ImportError:
        return
    field = RadianceField(Box((-1.5, -1.5, -0.1), (1.5, 1.5, 1.5)), NerfConfig(), res=16,
                          n_labels=3)
    # as `render_nerf` calls it: the geometry at sub-samples, the colour at pixel centres
    geo = nerf.render_camera(field, cam, k=2, outputs=("depth", "opacity", "normal", "labels"))
    nerf.render_camera(field, cam, k=1, outputs=("rgb",))
    transmittance(density_grid(field), o + d * depth[..., None], np.array([0.0, 2.5, 1.5]),
                  normals=geo["normal"])
