"""Alignments: the scale a relighting benchmark fits to a prediction before scoring it.

Relighting benchmarks score a prediction after a fit that removes what the capture cannot
fix (an exposure, a colour balance), each in its own way. The same prediction then reads
several figures, and a paper's number means little without the alignment beside it, so the
scorer (`validation.score --benchmark`) reports every alignment asked for next to ``none``.

All act on linear values over the truth's foreground (`foreground` takes its pixels once per
image, (n, c) float64) and return one factor per channel (c,) (`fit_pixels`):

- ``none``: 1 (the raw score).
- ``scale``: one least-squares factor for all channels, s = sum(t p) / sum(p p).
- ``channel``: per channel s_c = sum(t_c p_c) / sum(p_c p_c), as Stanford-ORB aligns.
- ``median``: per channel the median of t_c / p_c over the pixels where p_c > 1e-4, as
  TensoIR and NeRFactor align albedo.

A factor the data leave undefined (no foreground, a prediction of zeros there) is 1.
"""

from __future__ import annotations

import numpy as np

ALIGNMENTS = ("none", "scale", "channel", "median")
MEDIAN_MIN = 1e-4  # prediction values at or under this are left out of the median's ratios


def parse(text: str) -> tuple[str, ...]:
    """``"none,channel"`` -> ("none", "channel"); ``none`` is always first, as every gain is
    measured from it. ValueError naming ``--align`` for an unknown name."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in ALIGNMENTS]
    if bad or not names:
        raise ValueError(f"--align: unknown alignment {bad[0] if bad else text!r}; expected a "
                         f"comma-separated list of {', '.join(ALIGNMENTS)}")
    return ("none", *dict.fromkeys(n for n in names if n != "none"))


def _channels(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img, dtype=np.float64)
    return img[..., None] if img.ndim == 2 else img


def foreground(truth: np.ndarray, pred: np.ndarray, fg: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """(t, p): the foreground pixels (n, c) float64 of ``truth`` and ``pred`` ((h, w) or
    (h, w, c)), taken once for every alignment of one image."""
    return _channels(truth)[fg], _channels(pred)[fg]


def fit_pixels(kind: str, t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The factors (c,) that align the pixels ``p`` (n, c) to ``t`` (n, c)."""
    c = t.shape[-1]
    if kind == "none" or t.shape[0] == 0:
        if kind not in ALIGNMENTS:
            raise ValueError(f"--align: unknown alignment {kind!r}; expected one of "
                             f"{', '.join(ALIGNMENTS)}")
        return np.ones(c)
    if kind == "scale":
        den = float(np.einsum("ij,ij->", p, p))
        return np.full(c, float(np.einsum("ij,ij->", t, p)) / den if den > 0 else 1.0)
    if kind == "channel":
        den = np.einsum("ij,ij->j", p, p)
        num = np.einsum("ij,ij->j", t, p)
        return np.where(den > 0, num / np.where(den > 0, den, 1.0), 1.0)
    if kind == "median":
        out = np.ones(c)
        for j in range(c):
            ok = p[:, j] > MEDIAN_MIN
            if ok.any():
                out[j] = float(np.median(t[ok, j] / p[ok, j]))
        return out
    raise ValueError(f"--align: unknown alignment {kind!r}; expected one of "
                     f"{', '.join(ALIGNMENTS)}")


def apply(pred: np.ndarray, factors: np.ndarray) -> np.ndarray:
    """``pred`` (h, w) or (h, w, c) times its per-channel ``factors`` (c,)."""
    pred = np.asarray(pred, dtype=np.float64)
    return pred * factors[0] if pred.ndim == 2 else pred * factors
