"""The one place the harness touches `reference`, `relight` and `nerf`.

The matrix and the sweeps talk to a `Backend`; `RealBackend` forwards to the three packages
(imported on first use, so reading a config imports neither Mitsuba nor torch). Unit tests
pass a small fake with the same methods.

Shapes: a camera of w x h at supersample k has (h*k, w*k) sub-sample geometry maps; every
image that comes back from `reference_render` or `relight` is (h, w[, 3]) float.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from core.cameras import Camera, box_downsample
from core.scene import Scene

REPO_ROOT = Path(__file__).resolve().parent.parent


class Backend(Protocol):
    def reference(self, scene: Scene) -> Any: ...
    def reference_render(self, ref: Any, scene: Scene, camera: Camera, k: int
                         ) -> dict[str, np.ndarray]: ...
    def oracle_depth(self, ref: Any, camera: Camera, k: int) -> np.ndarray: ...
    def relight(self, scene: Scene, camera: Camera, k: int, method: str,
                geometry: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]: ...
    def domain_warnings(self, scene: Scene, method: str) -> list[str]: ...
    def build_dataset(self, scene: Scene, views: int, res: int, seed: int, out: Path
                      ) -> None: ...
    def train_nerf(self, data_dir: Path, out_path: Path, budget_s: float, seed: int,
                   config: dict[str, Any]) -> dict[str, Any]: ...
    def load_nerf(self, path: Path) -> Any: ...
    def render_nerf(self, model: Any, camera: Camera, k: int) -> dict[str, np.ndarray]: ...
    def source_digest(self, packages: tuple[str, ...]) -> str: ...


def source_digest(packages: tuple[str, ...], root: Path = REPO_ROOT) -> str:
    """sha256 (16 hex) of every ``*.py`` file of ``packages`` under ``root``: code is part of
    what produced a cached result."""
    h = hashlib.sha256()
    for pkg in packages:
        for p in sorted((root / pkg).rglob("*.py")):
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()[:16]


class RealBackend:
    """Forwards to `reference.renderer`, `relight` and `nerf`."""

    def __init__(self, *, progress: bool = True) -> None:
        self._ref = None
        self.progress = progress  # the NeRF trainer's progress bar

    # -- reference -------------------------------------------------------------------------
    def reference(self, scene: Scene):
        from reference.renderer import ReferenceRenderer

        self._ref = ReferenceRenderer(scene)
        return self._ref

    def reference_render(self, ref, scene: Scene, camera: Camera, k: int
                         ) -> dict[str, np.ndarray]:
        ref.set_scene(scene)
        return ref.render(camera, k=k)

    def oracle_depth(self, ref, camera: Camera, k: int) -> np.ndarray:
        """(h*k, w*k) Euclidean depth at the sub-samples (a render k times larger)."""
        return np.asarray(ref.render(camera.scaled(k), k=1, components=("depth",))["depth"])

    # -- relight ---------------------------------------------------------------------------
    def relight(self, scene: Scene, camera: Camera, k: int, method: str,
                geometry: dict[str, np.ndarray] | None) -> dict[str, np.ndarray]:
        import relight

        o, d = camera.rays(k)
        kw: dict[str, Any] = {}
        if geometry is not None:
            # float64 and C-contiguous like the rays, opacity always given (ones for oracle
            # depth): every depth-based call then has one signature, so relight's compiled
            # kernels are compiled once for oracle and NeRF geometry alike.
            kw["depth"] = np.ascontiguousarray(geometry["depth"], dtype=np.float64)
            opa = geometry.get("opacity")
            kw["opacity"] = (np.ones_like(kw["depth"]) if opa is None else
                             np.ascontiguousarray(opa, dtype=np.float64))
        out = relight.relight(scene, o, d, method=method, supersample=k, **kw)
        return {c: _to_pixels(np.asarray(v), camera, k) for c, v in out.items()}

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
                   config: dict[str, Any]) -> dict[str, Any]:
        import nerf

        return _jsonable(nerf.train(data_dir, out_path, budget_s=budget_s or None, seed=seed,
                                    config=config, progress=self.progress))

    def load_nerf(self, path: Path):
        import nerf

        return nerf.load_checkpoint(path)

    def render_nerf(self, model, camera: Camera, k: int) -> dict[str, np.ndarray]:
        """{"rgb": (h*k, w*k, 3), "depth": (h*k, w*k), "opacity": (h*k, w*k)} numpy."""
        import nerf

        out = nerf.render_camera(model, camera, k=k)
        return {n: _numpy(v) for n, v in out.items()}

    def source_digest(self, packages: tuple[str, ...]) -> str:
        return source_digest(packages)


def _numpy(v) -> np.ndarray:
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.asarray(v)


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
