"""Per-view geometry at the sub-samples, computed once per (view, source) and shared.

Sources: ``oracle`` (Mitsuba's depth: a render k times larger), ``nerf`` and ``nerf+depth``
(the NeRF's depth, opacity, normal, labels and its own colour) and the truth's geometry
(Mitsuba depth and normals, for the geometry errors). Each is saved as one npz under the run's
work folder, built under a per-file lock (`validation.store.locked`), so workers that need the
same view build it once and the others read it; the last view's maps stay in memory.

Geometry errors of a source against the truth, over the foreground (truth hit and source
opacity > 0.5): mean normal angle (degrees), mean |depth error| (world units) and mean
relative depth error.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from core.cameras import Camera
from validation.backend import Backend
from validation.store import load_npz, locked, save_npz

FOREGROUND_OPACITY = 0.5


def geometry_errors(truth_depth: np.ndarray, truth_normal: np.ndarray | None,
                    depth: np.ndarray, opacity: np.ndarray | None,
                    normal: np.ndarray | None) -> dict[str, float]:
    """{"normal_deg", "depth_abs", "depth_rel", "foreground"}; maps (H, W) and (H, W, 3)."""
    fg = truth_depth > 0
    if opacity is not None:
        fg &= opacity > FOREGROUND_OPACITY
    n = int(fg.sum())
    out = {"foreground": float(n) / fg.size, "normal_deg": math.nan,
           "depth_abs": math.nan, "depth_rel": math.nan}
    if n == 0:
        return out
    err = np.abs(depth[fg].astype(np.float64) - truth_depth[fg])
    out["depth_abs"] = float(err.mean())
    out["depth_rel"] = float((err / truth_depth[fg]).mean())
    if normal is not None and truth_normal is not None:
        a = normal[fg].astype(np.float64)
        b = truth_normal[fg].astype(np.float64)
        a /= np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-12)
        b /= np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-12)
        cos = np.clip((a * b).sum(-1), -1.0, 1.0)
        out["normal_deg"] = float(np.degrees(np.arccos(cos)).mean())
    return out


class Geometry:
    """``Geometry(backend, ref, models, folder, run_key).maps(camera, k, source)``.

    ``models``: {source: loaded NeRF} for ``nerf``, ``nerf+depth`` and ``budget=<s>``.
    """

    def __init__(self, backend: Backend, ref: Any, models: dict[str, Any], folder: Path,
                 run_key: str) -> None:
        self.backend, self.ref, self.models = backend, ref, models
        self.folder, self.run_key = Path(folder), run_key
        self._mem: dict[tuple, dict[str, np.ndarray]] = {}

    def _key(self, camera: Camera, k: int, source: str) -> tuple:
        return (camera.name, camera.w, camera.h, k, source)

    def maps(self, camera: Camera, k: int, source: str) -> dict[str, np.ndarray]:
        """The source's maps: ``depth`` (h*k, w*k) and, for a NeRF, ``opacity``, ``normal``
        (h*k, w*k, 3), ``labels`` if any, ``rgb`` (h, w, 3) pixels, ``seconds`` () and its
        geometry errors ``err_*`` (); ``truth``: ``depth`` and ``normal``."""
        key = self._key(camera, k, source)
        if key in self._mem:
            return self._mem[key]
        if self._mem and next(iter(self._mem))[:4] != key[:4]:
            self._mem.clear()  # another view: drop the last one's maps
        tag = source.replace("+", "_").replace("=", "")
        path = self.folder / f"{camera.name}_{camera.w}x{camera.h}_k{k}_{tag}.npz"
        maps = load_npz(path, self.run_key)
        if maps is None:
            with locked(self.folder / ".locks" / f".{path.stem}.lock"):
                maps = load_npz(path, self.run_key)
                if maps is None:
                    maps = self._compute(camera, k, source)
                    save_npz(path, self.run_key, **maps)
        self._mem[key] = maps
        return maps

    def _compute(self, camera: Camera, k: int, source: str) -> dict[str, np.ndarray]:
        t0, c0 = time.perf_counter(), time.process_time()
        if source == "truth":
            return {"depth": np.asarray(self.backend.oracle_depth(self.ref, camera, k),
                                        np.float32),
                    "normal": np.asarray(self.backend.oracle_normal(self.ref, camera, k),
                                         np.float32)}
        if source == "oracle":
            d = np.asarray(self.backend.oracle_depth(self.ref, camera, k), np.float32)
            return {"depth": d, "seconds": np.array(time.perf_counter() - t0),
                    "cpu_seconds": np.array(time.process_time() - c0)}
        out = self.backend.render_nerf(self.models[source], camera, k)
        sec, cpu = time.perf_counter() - t0, time.process_time() - c0
        maps = {n: np.asarray(out[n], np.float32) for n in ("depth", "median_depth", "opacity")
                if n in out}
        if "normal" in out:
            maps["normal"] = np.asarray(out["normal"], np.float32)
        if "labels" in out:
            maps["labels"] = np.asarray(out["labels"], np.uint8)
        # the NeRF's own colour at pixel centres, one ray a pixel (images, novel-view PSNR)
        maps["rgb"] = np.asarray(out["rgb"], np.float32)
        maps["seconds"] = np.array(sec)
        maps["cpu_seconds"] = np.array(cpu)
        truth = self.maps(camera, k, "truth")
        errs = geometry_errors(truth["depth"], truth["normal"], maps["depth"],
                               maps["opacity"], maps.get("normal"))
        maps.update({f"err_{n}": np.array(v) for n, v in errs.items()})
        return maps


def noisy(depth: np.ndarray, sigma: float) -> np.ndarray:
    """Depth plus N(0, sigma^2) (seeded, 1234) where something was hit, (H, W) float64;
    ``depth`` itself, unconverted, for sigma 0 (the backend converts a view's map once for
    all its cells, which a fresh float64 copy per case would defeat)."""
    if not sigma:
        return depth
    depth = np.asarray(depth, np.float64)
    rng = np.random.default_rng(1234)
    return np.where(depth > 0, np.maximum(depth + rng.normal(0.0, sigma, depth.shape), 1e-6),
                    0.0)
