"""Per-pixel samples of the training views: rays, radiance, surface points, normals, labels.

`gather(views, provider)` keeps pixels that are fully covered (alpha 255), hit something
according to the provider (depth > 0), and whose 3 x 3 neighbourhood is fully covered and
carries one label (no silhouette or object-boundary pixel, whose colour mixes two surfaces);
for a provider that rendered every ``stride``-th pixel only, the neighbours ``stride`` away.
Every array has one row per kept pixel: ``o``, ``d`` (P, 3) float64 ray origin and unit
direction, ``radiance`` (P, 3), ``point`` = o + depth d (P, 3), ``normal`` (P, 3),
``label`` (P,) uint8 (0 where the provider gives no labels), ``view`` (P,) int32 index,
``pix`` (P, 2) int32 column and row, ``footprint`` (P,) world size of the pixel at the
point. ``empty_o``/``empty_d`` (E, 3) are the rays of pixels where nothing was hit (alpha 0),
for the plane's extent.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from relight.fit.views import View


@dataclass(frozen=True)
class Samples:
    o: np.ndarray
    d: np.ndarray
    radiance: np.ndarray
    point: np.ndarray
    normal: np.ndarray
    label: np.ndarray
    view: np.ndarray
    pix: np.ndarray
    footprint: np.ndarray
    empty_o: np.ndarray
    empty_d: np.ndarray
    has_labels: bool

    def __len__(self) -> int:
        return int(self.o.shape[0])

    def take(self, idx: np.ndarray) -> Samples:
        """The samples at ``idx`` (the empty rays are kept)."""
        f = {k: getattr(self, k)[idx] for k in ("o", "d", "radiance", "point", "normal",
                                                "label", "view", "pix", "footprint")}
        return Samples(**f, empty_o=self.empty_o, empty_d=self.empty_d,
                       has_labels=self.has_labels)


def _interior(ok: np.ndarray, labels: np.ndarray | None, step: int = 1) -> np.ndarray:
    """(h, w) bool: ``ok`` pixels whose 8 neighbours ``step`` pixels away are ``ok`` with
    the same label."""
    h, w = ok.shape
    s = step
    pad_ok = np.pad(ok, s, constant_values=False)
    lab = np.zeros((h, w), np.int16) if labels is None else labels.astype(np.int16)
    pad_lab = np.pad(lab, s, constant_values=-1)
    keep = ok.copy()
    for dy in (0, s, 2 * s):
        for dx in (0, s, 2 * s):
            keep &= pad_ok[dy:dy + h, dx:dx + w] & (pad_lab[dy:dy + h, dx:dx + w] == lab)
    return keep


def gather(views: list[View], provider, *, max_empty: int = 200_000) -> Samples:
    """The usable pixels of every view (module docstring)."""
    parts: dict[str, list[np.ndarray]] = {}
    empty_o, empty_d = [], []
    has_labels = True
    for i, v in enumerate(views):
        m = provider.maps(v)
        depth = np.asarray(m["depth"], np.float64)
        labels = m["labels"]
        has_labels &= labels is not None
        ok = v.full & (depth > 0)
        if labels is not None:
            ok &= labels > 0
        step = int(m.get("stride", 1))
        keep = _interior(ok, labels, step)
        if step > 1:  # and no partly covered pixel next to it
            keep &= _interior(v.full, None)
        o, d = v.camera.rays(1)
        f = 1.0 / v.camera.focal
        sel = {"o": o[keep], "d": d[keep], "radiance": v.radiance[keep].astype(np.float64),
               "normal": np.asarray(m["normal"], np.float64)[keep],
               "label": (labels[keep] if labels is not None
                         else np.zeros(int(keep.sum()), np.uint8)),
               "view": np.full(int(keep.sum()), i, np.int32),
               "pix": np.argwhere(keep)[:, ::-1].astype(np.int32)}
        sel["point"] = sel["o"] + depth[keep][:, None] * sel["d"]
        sel["footprint"] = depth[keep] * f
        for k, a in sel.items():
            parts.setdefault(k, []).append(a)
        e = v.empty
        empty_o.append(o[e])
        empty_d.append(d[e])
    cat = {k: np.concatenate(a) for k, a in parts.items()}
    eo, ed = np.concatenate(empty_o), np.concatenate(empty_d)
    if len(eo) > max_empty:
        idx = np.random.default_rng(0).choice(len(eo), max_empty, replace=False)
        eo, ed = eo[idx], ed[idx]
    return Samples(**cat, empty_o=eo, empty_d=ed, has_labels=has_labels)
