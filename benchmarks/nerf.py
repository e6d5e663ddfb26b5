"""NeRF benchmark: held-out PSNR, depth, normal and label accuracy against training time.

    python -m benchmarks.nerf                       # RGBA only, 180 s, the benchmark scene
    python -m benchmarks.nerf --depth-weight 0.1    # the same with depth supervision
    python -m benchmarks.nerf --steps 3000          # a fixed step count (budget = cap)
    python -m benchmarks.nerf --ckpt M.pt           # score an existing checkpoint only
    python -m benchmarks.nerf --sweep               # + grid resolution x feature width sweep
    python -m benchmarks.nerf --compare-step BASE   # training step: this tree vs BASE's

The dataset is ``python -m reference dataset --scene benchmarks/nerf_scene.toml --views 60
--res 100`` (a scene the NeRF was not tuned on), cached under ``.cache/benchmarks/nerf``.
Training reads the RGBA PNGs and the label PNGs (and the depth EXRs only with
``--depth-weight`` > 0). Scores over the test split, against the reference's extras
(``r_<i>.exr``, ``_depth.exr``, ``_normal.exr``, ``_mask.exr``, ``_label.png``):

- PSNR on display values (sRGB-encoded, clipped, data_range 1) against the linear render;
- depth error: median |depth - reference depth| where the reference hits something;
- normal error: mean angle (degrees) between the NeRF normal and the reference normal, over
  the pixels whose pixel-centre ray hits the sphere (id 1) or the plane (id 2), for every
  normal method of `nerf.normals` (``smoothed`` at several blurs); also the median, and the
  mean off silhouettes (each object's mask eroded by ``ERODE`` pixels);
- label accuracy: the fraction of pixels whose rendered id equals the reference's;
- render seconds of one 800 x 800 view (a test camera at 8x; `nerf.render_camera` with its
  default normals, so the numba kernel of `nerf.geometry_march`, colour included).
Times are wall clock on whatever else the machine is doing: quote the load average with them.
``--compare-step BASE_TREE``: the priors recipe's training step here and in another checkout,
side by side (`compare_step`).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import torch
from scipy.ndimage import binary_erosion

import nerf
from core.cameras import load_cameras
from core.imageio import read_exr
from core.scene import load_scene
from nerf.config import PRIORS
from nerf.metrics import depth_error, psnr_display
from nerf.normals import normals_at

ROOT = Path(__file__).resolve().parents[1]

SCENE = ROOT / "benchmarks" / "nerf_scene.toml"
SWEEP = [(res, feat) for res in (96, 160, 224) for feat in (4, 8)]
NORMALS = [("samples", 0.0), ("depth", 0.0), ("smoothed", 0.5), ("smoothed", 1.0),
           ("smoothed", 1.5), ("smoothed", 2.0)]
OBJECTS = {"sphere": 1, "plane": 2}
ERODE = 2  # pixels: "off silhouettes"


def dataset(views: int, res: int) -> Path:
    key = load_scene(SCENE).key
    out = ROOT / ".cache" / "benchmarks" / "nerf" / f"{key}_{views}_{res}_rgba"
    if not (out / "transforms_test.json").is_file():
        subprocess.run([sys.executable, "-m", "reference", "dataset", "--scene", str(SCENE),
                        "--views", str(views), "--res", str(res), "--out", str(out)],
                       check=True, cwd=ROOT)
    return out


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...) angle in degrees between unit vectors (..., 3)."""
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1.0, 1.0)))


def score(ckpt: Path, data_dir: Path, big_render: bool = True) -> dict:
    """Held-out scores of a checkpoint (see the module docstring)."""
    field = nerf.load_checkpoint(ckpt)
    cams = load_cameras(data_dir / "transforms_test.json")
    psnrs, derr, label_ok, label_n = [], [], 0, 0
    nerr = {f"{m}:{b:g}": {o: [] for o in OBJECTS} for m, b in NORMALS}
    for cam in cams:
        stem = data_dir / "test" / cam.name
        maps = nerf.render_camera(field, cam, normal_method="samples")
        psnrs.append(psnr_display(maps["rgb"], read_exr(stem.with_suffix(".exr"))))
        gt_depth = read_exr(stem.parent / f"{cam.name}_depth.exr")
        derr.append(depth_error(maps["depth"], gt_depth))
        gt_n = read_exr(stem.parent / f"{cam.name}_normal.exr")
        mask = np.rint(read_exr(stem.parent / f"{cam.name}_mask.exr"))
        o, d = cam.rays()
        fg = maps["opacity"] > 0.01
        pts = torch.as_tensor((o + maps["depth"][..., None] * d)[fg], dtype=torch.float32)
        for m, b in NORMALS:
            if m == "samples":
                n = maps["normal"]
            else:
                n = np.zeros_like(maps["normal"])
                with torch.no_grad():
                    n[fg] = normals_at(field, pts, m, b).numpy()
            for name, oid in OBJECTS.items():
                sel = (mask == oid) & fg
                inner = binary_erosion(mask == oid, iterations=ERODE)[sel]
                nerr[f"{m}:{b:g}"][name].append((angle_deg(n[sel], gt_n[sel]), inner))
        if "labels" in maps:
            gt_l = iio.imread(stem.parent / f"{cam.name}_label.png")
            label_ok += int(np.sum(maps["labels"] == gt_l))
            label_n += gt_l.size
    render_s = float("nan")
    big = cams[0].scaled(max(1, 800 // cams[0].w))
    if big_render:
        t0 = time.perf_counter()
        nerf.render_camera(field, big)
        render_s = time.perf_counter() - t0
    normals = {}
    for k, per in nerr.items():
        normals[k] = {}
        for o, v in per.items():
            err = np.concatenate([e for e, _ in v])
            inner = np.concatenate([i for _, i in v])
            normals[k][o] = {"mean": float(err.mean()), "median": float(np.median(err)),
                             "inner": float(err[inner].mean())}
    return {"psnr": float(np.mean(psnrs)), "depth": float(np.median(derr)),
            "normals": normals, "labels_acc": label_ok / label_n if label_n else None,
            "render_s": render_s, "render_px": f"{big.w}x{big.h}", "inputs": field.inputs,
            "stats": field.stats}


def report(r: dict) -> None:
    s = r["stats"]
    print(f"\nmodel: res {s['res']} {s['shape']}, {s['params']:,} parameters, bounds from "
          f"{s['bounds_source']}, inputs {r['inputs']}")
    print(f"trained {s['steps']} steps in {s['seconds']:.0f} s (planned "
          f"{s['steps_planned'] or 'by the budget'}, budget {s['budget_s']} s, cap hit: "
          f"{s['budget_hit']}; {s['threads']} threads, {s['device']})")
    if r.get("curve"):
        print("\n| train s | step | held-out (val) PSNR dB |")
        print("|--------:|-----:|----------------------:|")
        for c in r["curve"]:
            print(f"| {c['seconds']:7.1f} | {c['step']:5d} | {c['psnr']:21.2f} |")
    print(f"\ntest PSNR {r['psnr']:.2f} dB, median depth error {r['depth']:.4f} "
          f"({100 * r['depth'] / 4.03:.2f}% of 4.03), label accuracy "
          f"{r['labels_acc'] if r['labels_acc'] is None else round(r['labels_acc'], 4)}, "
          f"render {r['render_px']} {r['render_s']:.2f} s")
    print(f"\nnormal error, degrees: mean / median / mean off silhouettes ({ERODE} px)")
    print("\n| normals | blur (voxels) | sphere | plane |")
    print("|---|--:|--:|--:|")
    for key, v in r["normals"].items():
        m, b = key.split(":")
        cells = [f"{x['mean']:.2f} / {x['median']:.2f} / {x['inner']:.2f}"
                 for x in (v["sphere"], v["plane"])]
        print(f"| {m} | {b} | {cells[0]} | {cells[1]} |")


STEP_SCRIPT = r"""
import importlib, json, sys, time
import torch
from nerf.checkpoint import load_checkpoint
from nerf.config import PRIORS, NerfConfig
from nerf.data import load_dataset

T = importlib.import_module("nerf.train")  # the module (nerf.train is also the function)
ckpt, data_dir, steps, warm, seed = sys.argv[1], sys.argv[2], *map(int, sys.argv[3:6])
threads = T.set_threads()
field = load_checkpoint(ckpt, "cpu").train()
config = field.config = NerfConfig.from_dict(field.config.to_dict() | PRIORS)
data = load_dataset(data_dir, box=config.box, margin=config.margin,
                    near_fraction=config.near_fraction)
labels = bool(config.labels and data.has_labels and config.label_weight > 0
              and field.has_labels)
pix = T._pixels(data, torch.device("cpu"), labels, False)
n_pix = pix["o"].shape[0]
new = hasattr(T, "train_step")
opt = T.make_optimizer(field, config, True) if new else T.make_optimizer(field, config)
gen = torch.Generator().manual_seed(seed)


def old_step(idx, offset):  # the loop body of a nerf/train.py without train_step
    out = T.render_rays(field, pix["o"][idx], pix["d"][idx], offset=offset,
                        distortion_loss=config.distortion_weight > 0, labels=labels,
                        t_stop=config.train_t_stop, view_residual=config.view_weight > 0,
                        tv=(config.tv_density > 0, config.tv_features > 0))
    loss = torch.mean((T.srgb_torch(out["rgb"]) - pix["display"][idx]) ** 2)
    loss = loss + config.linear_weight * torch.mean((out["rgb"] - pix["rgb"][idx]) ** 2)
    loss = loss + config.mask_weight * torch.mean((out["opacity"] - pix["alpha"][idx]) ** 2)
    if labels:
        probs = out["label_probs"]
        p_true = probs.gather(1, pix["labels"][idx, None])[:, 0] / probs.sum(-1).clamp(
            min=T.LABEL_EPS)
        loss = loss - config.label_weight * torch.log(p_true.clamp(min=T.LABEL_EPS)).mean()
    loss = loss + config.distortion_weight * out["distortion"].mean()
    loss = loss + config.tv_density * out["tv_density"]
    loss = loss + config.view_weight * out["view_residual"].mean()
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    return out["n_samples"]


n_rays, times, samples = config.batch_rays, [], []
for i in range(warm + steps):
    t0 = time.perf_counter()
    for g in opt.param_groups:
        g["lr"] = g["base"] * config.lr_decay ** 0.5
    idx = torch.randint(0, n_pix, (n_rays,), generator=gen)
    offset = torch.rand(n_rays, generator=gen)
    if new:
        n_s = T.train_step(field, opt, pix, idx, offset, config, labels=labels, depth=False,
                           fused=True)[1]
    else:
        n_s = old_step(idx, offset)
    n_rays = int(min(max(config.batch_samples / (max(n_s, 1) / n_rays),
                         config.min_batch_rays), config.batch_rays))
    if (i + 1) % config.occ_every == 0:
        field.update_occupancy()
    if i >= warm:
        times.append(time.perf_counter() - t0)
        samples.append(n_s)
print(json.dumps({"times": times, "samples": samples, "threads": threads, "fused": new}))
"""


def compare_step(base: Path, data_dir: Path, ckpt: Path, steps: int, repeats: int,
                 warm: int = 20) -> dict:
    """Per-step seconds of the priors recipe's (`nerf.config.PRIORS`) training step in this
    tree and in ``base`` (e.g. ``git worktree add /tmp/nbase HEAD``): from the checkpoint
    ``ckpt`` (final resolution), each tree's step (march, forward, loss, backward, optimizer,
    the occupancy update every ``occ_every`` steps) runs ``steps`` times after ``warm``, in a
    fresh process per tree and repeat, the trees alternating, one seed (so the same first
    batch). A tree without `nerf.train.train_step` runs `STEP_SCRIPT`'s copy of the loop body
    it had. Returns {tree: {"times": [...], "samples": [...], "median_ms": [per repeat]}}."""
    trees = {"base": Path(base).resolve(), "new": ROOT}
    res = {k: {"times": [], "samples": [], "median_ms": []} for k in trees}
    for _ in range(repeats):
        for name, tree in trees.items():
            env = os.environ | {"PYTHONPATH": str(tree)}
            r = subprocess.run([sys.executable, "-c", STEP_SCRIPT, str(ckpt), str(data_dir),
                                str(steps), str(warm), "0"], cwd=tree, env=env, check=True,
                               stdout=subprocess.PIPE, text=True)
            got = json.loads(r.stdout.strip().splitlines()[-1])
            res[name]["times"] += got["times"]
            res[name]["samples"] += got["samples"]
            res[name]["median_ms"].append(1e3 * float(np.median(got["times"])))
    return res


def report_compare(res: dict, load: tuple[float, float]) -> None:
    print(f"\ntraining step, priors recipe (load average {load[0]:.2f} before, "
          f"{load[1]:.2f} after)")
    print("\n| tree | steps | samples / step | min ms | median ms | median ms per repeat |")
    print("|---|--:|--:|--:|--:|---|")
    stat = {}
    for name, r in res.items():
        t = 1e3 * np.asarray(r["times"])
        stat[name] = (float(t.min()), float(np.median(t)))
        reps = ", ".join(f"{m:.1f}" for m in r["median_ms"])
        print(f"| {name} | {len(t)} | {np.mean(r['samples']):.0f} | {stat[name][0]:.2f} | "
              f"{stat[name][1]:.2f} | {reps} |")
    print(f"\nspeed-up (base / new): min {stat['base'][0] / stat['new'][0]:.2f}x, "
          f"median {stat['base'][1] / stat['new'][1]:.2f}x")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, help="dataset folder (default: the benchmark scene)")
    ap.add_argument("--budget-s", type=float, default=180.0)
    ap.add_argument("--steps", type=int, default=None, help="fixed step count (budget = cap)")
    ap.add_argument("--depth-weight", type=float, default=0.0)
    ap.add_argument("--ckpt", type=Path, help="score this checkpoint instead of training")
    ap.add_argument("--no-render-timing", action="store_true",
                    help="skip the 800 x 800 render timing")
    ap.add_argument("--sweep", action="store_true", help="also sweep grid size x features")
    ap.add_argument("--sweep-budget-s", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=ROOT / ".cache" / "benchmarks" / "nerf")
    ap.add_argument("--compare-step", type=Path, metavar="BASE_TREE",
                    help="time the priors training step here and in BASE_TREE, side by side")
    ap.add_argument("--compare-steps", type=int, default=200, help="timed steps per run")
    ap.add_argument("--compare-repeats", type=int, default=3, help="runs per tree")
    args = ap.parse_args(argv)
    data_dir = args.data or dataset(60, 100)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.compare_step is not None:
        ckpt = args.ckpt
        if ckpt is None:
            ckpt = args.out / "compare_state.pt"
            nerf.train(data_dir, ckpt, budget_s=None, steps=1000, seed=0, progress=False,
                       config=PRIORS)
        load0 = os.getloadavg()[0]
        res = compare_step(args.compare_step, data_dir, ckpt, args.compare_steps,
                           args.compare_repeats)
        print(f"dataset: {data_dir}; state: {ckpt}")
        report_compare(res, (load0, os.getloadavg()[0]))
        return 0
    print(f"dataset: {data_dir}; load average {os.getloadavg()[0]:.2f} at the start")
    ckpt = args.ckpt
    curve = None
    if ckpt is None:
        ckpt = args.out / "main.pt"
        stats = nerf.train(data_dir, ckpt, budget_s=args.budget_s, steps=args.steps,
                           depth_weight=args.depth_weight, seed=0, progress=False)
        curve = stats["curve"]
        print(f"load average {os.getloadavg()[0]:.2f} after training")
    report(score(ckpt, data_dir, not args.no_render_timing) | {"curve": curve})
    if args.sweep:
        print(f"\nsweep, {args.sweep_budget_s:.0f} s each:")
        print("\n| res | features | params | steps | train s | test PSNR dB | depth err |")
        print("|----:|---------:|-------:|------:|--------:|-------------:|----------:|")
        for res, feat in SWEEP:
            path = args.out / f"sweep_{res}_{feat}.pt"
            s = nerf.train(data_dir, path, budget_s=args.sweep_budget_s, seed=0,
                           config={"res": res, "features": feat}, progress=False)
            r = score(path, data_dir, big_render=False)
            print(f"| {res} | {feat} | {s['params']:,} | {s['steps']} | {s['seconds']:.0f} | "
                  f"{r['psnr']:.2f} | {r['depth']:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
