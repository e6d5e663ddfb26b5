"""Training and model configuration: one frozen, validated dataclass.

The defaults are the model the sphere-on-a-plane scene needs (evidence:
``python -m benchmarks.nerf --sweep``): dense density and feature grids of ``res`` = 96
points along the longest box side (voxel 0.087 on the 8.2-wide cube the cameras give),
``features`` = 4 channels, a one-hidden-layer colour head that also sees the view direction
(the Phong lobe is the scene's only view-dependent part), and a label head. Bigger grids
score worse on held-out views for the same seconds: the images do not constrain more voxels.

Inputs: the RGBA PNGs (colour, alpha), label PNGs when present; depth maps if ``depth_weight`` > 0.

Three generic priors, on by default (`PRIORS`; `PLAIN` turns them off, ``--config
nerf/plain.toml``), nothing in them about the scene's shapes (evidence: ``python -m
benchmarks.nerf_relight``, prior ``none``, tuned on ``benchmarks/nerf_scene.toml`` only):

- ``train_t_stop`` = 1e-4: samples behind the point where a ray's transmittance falls below
  it are dropped before the differentiable pass (`nerf.train_march`), so a step's sample
  budget buys rays near the surfaces;
- ``view_weight`` = 0.03: an L1 penalty on the view-dependent part of the colour, so that the
  colour head cannot hide the parallax of a uniform plane at the wrong height;
- ``tv_density`` = 1e-4: the total variation of the raw density where the batch samples, a
  minimal-surface prior against the bumps a textureless plane leaves.

A torch step with them does 3x the work; `nerf.fused`'s CPU step takes a third of its time
(``python -m benchmarks.nerf --compare-step BASE_TREE``): affordable by default.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from core.fields import boolean, integer, number

# The three priors of the module docstring: the defaults (``nerf/priors.toml`` names them
# explicitly); `PLAIN` (``--config nerf/plain.toml``) is the recipe without them.
PRIORS = {"train_t_stop": 1e-4, "view_weight": 0.03, "tv_density": 1e-4}
PLAIN = {"train_t_stop": 0.0, "view_weight": 0.0, "tv_density": 0.0}


class ConfigError(ValueError):
    """Invalid configuration; the message names the field and what was expected."""


@dataclass(frozen=True)
class NerfConfig:
    res: int = 96                   # grid points along the longest side of the box (final stage)
    features: int = 4               # feature channels per grid point
    hidden: int = 64                # width of the colour head's hidden layer
    sh_degree: int = 3              # view-direction encoding: real SH up to this degree (<= 3)
    coarse_levels: int = 2          # start at res / 2**coarse_levels, double at upsample_at
    upsample_at: tuple[float, ...] = (0.12, 0.35)  # training progress of each doubling
    steps: int = 0                  # fixed step count: the schedule runs over it (reproducible;
                                    # the time budget is then only a cap); 0: the time budget
                                    # drives the schedule
    batch_samples: int = 8192       # samples per step: the ray batch adapts to keep this
    batch_rays: int = 4096          # most rays per step (and the first batch)
    min_batch_rays: int = 256
    lr_density: float = 0.3
    lr_features: float = 0.1
    lr_head: float = 3e-3
    lr_decay: float = 0.1           # final lr = lr * lr_decay (exponential in progress)
    step_ratio: float = 0.5         # ray-marching step in voxels
    alpha_init: float = 1e-6        # opacity of one step at initialisation
    occ_threshold: float = 1e-3     # a cell is occupied if its max one-step alpha exceeds this
    occ_every: int = 16             # steps between occupancy updates
    occ_warmup: int = 200           # without coarse levels: no pruning before this step
                                    # (with them, pruning starts at the first upsampling)
    weight_threshold: float = 1e-5  # samples lighter than this get no colour evaluation
    train_t_stop: float = 1e-4      # training: drop samples behind a transmittance this low
                                    # (0: march whole rays; module doc)
    mask_weight: float = 0.1        # weight of the opacity-vs-PNG-alpha loss (the alpha a
                                    # capture gives: Blender's coverage)
    depth_weight: float = 0.0       # opt in: weight of the depth-supervision loss (DS-NeRF
                                    # style): Huber of rendered vs dataset depth on foreground
                                    # rays, from ``<frame>_depth.exr`` (the renders' own depth)
    labels: bool = True             # train the label head when the dataset has label PNGs
    label_weight: float = 0.05      # weight of the label cross-entropy
    label_hidden: int = 32          # width of the label head's hidden layer
    depth_huber: float = 0.02       # Huber transition (world units): L2 below, L1 above
    distortion_weight: float = 0.01 # weight of the mip-NeRF 360 distortion loss
    tv_density: float = 1e-4        # weight of the raw density TV (sampled cells): a
                                    # smoothness prior (module doc)
    tv_features: float = 0.0        # weight of the features TV (sampled cells)
    sparsity_weight: float = 0.0    # weight of the per-ray sum of sample opacities
    view_weight: float = 0.03       # weight of the per-ray composited |colour - its view-
                                    # independent part| (L1: view dependence only where needed)
    linear_weight: float = 0.1      # weight of the linear-radiance MSE beside the display one
    margin: float = 0.02            # camera box: half side = largest camera distance x (1 + margin)
    box: tuple[float, ...] = ()     # a configured box (lo x y z, hi x y z) instead of the cameras'
    near_fraction: float = 0.5      # samples start at this x the smallest camera distance
    eval_views: int = 3             # held-out views scored for the training curve
    eval_points: int = 10           # points on the training curve

    def __post_init__(self) -> None:
        ints = {"res": 16, "features": 1, "hidden": 1, "steps": 0, "batch_rays": 1,
                "label_hidden": 1,
                "batch_samples": 1, "min_batch_rays": 1,
                "occ_every": 1, "occ_warmup": 0, "eval_views": 1, "eval_points": 1}
        for name, lo in ints.items():
            integer(f"config.{name}", getattr(self, name), lo=lo, error=ConfigError)
        for name, lo, hi in (("sh_degree", 0, 3), ("coarse_levels", 0, 4)):
            integer(f"config.{name}", getattr(self, name), lo=lo, hi=hi, error=ConfigError)
        positive = ("lr_density", "lr_features", "lr_head", "lr_decay", "step_ratio", "alpha_init",
                    "occ_threshold", "margin", "depth_huber")
        for name in positive:
            number(f"config.{name}", getattr(self, name), lo=0.0, lo_open=True,
                   error=ConfigError)
        for name in ("weight_threshold", "train_t_stop", "mask_weight", "depth_weight",
                     "linear_weight", "sparsity_weight", "view_weight", "tv_density",
                     "tv_features", "distortion_weight", "label_weight", "near_fraction"):
            number(f"config.{name}", getattr(self, name), lo=0.0, error=ConfigError)
        if self.train_t_stop >= 1:
            raise ConfigError(f"config.train_t_stop: expected a number in [0, 1), got "
                              f"{self.train_t_stop!r}")
        if self.alpha_init >= 1:
            raise ConfigError(f"config.alpha_init: expected a number in (0, 1), got "
                              f"{self.alpha_init!r}")
        boolean("config.labels", self.labels, error=ConfigError)
        try:
            box = tuple(float(x) for x in self.box)
        except (TypeError, ValueError):
            box = None
        if box is None or len(box) not in (0, 6) or not all(map(math.isfinite, box)) or (
                box and any(h <= lo for lo, h in zip(box[:3], box[3:], strict=True))):
            raise ConfigError(f"config.box: expected [] (from the cameras) or 6 finite numbers "
                              f"lo x, y, z < hi x, y, z, got {self.box!r}")
        object.__setattr__(self, "box", box)
        ups = tuple(float(x) for x in self.upsample_at)
        if len(ups) != self.coarse_levels or any(not 0 <= x < 1 for x in ups) or list(
                ups) != sorted(ups):
            raise ConfigError(f"config.upsample_at: expected {self.coarse_levels} increasing "
                              f"numbers in [0, 1) (one per coarse level), got {self.upsample_at!r}")
        object.__setattr__(self, "upsample_at", ups)
        if self.res >> self.coarse_levels < 8:
            raise ConfigError(f"config.res: {self.res} is too small for {self.coarse_levels} "
                              f"coarse levels; expected res / 2**coarse_levels >= 8")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> NerfConfig:
        """Build from a (partial) mapping; unknown keys are errors naming them."""
        if data is None:
            return cls()
        if isinstance(data, NerfConfig):
            return data
        if not isinstance(data, dict):
            raise ConfigError(f"config: expected a mapping, got {type(data).__name__}")
        allowed = {f.name for f in fields(cls)}
        for k in data:
            if k not in allowed:
                raise ConfigError(f"config.{k}: unknown key; expected one of "
                                  f"{', '.join(sorted(allowed))}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["upsample_at"] = list(self.upsample_at)
        d["box"] = list(self.box)
        return d
