"""Fast geometry march (`nerf.geometry_march`) against the torch renderer (`render_flat`).

    python -m benchmarks.nerf_geometry --ckpt PT --cameras JSON
        [--view I] [--case W:K[:CROP]] ... [--colour W:K] ... [--no-colour]

For each case (camera scaled to W pixels wide, k x k sub-samples; CROP = 3 keeps the centre
1/3 x 1/3 of the sub-sample rays) both paths get the same rays; the table gives the seconds
of each (the numba one after a warm-up call, so no compile time), the largest and median
|d depth| over rays that both call foreground, the largest |d opacity|, the normal angle
(median, 99th percentile, max, degrees) and the label agreement over rays both label, and
the load average. ``--full W:K`` also times the whole view through
``render_camera(..., outputs=("depth", "opacity", "normal", "labels"))`` (fast path only: the
torch one takes tens of minutes there). ``--colour W:K`` (default 800:1) times the colour of
the whole view: the torch path (`nerf.render.render_camera_torch`, what
``render_camera(..., outputs=("rgb",))`` cost before the kernel composited the colour) against
``render_camera(..., outputs=("rgb",))`` (the kernel, ``march_geometry(..., rgb=True)``) and
the kernel's every map in one march (and the torch path's colour alone, `render_flat`
without normals nor labels), in wall and CPU seconds (`time.process_time`: all
threads), with the largest |d rgb| and the display PSNR (`nerf.metrics.psnr_display`) of each
against the other. Both paths were given only the checkpoint (no ground truth).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

import nerf
from core.cameras import Camera, load_cameras
from nerf.geometry_march import march_geometry
from nerf.metrics import psnr_display
from nerf.render import (
    DEPTH_MIN_OPACITY,
    LABEL_MIN_OPACITY,
    RENDER_THREADS,
    render_camera,
    render_camera_torch,
    render_flat,
)


def _torch_path(field, o, d):
    threads = torch.get_num_threads()
    torch.set_num_threads(RENDER_THREADS)
    try:
        out = render_flat(field, o.reshape(-1, 3), d.reshape(-1, 3))
    finally:
        torch.set_num_threads(threads)
    res = {k: out[k].cpu().numpy() for k in ("depth", "opacity", "normal")}
    if "label_probs" in out:
        ids = out["label_probs"][:, 1:].argmax(-1) + 1
        ids = torch.where(out["opacity"] >= LABEL_MIN_OPACITY, ids, torch.zeros_like(ids))
        res["labels"] = ids.cpu().numpy().astype(np.uint8)
    return res


def compare(field, cam: Camera, width: int, k: int, crop: int) -> dict:
    c = Camera(cam.c2w, width, round(cam.h * width / cam.w), cam.camera_angle_x, cam.name)
    o, d = c.rays(k)
    if crop > 1:
        h, w = o.shape[:2]
        sl = (slice(h // 2 - h // (2 * crop), h // 2 + h // (2 * crop)),
              slice(w // 2 - w // (2 * crop), w // 2 + w // (2 * crop)))
        o, d = o[sl], d[sl]
    o = np.ascontiguousarray(o.reshape(-1, 3))
    d = np.ascontiguousarray(d.reshape(-1, 3))
    march_geometry(field, o[:64], d[:64])  # compile / load the kernel
    t = time.perf_counter()
    fast = march_geometry(field, o, d)
    t_fast = time.perf_counter() - t
    t = time.perf_counter()
    ref = _torch_path(field, o, d)
    t_torch = time.perf_counter() - t
    fg = (ref["opacity"] > DEPTH_MIN_OPACITY) & (fast["opacity"] > DEPTH_MIN_OPACITY)
    dd = np.abs(fast["depth"] - ref["depth"])[fg]
    cos = np.clip((fast["normal"] * ref["normal"]).sum(-1)[fg], -1.0, 1.0)
    ang = np.degrees(np.arccos(cos))
    row = {"rays": o.shape[0], "t_torch": t_torch, "t_fast": t_fast,
           "fg": int(fg.sum()),
           "fg_flip": int(((ref["opacity"] > DEPTH_MIN_OPACITY)
                           != (fast["opacity"] > DEPTH_MIN_OPACITY)).sum()),
           "depth_max": float(dd.max()) if dd.size else 0.0,
           "depth_med": float(np.median(dd)) if dd.size else 0.0,
           "opac_max": float(np.abs(fast["opacity"] - ref["opacity"]).max()),
           "opac_med": float(np.median(np.abs(fast["opacity"] - ref["opacity"]))),
           "ang_med": float(np.median(ang)) if ang.size else 0.0,
           "ang_p99": float(np.percentile(ang, 99)) if ang.size else 0.0,
           "ang_max": float(ang.max()) if ang.size else 0.0}
    if "labels" in ref:
        both = (ref["labels"] > 0) | (fast["labels"] > 0)
        row["label_agree"] = float((ref["labels"] == fast["labels"]).mean())
        row["label_agree_fg"] = float((ref["labels"] == fast["labels"])[both].mean())
    return row


def _timed(fn):
    """fn(), wall seconds, CPU seconds (every thread of the process)."""
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def _torch_rgb(field, cam: Camera, k: int) -> np.ndarray:
    """The torch path's colour alone: `render_flat` without normals nor labels."""
    o, d = cam.rays(k)
    threads = torch.get_num_threads()
    torch.set_num_threads(RENDER_THREADS)
    try:
        return render_flat(field, o.reshape(-1, 3), d.reshape(-1, 3), normals=False,
                           labels=False)["rgb"].numpy()
    finally:
        torch.set_num_threads(threads)


def colour(field, cam: Camera, width: int, k: int) -> dict:
    """The whole view's rgb through the torch path and the kernel (see the docstring)."""
    c = Camera(cam.c2w, width, round(cam.h * width / cam.w), cam.camera_angle_x, cam.name)
    o, d = c.rays(1)
    march_geometry(field, o[:1, :64], d[:1, :64], rgb=True)  # compile / load the kernel
    fast, w_fast, c_fast = _timed(lambda: render_camera(field, c, k, outputs=("rgb",)))
    every, w_all, c_all = _timed(lambda: render_camera(field, c, k))
    ref, w_torch, c_torch = _timed(lambda: render_camera_torch(field, c, k))
    _, w_flat, c_flat = _timed(lambda: _torch_rgb(field, c, k))
    a, b = fast["rgb"], ref["rgb"]
    return {"rays": a.shape[0] * a.shape[1], "w_torch": w_torch, "c_torch": c_torch,
            "w_flat": w_flat, "c_flat": c_flat,
            "w_fast": w_fast, "c_fast": c_fast, "w_all": w_all, "c_all": c_all,
            "rgb_max": float(np.abs(a - b).max()), "rgb_max_all": float(
                np.abs(every["rgb"] - b).max()),
            "psnr_fast_vs_torch": psnr_display(a, b), "psnr_torch_vs_fast": psnr_display(b, a)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ckpt", required=True, help="a NeRF checkpoint (python -m nerf train)")
    ap.add_argument("--cameras", required=True, help="transforms_*.json of its dataset")
    ap.add_argument("--view", type=int, default=0)
    ap.add_argument("--case", action="append", default=None,
                    help="W:K[:CROP], e.g. 100:2, 800:3:3 (default 100:2, 800:1:3)")
    ap.add_argument("--full", action="append", default=[],
                    help="W:K, time the fast path of render_camera on the whole view")
    ap.add_argument("--colour", action="append", default=None,
                    help="W:K, time the whole view's rgb, torch path against the kernel "
                         "(default 800:1)")
    ap.add_argument("--no-colour", action="store_true", help="skip the colour timing")
    a = ap.parse_args(argv)
    field = nerf.load_checkpoint(a.ckpt)
    cam = load_cameras(a.cameras)[a.view]
    print(f"ckpt {a.ckpt}, camera {a.cameras}[{a.view}] ({cam.w}x{cam.h}); grid "
          f"{tuple(field.shape)}, labels {field.has_labels}; both paths get the checkpoint "
          f"only")
    for spec in a.case or ["100:2", "800:1:3"]:
        parts = [int(x) for x in spec.split(":")]
        width, k, crop = parts[0], parts[1], parts[2] if len(parts) > 2 else 1
        r = compare(field, cam, width, k, crop)
        la = os.getloadavg()
        lab = (f" labels agree {r['label_agree']:.5f} (labelled rays {r['label_agree_fg']:.5f})"
               if "label_agree" in r else "")
        speed = r["t_torch"] / r["t_fast"]
        print(f"{width}px k={k} crop 1/{crop * crop}: {r['rays']} rays, torch "
              f"{r['t_torch']:.2f} s, fast {r['t_fast']:.3f} s (x{speed:.0f}); "
              f"fg {r['fg']} (flips {r['fg_flip']}); |d depth| max {r['depth_max']:.2e} med "
              f"{r['depth_med']:.2e}; |d opacity| max {r['opac_max']:.2e} med "
              f"{r['opac_med']:.2e}; normal angle med {r['ang_med']:.2e} p99 "
              f"{r['ang_p99']:.2e} max {r['ang_max']:.2e} deg;{lab}; load {la[0]:.2f} "
              f"{la[1]:.2f} {la[2]:.2f}", flush=True)
    for spec in a.full:
        width, k = (int(x) for x in spec.split(":"))
        c = Camera(cam.c2w, width, round(cam.h * width / cam.w), cam.camera_angle_x, cam.name)
        t = time.perf_counter()
        maps = render_camera(field, c, k, outputs=("depth", "opacity", "normal", "labels"))
        dt = time.perf_counter() - t
        la = os.getloadavg()
        print(f"{width}px k={k} whole view, fast render_camera: {maps['depth'].size} rays in "
              f"{dt:.2f} s; load {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}", flush=True)
    for spec in [] if a.no_colour else a.colour or ["800:1"]:
        width, k = (int(x) for x in spec.split(":"))
        la0 = os.getloadavg()
        r = colour(field, cam, width, k)
        la = os.getloadavg()
        print(f"{width}px k={k} whole view, colour: {r['rays']} rays; torch (every map) "
              f"{r['w_torch']:.2f} s wall / {r['c_torch']:.2f} s CPU, torch rgb alone "
              f"{r['w_flat']:.2f} s / {r['c_flat']:.2f} s CPU; kernel rgb "
              f"{r['w_fast']:.2f} s / {r['c_fast']:.2f} s CPU (x{r['c_torch'] / r['c_fast']:.0f}"
              f" CPU); kernel every map {r['w_all']:.2f} s / {r['c_all']:.2f} s CPU; "
              f"|d rgb| max {r['rgb_max']:.2e} (every map {r['rgb_max_all']:.2e}); display "
              f"PSNR kernel vs torch {r['psnr_fast_vs_torch']:.2f} dB, torch vs kernel "
              f"{r['psnr_torch_vs_fast']:.2f} dB; load before {la0[0]:.2f} {la0[1]:.2f} "
              f"{la0[2]:.2f}, after {la[0]:.2f} {la[1]:.2f} {la[2]:.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
