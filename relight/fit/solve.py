"""Materials, light and ambient from the training pixels, given the fitted shapes.

Stages (all on the fitted sphere and plane, geometry at k x k sub-samples per pixel):
1. `relight.fit.light.search`: the light position by a coarse-to-fine search, diffuse only.
2. Diffuse and ambient: albedo per object, ambient A and the light position by L-BFGS on a
   robust (Huber) loss, the brightest sphere pixels (the highlight) left out. An 8-bit
   channel at 255 saturated: its residual counts only where the prediction is below it
   (censored). Shadowed pixels
   (no sub-sample lit under the current light: only rho A is seen there) and lit pixels are
   two terms of equal weight, so the few shadowed pixels pin rho A and the many lit ones
   the albedo and the light.
3. Specular: for each exponent N of a grid the best k_s is a line fit of the sphere pixels'
   residual against the lobe; the best (k_s, N) starts a last L-BFGS over everything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from relight.fit import light as light_search
from relight.fit.errors import FitError
from relight.fit.model import DT, Pixels

HUBER_DELTA = 0.01  # linear radiance
MIN_SHADOWED = 30  # pixels
MIN_HIGHLIGHT = 20  # sphere pixels where the specular is at least HIGHLIGHT_SHARE of the total
HIGHLIGHT_SHARE = 0.1
N_GRID = np.geomspace(1.0, 500.0, 40)
SEARCH_PIXELS = 2000
CLIPPED = 0.999  # linear radiance at or above which an 8-bit channel saturated


@dataclass(frozen=True)
class Materials:
    rho_sphere: np.ndarray  # (3,)
    rho_plane: np.ndarray  # (3,)
    ambient: np.ndarray  # (3,)
    light: np.ndarray  # (3,)
    specular: float
    shininess: float
    shadowed: int  # pixels seen in shadow
    highlight: int  # sphere pixels with a specular share >= HIGHLIGHT_SHARE


def _huber(r: torch.Tensor) -> torch.Tensor:
    a = r.abs()
    return torch.where(a <= HUBER_DELTA, 0.5 * r * r, HUBER_DELTA * (a - 0.5 * HUBER_DELTA))


def _lbfgs(params: list[torch.Tensor], closure_loss, iters: int) -> None:
    opt = torch.optim.LBFGS(params, lr=1.0, max_iter=iters, line_search_fn="strong_wolfe",
                            tolerance_grad=1e-12, tolerance_change=1e-14, history_size=20)

    def closure():
        opt.zero_grad()
        loss = closure_loss()
        loss.backward()
        return loss

    opt.step(closure)


def _unpack(raw: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {"rho_sphere": raw["rho_sphere"], "rho_plane": raw["rho_plane"],
            "ambient": raw["ambient"], "light": raw["light"],
            "specular": torch.exp(raw["log_ks"]),
            "shininess": 1.0 + torch.exp(raw["log_n1"])}


def solve(g: Pixels, radiance: np.ndarray, centre: np.ndarray, radius: float,
          height: float, intensity: np.ndarray, is_sphere: np.ndarray, cam_origins: np.ndarray,
          cam_forward: np.ndarray) -> Materials:
    """Fit (module docstring). ``g``: P pixels' sub-samples; ``radiance`` (P, 3);
    ``is_sphere`` (P,) bool, the pixel's object; cameras' centres and forward axes (V, 3)."""
    lum = radiance.mean(1)
    plane = ~is_sphere
    bright = np.zeros(len(lum), bool)
    if is_sphere.any():
        bright[is_sphere] = lum[is_sphere] > np.quantile(lum[is_sphere], 0.9)
    xc, nc = g.centre()
    use = ~bright
    rng = np.random.default_rng(0)
    pick = np.flatnonzero(use)
    if len(pick) > SEARCH_PIXELS:
        pick = rng.choice(pick, SEARCH_PIXELS, replace=False)
    p0 = light_search.search(xc[pick], nc[pick], radiance[pick], plane[pick], centre, radius,
                             height)
    c_t = torch.as_tensor(centre, dtype=DT)
    i_t = torch.as_tensor(intensity, dtype=DT)
    l_t = torch.as_tensor(radiance, dtype=DT)
    clip_t = l_t >= CLIPPED
    # albedo and rho*A start from the line fit at the found light
    gterm = light_search.geometric_term(p0[None], xc, nc, plane, centre, radius)[0]
    raw = {"light": torch.tensor(p0, dtype=DT)}
    amb_guess = []
    for name, obj in (("rho_sphere", is_sphere & use), ("rho_plane", plane)):
        if obj.sum() < 3:
            raw[name] = torch.full((3,), 0.5, dtype=DT)
            continue
        a = np.column_stack([np.ones(obj.sum()), gterm[obj]])
        sol, *_ = np.linalg.lstsq(a, radiance[obj], rcond=None)  # (2, 3)
        rho = np.clip(sol[1] * math.pi / intensity, 1e-3, 1.0)
        raw[name] = torch.tensor(rho, dtype=DT)
        amb_guess.append(np.maximum(sol[0], 0.0) / rho)
    raw["ambient"] = torch.tensor(np.mean(amb_guess, 0) if amb_guess else np.full(3, 0.05),
                                  dtype=DT)
    raw["log_ks"] = torch.tensor(math.log(1e-6), dtype=DT)
    raw["log_n1"] = torch.tensor(math.log(19.0), dtype=DT)

    def groups(prm) -> tuple[torch.Tensor, torch.Tensor]:
        with torch.no_grad():
            lit = g.shade(prm, i_t, c_t, radius, components=True, hard=True)["lit"]
        return lit <= 0.0, lit > 0.0

    def make_loss(raw_, mask, shadowed, lit):
        sh, li = torch.as_tensor(shadowed & mask), torch.as_tensor(lit & mask)

        def loss():
            pred = g.shade(_unpack(raw_), i_t, c_t, radius)
            err = pred - l_t
            err = torch.where(clip_t, (-err).clamp(min=0.0), err)  # clipped: pred >= 1 is fine
            r = _huber(err).sum(1)
            terms = [r[m].mean() for m in (sh, li) if m.any()]
            return sum(terms)
        return loss

    # stage 2: diffuse, ambient, light (highlight left out, k_s ~ 0)
    free = [raw[k] for k in ("light", "rho_sphere", "rho_plane", "ambient")]
    for t in free:
        t.requires_grad_(True)
    for _ in range(2):
        shadowed, lit = (m.numpy() for m in groups(_unpack(raw)))
        _lbfgs(free, make_loss(raw, use, shadowed, lit), 40)
    # stage 3: the specular lobe on the sphere
    with torch.no_grad():
        prm = _unpack(raw)
        comp = g.shade(prm, i_t, c_t, radius, components=True)
        sph = torch.as_tensor(is_sphere) & ~clip_t.any(1)
        resid = (l_t - comp["ambient"] - comp["diffuse"])[sph]
        best = (np.inf, 1e-6, 20.0)
        for nn in N_GRID:
            prm_n = dict(prm, specular=torch.tensor(1.0, dtype=DT),
                         shininess=torch.tensor(nn, dtype=DT))
            lobe = g.shade(prm_n, i_t, c_t, radius, components=True)["specular"]
            lobe = lobe[sph]
            den = float((lobe * lobe).sum())
            ks = max(float((lobe * resid).sum()) / den, 1e-6) if den > 0 else 1e-6
            err = float(_huber(resid - ks * lobe).sum())
            if err < best[0]:
                best = (err, ks, nn)
        raw["log_ks"] = torch.tensor(math.log(best[1]), dtype=DT)
        raw["log_n1"] = torch.tensor(math.log(max(best[2] - 1.0, 1e-3)), dtype=DT)
    allp = [raw[k] for k in raw]
    for t in allp:
        t.requires_grad_(True)
    everything = np.ones(len(lum), bool)
    for _ in range(2):
        shadowed, lit = (m.numpy() for m in groups(_unpack(raw)))
        _lbfgs(allp, make_loss(raw, everything, shadowed, lit), 50)
    with torch.no_grad():
        prm = _unpack(raw)
        comp = g.shade(prm, i_t, c_t, radius, components=True, hard=True)
        total = (comp["ambient"] + comp["diffuse"] + comp["specular"]).sum(1)
        share = comp["specular"].sum(1) / total.clamp(min=1e-12)
        n_high = int(((share >= HIGHLIGHT_SHARE) & torch.as_tensor(is_sphere)).sum())
        n_shadow = int((comp["lit"] <= 0.0).sum())
        out = {k: v.detach().numpy().copy() for k, v in prm.items()}
    _check(out["light"], n_shadow, n_high, cam_origins, cam_forward)
    return Materials(out["rho_sphere"], out["rho_plane"], out["ambient"], out["light"],
                     float(out["specular"]), float(out["shininess"]), n_shadow, n_high)


def _check(light: np.ndarray, n_shadow: int, n_high: int, origins: np.ndarray,
           forward: np.ndarray) -> None:
    """Degenerate captures: one line each, instead of a number that cannot be trusted."""
    if n_shadow < MIN_SHADOWED:
        behind = np.einsum("vi,vi->v", light - origins, forward) < 0.0
        if behind.all():
            raise FitError(
                f"light.position: the light is behind the camera in every training view, so "
                f"no shadow is visible ({n_shadow} shadowed pixels, need {MIN_SHADOWED}); "
                "the light's distance and the ambient cannot be fitted: add views from the "
                "side")
        raise FitError(
            f"ambient: no shadow visible in the training images ({n_shadow} shadowed "
            f"pixels, need {MIN_SHADOWED}); the ambient term cannot be told from the diffuse "
            "one")
    if n_high < MIN_HIGHLIGHT:
        raise FitError(
            f"sphere.shininess: the highlight is too small to fit the exponent ({n_high} "
            f"sphere pixels with a specular share of {HIGHLIGHT_SHARE:.0%} or more, need "
            f"{MIN_HIGHLIGHT}); add views that see the highlight, or higher resolution")
