"""The DESIGN.md shading model as a differentiable closed form (torch, float64).

For a hit x with normal n, view direction v, albedo rho, light p_L of intensity I, ambient A:
E = I max(0, n.l) / d^2 V, composite = rho A + rho / pi E + [sphere] k_s (N + 2) / (2 pi)
max(0, r.v)^N E, with r = 2 (n.l) n - l. Plane points are shadowed by the sphere: V is the
logistic of (distance from the sphere's centre to the segment x -> p_L, minus the radius) over
a width ``tau`` (about the pixel's footprint), so the shadow's edge has a gradient and
approximates a box-filtered edge. Sphere points are never occluded (a convex shape).

`SubSamples` is the fitted geometry at k x k sub-samples of each pixel; `shade` returns the
box-averaged (P, 3) radiance for a parameter dict of tensors. `Pixels` holds groups of pixels
with their own k (the sphere's highlight needs sub-samples, the Lambertian plane does not)
and shades them all, in group order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from core.cameras import Camera, camera_directions
from relight.intersect import first_hit_np

DT = torch.float64


@dataclass(frozen=True)
class SubSamples:
    """Geometry at K = k*k sub-samples of P pixels: ``x``, ``n``, ``v`` (P, K, 3) tensors,
    ``sphere``/``plane`` (P, K) float 0/1 (what each sub-sample hits), ``tau`` (P, K)."""

    x: torch.Tensor
    n: torch.Tensor
    v: torch.Tensor
    sphere: torch.Tensor
    plane: torch.Tensor
    tau: torch.Tensor

    def take(self, idx) -> SubSamples:
        return SubSamples(*(getattr(self, f)[idx] for f in
                            ("x", "n", "v", "sphere", "plane", "tau")))


def subsample_geometry(cameras: list[Camera], view: np.ndarray, pix: np.ndarray, k: int,
                       centre, radius: float, height: float, extent: float) -> SubSamples:
    """Intersect the k x k sub-sample rays of pixels ``pix`` (P, 2) (column, row) of views
    ``view`` (P,) with the fitted sphere and plane."""
    p = len(view)
    o = np.empty((p, k * k, 3))
    d = np.empty((p, k * k, 3))
    sub = np.arange(k)
    for vi in np.unique(view):
        cam = cameras[vi]
        sel = np.flatnonzero(view == vi)
        dirs = camera_directions(cam.w * k, cam.h * k, cam.camera_angle_x)  # (hk, wk, 3)
        cols = pix[sel, 0, None] * k + sub[None, :]  # (S, k)
        rows = pix[sel, 1, None] * k + sub[None, :]
        dc = dirs[rows[:, :, None], cols[:, None, :]].reshape(len(sel), k * k, 3)
        dw = dc @ cam.c2w[:3, :3].T
        d[sel] = dw / np.linalg.norm(dw, axis=-1, keepdims=True)
        o[sel] = cam.origin
    t, lab = first_hit_np(o, d, centre, radius, height, extent)
    t = np.where(np.isfinite(t), t, 0.0)
    x = o + t[..., None] * d
    c = np.asarray(centre, np.float64)
    ns = (x - c) / radius
    n = np.where((lab == 1)[..., None], ns, np.array([0.0, 0.0, 1.0]))
    foot = t / cameras[0].focal / k

    def tt(a):
        return torch.as_tensor(a, dtype=DT)
    return SubSamples(tt(x), tt(n), tt(-d), tt(lab == 1), tt(lab == 2),
                      tt(np.maximum(foot, 1e-4) * 0.5))


def visibility(x: torch.Tensor, light: torch.Tensor, centre: torch.Tensor, radius: float,
               tau: torch.Tensor, hard: bool = False) -> torch.Tensor:
    """(...) soft (or hard) visibility of ``light`` from points x (..., 3) past the sphere."""
    seg = light - x
    s = ((centre - x) * seg).sum(-1) / (seg * seg).sum(-1).clamp(min=1e-12)
    q = x + s.clamp(0.0, 1.0)[..., None] * seg
    gap = (centre - q).norm(dim=-1) - radius
    return (gap > 0).to(x.dtype) if hard else torch.sigmoid(gap / tau)


def shade(g: SubSamples, prm: dict[str, torch.Tensor], intensity: torch.Tensor,
          centre: torch.Tensor, radius: float, *, components: bool = False,
          hard: bool = False):
    """(P, 3) box-averaged composite (with ``components``: a dict of ambient, diffuse,
    specular, each (P, 3), and ``lit`` (P,) the mean of V max(0, n.l) > 0)."""
    lvec = prm["light"] - g.x
    d2 = (lvec * lvec).sum(-1)
    lhat = lvec / d2.sqrt()[..., None]
    ndl = (g.n * lhat).sum(-1)
    vis = torch.where(g.plane > 0, visibility(g.x, prm["light"], centre, radius, g.tau, hard),
                      torch.ones_like(ndl))
    geo = ndl.clamp(min=0.0) / d2 * vis  # (P, K)
    e = geo[..., None] * intensity  # (P, K, 3)
    rho = g.sphere[..., None] * prm["rho_sphere"] + g.plane[..., None] * prm["rho_plane"]
    amb = rho * prm["ambient"]
    dif = rho / math.pi * e
    r = 2.0 * ndl[..., None] * g.n - lhat
    rv = (r * g.v).sum(-1).clamp(min=1e-12)
    shin = prm["shininess"]
    lobe = prm["specular"] * (shin + 2.0) / (2.0 * math.pi) * torch.exp(shin * torch.log(rv))
    spec = (g.sphere * lobe)[..., None] * e
    if not components:
        return (amb + dif + spec).mean(1)
    return {"ambient": amb.mean(1), "diffuse": dif.mean(1), "specular": spec.mean(1),
            "lit": ((geo > 0).to(geo.dtype) * (g.sphere + g.plane)).mean(1)}


@dataclass(frozen=True)
class Pixels:
    """Groups of `SubSamples` (each its own k); pixel order is the groups' concatenation."""

    groups: tuple[SubSamples, ...]

    def shade(self, prm, intensity, centre, radius, *, components=False, hard=False):
        outs = [shade(g, prm, intensity, centre, radius, components=components, hard=hard)
                for g in self.groups if g.x.shape[0]]
        if not components:
            return torch.cat(outs, 0)
        return {k: torch.cat([o[k] for o in outs], 0) for k in outs[0]}

    def centre(self) -> tuple[np.ndarray, np.ndarray]:
        """(P, 3) point and normal of each pixel's centre sub-sample (odd k)."""
        xs = [g.x[:, g.x.shape[1] // 2].numpy() for g in self.groups]
        ns = [g.n[:, g.n.shape[1] // 2].numpy() for g in self.groups]
        return np.concatenate(xs), np.concatenate(ns)
