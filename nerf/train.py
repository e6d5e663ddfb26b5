"""Training: random pixel batches, coarse-to-fine grids, a fixed step count or a time budget.

Inputs: the training split's RGBA PNGs (``rgb * alpha`` over black, and the alpha), the label
PNGs when present and ``config.labels`` is on, the depth EXRs only with ``depth_weight`` > 0;
the checkpoint and the stats record which (``inputs``).

Schedule: progress ``p`` is ``step / steps`` with a step count (``steps`` or ``config.steps``;
reproducible; the time budget is then only a cap, ``budget_hit`` says whether it cut the run),
else ``seconds / budget_s``. The grid doubles its resolution as p passes each of
``config.upsample_at``, the learning rates decay exponentially from ``lr`` to ``lr * lr_decay``,
and training stops at p = 1. Rays are sampled up to the transmittance ``config.train_t_stop``
(`nerf.train_march`), as many rays a batch as hold about ``config.batch_samples`` samples.

Loss per batch: MSE of sRGB-encoded clipped colours against the PNG's ``rgb * alpha`` (the
metric's own space), plus, each times its ``*_weight``: MSE of linear radiance, MSE of opacity
against the alpha, the label cross-entropy, the depth loss (`depth_loss`, DS-NeRF style Huber),
sparsity (the per-ray sum of sample opacities), the view-dependent part of the colour
(`nerf.field.RadianceField.view_residual`), the mip-NeRF 360 distortion loss; plus
``tv_density`` and ``tv_features`` x the total variation of the grids over the sampled cells.

A step (`train_step`) runs through `nerf.fused`'s kernels on the CPU (``fused``), else torch's.
The saved field has the density fewer than two training views sample reset (`nerf.carve`:
rendering starts at the box, not at the training near). Snapshots (``snapshots``: {seconds:
path}): the model a run capped at that budget would have saved, so one run gives a whole budget
sweep. With a step count (cap not hit) two runs of one ``seed`` on the same CPU give identical
checkpoints; a time budget follows wall time.
"""

from __future__ import annotations

import copy
import math
import os
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch
from torch import Tensor
from tqdm import tqdm

from nerf.carve import carve_unseen
from nerf.checkpoint import best_device, save_checkpoint
from nerf.config import NerfConfig
from nerf.data import Dataset, load_dataset
from nerf.field import RadianceField
from nerf.metrics import psnr_display
from nerf.render import render_flat, render_rays, render_rays_fused

LABEL_EPS = 1e-6  # floor of the probability in the label cross-entropy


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

    Why 1 on the project's 2-core machine: a training step is many small ops; 2 threads are
    no faster alone, and up to 8x slower while other processes use the cores (OpenMP threads
    wait on each other). Set NERF_THREADS to change.
    """
    if threads is None and os.environ.get("NERF_THREADS"):
        threads = int(os.environ["NERF_THREADS"])
    torch.set_num_threads(max(1, threads or 1))
    return torch.get_num_threads()


def level_res(config: NerfConfig, level: int) -> int:
    """Grid resolution at coarse-to-fine level ``level`` (0 = coarsest)."""
    down = 2 ** (config.coarse_levels - level)
    return int(round((config.res - 1) / down)) + 1


def make_optimizer(field: RadianceField, config: NerfConfig, fused: bool = False):
    """Adam over the field: torch's on every parameter, or (``fused``, CPU) `nerf.fused`'s
    `GridAdam` on the grids (the rows a step sampled) chained with torch's on the heads.
    Groups in order density, features, head, label head, each with its ``base`` lr."""
    grids = [{"params": [field.density], "lr": config.lr_density, "base": config.lr_density},
             {"params": [field.features], "lr": config.lr_features,
              "base": config.lr_features}]
    heads = [{"params": list(field.head.parameters()), "lr": config.lr_head,
              "base": config.lr_head}]
    if field.label_head is not None:
        heads.append({"params": list(field.label_head.parameters()), "lr": config.lr_head,
                      "base": config.lr_head})
    kw = {"fused": True} if field.lo.device.type in ("cpu", "cuda") else {}
    eps = 1e-15 if kw else 1e-8
    if fused:
        from nerf.fused import ChainedOptimizer, GridAdam

        grid = GridAdam(field.density, field.features, (config.lr_density, config.lr_features),
                        betas=(0.9, 0.99), eps=eps)
        return ChainedOptimizer(grid, torch.optim.Adam(heads, betas=(0.9, 0.99), eps=eps,
                                                       **kw))
    return torch.optim.Adam(grids + heads, betas=(0.9, 0.99), eps=eps, **kw)


def train_step(field: RadianceField, opt, pix: dict[str, Tensor], idx: Tensor,
               offset: Tensor, config: NerfConfig, *, labels: bool, depth: bool,
               fused: bool) -> tuple[Tensor, int]:
    """One optimisation step on the pixels ``idx`` [N] of ``pix`` (`_pixels`) with per-ray
    sample offsets ``offset`` [N]: render, the loss of the module docstring, backward, the
    optimizer's step. ``fused``: `nerf.render.render_rays_fused` with ``opt`` from
    `make_optimizer` (fused), else `nerf.render.render_rays`. Returns the loss (a 0-d
    tensor) and the batch's sample count."""
    n_rays = idx.shape[0]
    kw = {"offset": offset, "distortion_loss": config.distortion_weight > 0, "labels": labels,
          "t_stop": config.train_t_stop, "view_residual": config.view_weight > 0,
          "tv": (config.tv_density > 0, config.tv_features > 0)}
    if fused:
        out = render_rays_fused(field, pix["o"][idx], pix["d"][idx],
                                sink=opt.optimizers[0].sink, **kw)
    else:
        out = render_rays(field, pix["o"][idx], pix["d"][idx], **kw)
    loss = torch.mean((srgb_torch(out["rgb"]) - pix["display"][idx]) ** 2)
    if config.linear_weight:
        loss = loss + config.linear_weight * torch.mean((out["rgb"] - pix["rgb"][idx]) ** 2)
    if config.mask_weight:
        loss = loss + config.mask_weight * torch.mean((out["opacity"] - pix["alpha"][idx]) ** 2)
    if labels:
        probs = out["label_probs"]
        p_true = probs.gather(1, pix["labels"][idx, None])[:, 0] / probs.sum(-1).clamp(
            min=LABEL_EPS)
        loss = loss - config.label_weight * torch.log(p_true.clamp(min=LABEL_EPS)).mean()
    if depth:
        loss = loss + config.depth_weight * depth_loss(out["depth"], pix["depth"][idx],
                                                       config.depth_huber)
    if config.distortion_weight:
        loss = loss + config.distortion_weight * out["distortion"].mean()
    if config.tv_density:
        loss = loss + config.tv_density * out["tv_density"]
    if config.tv_features:
        loss = loss + config.tv_features * out["tv_features"]
    if config.view_weight:
        loss = loss + config.view_weight * out["view_residual"].mean()
    if config.sparsity_weight:
        loss = loss + config.sparsity_weight * out["alpha_sum"] / n_rays
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return loss.detach(), out["n_samples"]


def evaluate(field: RadianceField, data: Dataset, n_views: int) -> float:
    """Mean display PSNR over the first ``n_views`` held-out views."""
    split = data.held_out
    scores = []
    for cam, img in list(zip(split.cameras, split.images, strict=True))[:n_views]:
        o, d = cam.rays()
        rgb = render_flat(field, o, d, normals=False, labels=False)["rgb"].cpu().numpy()
        scores.append(psnr_display(rgb.reshape(img.shape), img))
    return float(np.mean(scores))


def _pixels(data: Dataset, device: torch.device, labels: bool,
            depth: bool) -> dict[str, Tensor]:
    """Flat per-pixel training tensors: o, d [P, 3], display, rgb [P, 3], alpha [P] (and
    labels [P] long, depth [P])."""
    split = data.splits["train"]
    os_, ds = zip(*(c.rays() for c in split.cameras), strict=True)
    t = {"o": np.stack(os_), "d": np.stack(ds), "display": split.display,
         "rgb": split.images}
    out = {k: torch.as_tensor(v.reshape(-1, 3), dtype=torch.float32, device=device)
           for k, v in t.items()}
    out["alpha"] = torch.as_tensor(split.alpha.reshape(-1), dtype=torch.float32, device=device)
    if labels:
        out["labels"] = torch.as_tensor(split.labels.reshape(-1).astype(np.int64),
                                        device=device)
    if depth:
        out["depth"] = torch.as_tensor(split.depths.reshape(-1), dtype=torch.float32,
                                       device=device)
    return out


def _settings(config, budget_s, steps, depth_weight) -> NerfConfig:
    config = NerfConfig.from_dict(config)
    over = {k: v for k, v in (("steps", steps), ("depth_weight", depth_weight)) if v is not None}
    if over:
        config = NerfConfig.from_dict(config.to_dict() | over)
    if budget_s is not None and not (isinstance(budget_s, (int, float)) and budget_s > 0
                                     and math.isfinite(budget_s)):
        raise ValueError(f"budget_s: expected a finite number of seconds > 0, got {budget_s!r}")
    if budget_s is None and not config.steps:
        raise ValueError("steps: expected a step count > 0 when there is no time budget "
                         "(budget_s None)")
    return config


def _snapshot_plan(snapshots, steps: int) -> list[tuple[float, Path]]:
    """[(seconds, path)] in increasing seconds; a snapshot asks for a fixed step count."""
    if not snapshots:
        return []
    if not isinstance(snapshots, Mapping):
        raise ValueError(f"snapshots: expected a mapping of seconds to paths, got "
                         f"{type(snapshots).__name__}")
    if not steps:
        raise ValueError("snapshots: expected a fixed step count (steps > 0): without one the "
                         "budget drives the schedule and a shorter budget is another run")
    plan = []
    for b, path in snapshots.items():
        if isinstance(b, bool) or not isinstance(b, (int, float)) or not (
                math.isfinite(b) and b > 0):
            raise ValueError(f"snapshots: expected seconds > 0 as keys, got {b!r}")
        plan.append((float(b), Path(path)))
    return sorted(plan)


def train(data_dir: str | Path, out_path: str | Path, *, budget_s: float | None = 180.0,
          steps: int | None = None, depth_weight: float | None = None, seed: int = 0,
          config: NerfConfig | dict | None = None, progress: bool = True,
          snapshots: Mapping[float, str | Path] | None = None,
          fused: bool | None = None) -> dict:
    """Train on the dataset in ``data_dir`` and write the checkpoint ``out_path``.

    ``steps``: a fixed step count (overrides ``config.steps``; None: the config's, where 0
    means the time budget drives the schedule). ``budget_s``: wall-clock seconds for the
    training loop, the held-out evaluations of the curve excluded; a cap when there is a
    step count (None: no cap). ``depth_weight``: overrides ``config.depth_weight`` (default
    0: no depth supervision). Returns stats: steps, seconds, budget_hit, inputs, final
    held-out PSNR, model size, and ``curve`` (a list of {seconds, step, psnr} on the held-out
    split). ``snapshots`` ({seconds: path}, with a step count): also write, at each of those
    seconds of training, the checkpoint a run capped there would have written (module
    docstring); stats then list them under ``snapshots`` ({budget_s, file, steps, seconds,
    psnr, budget_hit} each).
    """
    config = _settings(config, budget_s, steps, depth_weight)
    plan = _snapshot_plan(snapshots, config.steps)
    threads = set_threads()
    device = best_device()
    fused = device.type == "cpu" if fused is None else bool(fused)
    use_depth = config.depth_weight > 0
    data = load_dataset(data_dir, depth=use_depth, box=config.box, margin=config.margin,
                        near_fraction=config.near_fraction)
    use_labels = bool(config.labels and data.has_labels and config.label_weight > 0)
    n_labels = max(int(data.splits["train"].labels.max()) + 1, 2) if use_labels else 0
    inputs = {"rgba": True, "depth": use_depth, "labels": use_labels}
    torch.manual_seed(seed)
    gen = torch.Generator(device=device).manual_seed(seed)
    pix = _pixels(data, device, use_labels, use_depth)
    n_pix = pix["o"].shape[0]
    field = RadianceField(data.bounds, config, res=level_res(config, 0),
                          n_labels=n_labels).to(device)
    opt = make_optimizer(field, config, fused)
    level, curve, step = 0, [], 0
    next_eval = 1
    bar = tqdm(total=100, disable=not progress, desc="nerf train", unit="%")
    t_start = t_wall = time.perf_counter()
    budget_hit = False

    def prog(seconds: float) -> float:
        if config.steps:
            return min(step / config.steps, 1.0)
        return min(seconds / budget_s, 1.0)

    def stats_of(f: RadianceField, step: int, seconds: float, hit: bool, psnr: float) -> dict:
        return {"steps": step, "steps_planned": config.steps or None, "budget_hit": hit,
                "inputs": inputs, "seconds": round(seconds, 3),
                "wall_seconds": round(time.perf_counter() - t_wall, 3), "psnr": psnr,
                "params": f.n_params(), "res": f.res, "shape": list(f.shape),
                "voxel": f.voxel, "device": str(device), "threads": threads, "seed": seed,
                "budget_s": budget_s, "bounds_source": data.bounds_source,
                "bounds": data.bounds.to_dict(), "n_labels": n_labels,
                "train_views": len(data.splits["train"].cameras),
                "occupied": float(f.occ.float().mean())}

    taken: list[dict] = []
    train_cams = data.splits["train"].cameras
    carved = 0

    def take(b: float, path: Path, step: int, seconds: float) -> None:
        """Save the run capped at ``b`` seconds as it would have ended (module docstring)."""
        snap = copy.deepcopy(field)
        carve_unseen(snap, train_cams)  # and its occupancy updated
        score = round(evaluate(snap, data, config.eval_views), 3)
        snap_curve = [*curve, {"seconds": round(seconds, 3), "step": step, "psnr": score}]
        st = stats_of(snap, step, seconds, True, score) | {"budget_s": b}
        save_checkpoint(path, snap, curve=snap_curve, stats=st, inputs=inputs)
        taken.append({"budget_s": b, "file": path.name, "steps": step,
                      "seconds": round(seconds, 3), "psnr": score, "budget_hit": True})

    p = 0.0
    n_rays = config.batch_rays
    while p < 1.0:
        while level < config.coarse_levels and p >= config.upsample_at[level]:
            level += 1
            field.upsample(level_res(config, level))
            opt = make_optimizer(field, config, fused)
        for g in opt.param_groups:
            g["lr"] = g["base"] * config.lr_decay ** p
        idx = torch.randint(0, n_pix, (n_rays,), generator=gen, device=device)
        offset = torch.rand(n_rays, generator=gen, device=device)
        loss, n_samples = train_step(field, opt, pix, idx, offset, config, labels=use_labels,
                                     depth=use_depth, fused=fused)
        step += 1
        spr = max(n_samples, 1) / n_rays  # samples per ray: size the next batch
        n_rays = int(min(max(config.batch_samples / spr, config.min_batch_rays),
                         config.batch_rays))
        pruning = level > 0 if config.coarse_levels else step >= config.occ_warmup
        if pruning and step % config.occ_every == 0:
            field.update_occupancy()
        seconds = time.perf_counter() - t_start
        p = prog(seconds)
        if config.steps and budget_s is not None and seconds >= budget_s and p < 1.0:
            budget_hit, p = True, 1.0
        elif not config.steps and p >= 1.0:
            budget_hit = True
        while plan and seconds >= plan[0][0] and p < 1.0:  # a run capped here stops now
            t_snap = time.perf_counter()
            take(*plan.pop(0), step, seconds)
            t_start += time.perf_counter() - t_snap  # saving is not training time
        bar.n = int(100 * p)
        bar.set_postfix(loss=f"{loss.item():.2e}", res=field.res, step=step,
                        rays=n_rays, refresh=False)
        bar.update(0)
        if p >= next_eval / config.eval_points or p >= 1.0:
            t_eval = time.perf_counter()
            if p >= 1.0:  # the field as saved: what fewer than two views sample reset
                carved = carve_unseen(field, train_cams)  # and its occupancy updated
            else:
                field.update_occupancy()
            score = evaluate(field, data, config.eval_views)
            curve.append({"seconds": round(seconds, 3), "step": step, "psnr": round(score, 3)})
            t_start += time.perf_counter() - t_eval  # evaluation is not training time
            bar.set_postfix(psnr=f"{score:.2f}", res=field.res, refresh=False)
            while next_eval / config.eval_points <= p:
                next_eval += 1
    bar.close()
    field.update_occupancy()
    stats = stats_of(field, step, seconds, budget_hit, curve[-1]["psnr"]) | {"carved": carved}
    for b, path in plan:  # budgets this run never reached: it ended before them
        save_checkpoint(path, field, curve=curve, stats=stats | {"budget_s": b}, inputs=inputs)
        taken.append({"budget_s": b, "file": path.name, "steps": step,
                      "seconds": round(seconds, 3), "psnr": curve[-1]["psnr"],
                      "budget_hit": budget_hit})
    if taken:
        stats["snapshots"] = taken
    save_checkpoint(out_path, field, curve=curve, stats=stats, inputs=inputs)
    return stats | {"curve": curve}
