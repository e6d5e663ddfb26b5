"""Training: random pixel batches, coarse-to-fine grids, a wall-clock budget.

Progress is ``p = max(step / config.steps, seconds / budget_s)``; the grid doubles its
resolution when p passes each of ``config.upsample_at``, the learning rates decay
exponentially from ``lr`` to ``lr * lr_decay`` over p, and training stops at p = 1. So a
short budget still runs the whole coarse-to-fine schedule, only with fewer steps.

Loss per batch: MSE of sRGB-encoded clipped colours (the metric's own space) plus
``linear_weight`` x MSE of linear radiance (keeps highlights above 1 honest) plus
``mask_weight`` x MSE of opacity against the foreground mask (depth > 0 in the dataset),
when the training split has masks, plus ``depth_weight`` x the depth-supervision loss
(`depth_loss`: DS-NeRF style Huber between the rendered expected depth and the dataset depth
on foreground rays; the dataset depth is the renders' own depth maps, ``<frame>_depth.exr``,
like the Blender depth maps of the 2022 report; off when the dataset has none; it pins the
plane where it is instead of a thick layer lifted by about one coarse voxel), plus
``sparsity_weight`` x the per-ray sum of sample
opacities (pushes fog in empty space below the occupancy threshold; it saturates on opaque
surfaces, where 1 - exp(-tau) stops growing), plus ``distortion_weight`` x the mip-NeRF 360
distortion loss (per ray, distances in world units), plus ``tv_density`` and
``tv_features`` x the total variation of the grids over the cells the batch sampled (the
plane's colour is smooth, so without these it is happy to be a blotchy fog).

Determinism: weights and batches come from ``seed`` (``torch.manual_seed`` and a seeded
generator). When the step cap binds (``budget_s=None``), two runs with the same seed on the
same CPU give identical checkpoints. When the time budget binds, the number of steps and
the moments of the upsampling follow wall time, so they depend on the machine's load. On
CUDA, ``index_add`` accumulates with atomics and is not bitwise reproducible.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from nerf.checkpoint import best_device, save_checkpoint
from nerf.config import NerfConfig
from nerf.data import Dataset, load_dataset
from nerf.field import RadianceField
from nerf.metrics import psnr_display
from nerf.render import render_flat, render_rays


def srgb_torch(x: Tensor) -> Tensor:
    """Differentiable sRGB encoding of linear values clipped to [0, 1]."""
    x = x.clamp(0.0, 1.0)
    return torch.where(x <= 0.0031308, 12.92 * x,
                       1.055 * x.clamp(min=0.0031308) ** (1.0 / 2.4) - 0.055)


def depth_loss(depth: Tensor, target: Tensor, huber: float) -> Tensor:
    """Mean smooth-L1 loss (Huber / ``huber``: quadratic below ``huber``, slope 1 above) of
    ``depth`` vs ``target`` [N] over the rays with ``target`` > 0 (foreground); 0 when there
    are none. Depths are distances along the unit ray, world units."""
    fg = target > 0
    if not bool(fg.any()):
        return depth.new_zeros(())
    return torch.nn.functional.smooth_l1_loss(depth[fg], target[fg], beta=huber)


def set_threads(threads: int | None = None) -> int:
    """Set torch's CPU threads: ``threads``, else $NERF_THREADS, else 1.

    Why 1 on the project's 2-core machine: a training step is many small ops, and 2 threads
    were no faster (0.29 vs 0.30 s a step, machine quiet) but up to 8x slower while other
    processes used the cores (OpenMP threads wait on each other). Set NERF_THREADS to change.
    """
    if threads is None and os.environ.get("NERF_THREADS"):
        threads = int(os.environ["NERF_THREADS"])
    torch.set_num_threads(max(1, threads or 1))
    return torch.get_num_threads()


def level_res(config: NerfConfig, level: int) -> int:
    """Grid resolution at coarse-to-fine level ``level`` (0 = coarsest)."""
    down = 2 ** (config.coarse_levels - level)
    return int(round((config.res - 1) / down)) + 1


def make_optimizer(field: RadianceField, config: NerfConfig) -> torch.optim.Optimizer:
    groups = [{"params": [field.density], "lr": config.lr_density, "base": config.lr_density},
              {"params": [field.features], "lr": config.lr_features,
               "base": config.lr_features},
              {"params": list(field.head.parameters()), "lr": config.lr_head,
               "base": config.lr_head}]
    kw = {"fused": True} if field.lo.device.type in ("cpu", "cuda") else {}
    return torch.optim.Adam(groups, betas=(0.9, 0.99), eps=1e-15 if kw else 1e-8, **kw)


def evaluate(field: RadianceField, data: Dataset, n_views: int) -> float:
    """Mean display PSNR over the first ``n_views`` held-out views."""
    split = data.held_out
    scores = []
    for cam, img in list(zip(split.cameras, split.images, strict=True))[:n_views]:
        o, d = cam.rays()
        rgb = render_flat(field, o, d, normals=False)["rgb"].cpu().numpy()
        scores.append(psnr_display(rgb.reshape(img.shape), img))
    return float(np.mean(scores))


def _pixels(data: Dataset, device: torch.device) -> dict[str, Tensor]:
    split = data.splits["train"]
    os_, ds = zip(*(c.rays() for c in split.cameras), strict=True)
    t = {"o": np.stack(os_), "d": np.stack(ds), "rgb": split.images}
    out = {k: torch.as_tensor(v.reshape(-1, 3), dtype=torch.float32, device=device)
           for k, v in t.items()}
    if split.masks is not None:
        out["mask"] = torch.as_tensor(split.masks.reshape(-1), dtype=torch.float32,
                                      device=device)
    if split.depths is not None:
        out["depth"] = torch.as_tensor(split.depths.reshape(-1), dtype=torch.float32,
                                       device=device)
    return out


def train(data_dir: str | Path, out_path: str | Path, *, budget_s: float | None = 180.0,
          seed: int = 0, config: NerfConfig | dict | None = None,
          progress: bool = True) -> dict:
    """Train on the dataset in ``data_dir`` and write the checkpoint ``out_path``.

    ``budget_s``: wall-clock seconds for the training loop, the held-out evaluations of the
    curve excluded (None: only ``config.steps``).
    Returns stats: steps, seconds, final held-out PSNR, model size, and ``curve`` (a list
    of {seconds, step, psnr} on the held-out split).
    """
    config = NerfConfig.from_dict(config)
    if budget_s is not None and not (isinstance(budget_s, (int, float)) and budget_s > 0
                                     and math.isfinite(budget_s)):
        raise ValueError(f"budget_s: expected a finite number of seconds > 0, got {budget_s!r}")
    threads = set_threads()
    device = best_device()
    data = load_dataset(data_dir, margin=config.margin, below=config.below)
    torch.manual_seed(seed)
    gen = torch.Generator(device=device).manual_seed(seed)
    pix = _pixels(data, device)
    target_disp = srgb_torch(pix["rgb"])
    n_pix = pix["o"].shape[0]
    field = RadianceField(data.bounds, config, res=level_res(config, 0)).to(device)
    opt = make_optimizer(field, config)
    level, curve, step = 0, [], 0
    next_eval = 1
    bar = tqdm(total=100, disable=not progress, desc="nerf train", unit="%")
    t_start = t_wall = time.perf_counter()

    def prog(seconds: float) -> float:
        p = step / config.steps
        if budget_s is not None:
            p = max(p, seconds / budget_s)
        return min(p, 1.0)

    p = 0.0
    n_rays = config.batch_rays
    while p < 1.0:
        while level < config.coarse_levels and p >= config.upsample_at[level]:
            level += 1
            field.upsample(level_res(config, level))
            opt = make_optimizer(field, config)
        for g in opt.param_groups:
            g["lr"] = g["base"] * config.lr_decay ** p
        idx = torch.randint(0, n_pix, (n_rays,), generator=gen, device=device)
        offset = torch.rand(n_rays, generator=gen, device=device)
        out = render_rays(field, pix["o"][idx], pix["d"][idx], offset=offset,
                          distortion_loss=config.distortion_weight > 0)
        loss = torch.mean((srgb_torch(out["rgb"]) - target_disp[idx]) ** 2)
        if config.linear_weight:
            loss = loss + config.linear_weight * torch.mean((out["rgb"] - pix["rgb"][idx]) ** 2)
        if config.mask_weight and "mask" in pix:
            loss = loss + config.mask_weight * torch.mean((out["opacity"] - pix["mask"][idx]) ** 2)
        if config.depth_weight and "depth" in pix:
            loss = loss + config.depth_weight * depth_loss(out["depth"], pix["depth"][idx],
                                                           config.depth_huber)
        if config.distortion_weight:
            loss = loss + config.distortion_weight * out["distortion"].mean()
        if config.tv_density:
            loss = loss + config.tv_density * out["tv_density"]
        if config.tv_features:
            loss = loss + config.tv_features * out["tv_features"]
        if config.sparsity_weight:
            loss = loss + config.sparsity_weight * out["alpha_sum"] / n_rays
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        step += 1
        spr = max(out["n_samples"], 1) / n_rays  # samples per ray: size the next batch
        n_rays = int(min(max(config.batch_samples / spr, config.min_batch_rays),
                         config.batch_rays))
        pruning = level > 0 if config.coarse_levels else step >= config.occ_warmup
        if pruning and step % config.occ_every == 0:
            field.update_occupancy()
        seconds = time.perf_counter() - t_start
        p = prog(seconds)
        bar.n = int(100 * p)
        bar.set_postfix(loss=f"{loss.item():.2e}", res=field.res, step=step,
                        rays=n_rays, refresh=False)
        bar.update(0)
        if p >= next_eval / config.eval_points or p >= 1.0:
            t_eval = time.perf_counter()
            field.update_occupancy()
            score = evaluate(field, data, config.eval_views)
            curve.append({"seconds": round(seconds, 3), "step": step, "psnr": round(score, 3)})
            t_start += time.perf_counter() - t_eval  # evaluation is not training time
            bar.set_postfix(psnr=f"{score:.2f}", res=field.res, refresh=False)
            while next_eval / config.eval_points <= p:
                next_eval += 1
    bar.close()
    field.update_occupancy()
    stats = {"steps": step, "seconds": round(seconds, 3),
             "wall_seconds": round(time.perf_counter() - t_wall, 3), "psnr": curve[-1]["psnr"],
             "params": field.n_params(), "res": field.res, "shape": list(field.shape),
             "voxel": field.voxel, "device": str(device), "threads": threads, "seed": seed,
             "budget_s": budget_s, "bounds_source": data.bounds_source,
             "train_views": len(data.splits["train"].cameras),
             "occupied": float(field.occ.float().mean())}
    save_checkpoint(out_path, field, curve=curve, stats=stats)
    return stats | {"curve": curve}
