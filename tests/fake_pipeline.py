"""The pipeline tests' fake backend (closed-form images, no Mitsuba, no training) and tiny
configuration, shared by tests/test_validation_pipeline.py, tests/test_validation_recovery.py
and tests/test_shapes_preset.py."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from core.cameras import Camera, hemisphere_views
from core.scene import Scene
from validation.config import MatrixConfig, config_from_dict


class FakeBackend:
    def __init__(self) -> None:
        self.dataset_builds = 0
        self.nerf_trainings = 0
        self.reference_renders = 0

    def reference(self, scene: Scene):
        return {"scene": scene}

    def set_threads(self, n: int) -> None:
        self.threads = n

    def _paint(self, scene: Scene, camera: Camera) -> dict[str, np.ndarray]:
        h, w = camera.h, camera.w
        yy, xx = np.mgrid[0:h, 0:w]
        mask = np.where(yy < h // 3, 0, np.where(xx < w // 2, 1, 2)).astype(np.float32)
        lz = scene.light.position[2]
        rho = np.where((mask == 1)[..., None], np.asarray(scene.sphere.albedo),
                       np.where((mask == 2)[..., None], np.asarray(scene.plane.albedo), 0.0))
        ramp = (0.2 + 0.6 * xx / w)[..., None] / (1.0 + 0.1 * lz)
        amb = rho * np.asarray(scene.ambient.radiance)
        diff = rho * ramp
        spec = np.where((mask == 1)[..., None], 0.1 * ramp, 0.0) * np.ones(3)
        shadow = np.where(mask > 0, np.where(yy > h // 2, 1.0, 0.5), 0.0)
        return {"ambient": amb, "diffuse": diff, "specular": spec,
                "composite": amb + diff + spec, "shadow": shadow, "mask": mask,
                "depth": np.where(mask > 0, 4.0, 0.0)}

    def reference_render(self, ref, scene: Scene, camera: Camera, k: int,
                         reuse_geometry: bool = True):
        self.reference_renders += 1
        return self._paint(scene, camera)

    def oracle_depth(self, ref, camera: Camera, k: int) -> np.ndarray:
        return np.full((camera.h * k, camera.w * k), 4.0)

    def oracle_normal(self, ref, camera: Camera, k: int) -> np.ndarray:
        return np.broadcast_to(np.array([0.0, 0.0, 1.0]), (camera.h * k, camera.w * k, 3))

    def training_views(self, views: int, seed: int):
        return hemisphere_views(views, seed=seed)

    def visibility(self, model, scene, geometry, camera, k):
        return None

    def relight(self, scene: Scene, camera: Camera, k: int, method: str, geometry,
                prior: str = "shapes"):
        out = self._paint(scene, camera)
        if method == "approx":
            out["shadow"] = out["shadow"] + 0.1
        elif method == "stylized":
            for c in ("ambient", "diffuse", "specular", "composite"):
                out[c] = 0.5 * out[c]
        return out

    def albedo_linear(self, method: str) -> bool:
        return False  # the fake's images are not the contract's shading

    def domain_warnings(self, scene: Scene, method: str) -> list[str]:
        return ["light below the top"] if method == "approx" and \
            scene.light.position[2] < 1.0 else []

    def build_dataset(self, scene: Scene, views: int, res: int, seed: int, out: Path) -> None:
        self.dataset_builds += 1
        out.mkdir(parents=True)
        (out / "transforms_train.json").write_text('{"frames": []}')

    def train_nerf(self, data_dir: Path, out_path: Path, budget_s: float, seed: int, config,
                   snapshots=None):
        self.nerf_trainings += 1
        out_path.write_bytes(b"fake checkpoint " + str(budget_s).encode())
        taken = []
        for b, path in (snapshots or {}).items():  # one step a second, like the curve
            path.write_bytes(b"fake checkpoint " + str(b).encode())
            taken.append({"budget_s": b, "file": path.name, "steps": min(int(b), 10),
                          "seconds": min(b, 2.0), "psnr": 20.0, "budget_hit": b < 2.0})
        return {"steps": 10, "curve": [{"seconds": 1.0, "step": 5, "psnr": 20.0},
                                       {"seconds": 2.0, "step": 10, "psnr": 25.0}],
                **({"snapshots": taken} if taken else {})}

    def load_nerf(self, path: Path):
        return path.read_bytes()

    def render_nerf(self, model, camera: Camera, k: int):
        hk, wk = camera.h * k, camera.w * k
        # the normal is 10 degrees off +z: the fake NeRF's normal error
        t = np.radians(10.0)
        # rgb at pixel centres (h, w, 3), geometry at the sub-samples, like Backend's
        return {"rgb": np.full((camera.h, camera.w, 3), 0.25), "depth": np.full((hk, wk), 4.2),
                "opacity": np.ones((hk, wk)),
                "normal": np.broadcast_to(np.array([np.sin(t), 0.0, np.cos(t)]), (hk, wk, 3))}

    def source_digest(self, packages) -> str:
        return "fake-code"


def fake_config(tmp_path: Path, sweeps: bool = True, steps: int | None = None,
                colours: list[dict] | None = None, **matrix) -> MatrixConfig:
    data = {
        "matrix": {"resolution": 12, "supersample": 2, "views": 2, "grid_cells": 1,
                   "cache_dir": str(tmp_path / "cache"), **matrix},
        "lights": [{"name": "a", "position": [0.0, 2.5, 1.5]},
                   {"name": "b", "position": [2.0, 0.0, 0.8]}],
        "colours": colours or [{"name": "y", "albedo": [0.8, 0.7, 0.05]}],
        "training": {"views": 3, "resolution": 8, "budget_s": 5},
        "speed": {"spp": [1, 4]},
        "sweeps": {"resolution": 10, "elevation_deg": [90.0, 0.0], "distance": [1.5, 20.0],
                   "depth_noise": [0.0, 0.01], "shininess": [20.0], "camera_elevation_deg":
                   [30.0], "resolutions": [8.0], "nerf_budgets_s": [2.0]},
    }
    if not sweeps:
        data["sweeps"] = {"enabled": False}
    if steps is not None:
        data["training"]["steps"] = steps
    return config_from_dict(data)


def _without_timing(out: Path) -> list[dict[str, str]]:
    from validation.evaluate import TIMING_COLUMNS

    with open(out / "metrics.csv") as f:
        return [{k: v for k, v in r.items() if k not in TIMING_COLUMNS}
                for r in csv.DictReader(f)]
