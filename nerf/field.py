"""The radiance field: a dense density grid, a dense feature grid and a tiny colour head.

- density: raw values r on grid points, interpolated, then activated:
  sigma = exp(r + shift) / voxel per world unit (exponent capped at ``MAX_LOG``), so one step
  of ``step_ratio`` voxels has opacity 1 - exp(-exp(r + shift) * step_ratio) whatever the
  resolution; ``shift`` makes that opacity ``alpha_init`` where r = 0. The exponential lets
  Adam, whose steps are about ``lr`` in r, go from fog to an opaque surface in a few dozen
  steps (softplus would need hundreds).
- colour: trilinear features [C] and the real-SH encoding of the view direction go through
  Linear -> ReLU -> Linear -> softplus, giving linear radiance >= 0 (highlights exceed 1).
- labels (optional, ``n_labels`` > 0 ids, semantic-NeRF style): the same trilinear features
  through Linear -> ReLU -> Linear give logits over the objects 1 .. n_labels - 1; their
  softmax, composited with the weights, plus the ray's transmittance for id 0 (nothing), is a
  per-ray distribution over the ids.
- occupancy: a cell is occupied when the largest one-step opacity of its 8 corners exceeds
  ``occ_threshold`` (or the mean over cells, if that is lower: a field that has not grown
  yet is not pruned away); ``coarse`` groups 4 x 4 x 4 cells and is dilated by one group, so a
  ray-marching segment of up to 4 voxels whose midpoint misses it crosses no occupied cell.

All state is parameters and buffers: one ``.to(device)`` moves it.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.grid import MAX_LOG, corners, grid_shape, resample, trilinear
from nerf.sh import sh_encode

COARSE = 4  # fine cells per coarse occupancy cell, per axis


def activate(x: Tensor) -> Tensor:
    """exp(min(x, MAX_LOG)): density per voxel length from raw + shift."""
    return torch.exp(torch.clamp(x, max=MAX_LOG))


# Pairs of cell corners (index a*4 + b*2 + c for offset (a, b, c)) along the 12 cell edges.
_EDGES = torch.tensor([(i, i + 4) for i in range(4)] + [(i, i + 2) for i in (0, 1, 4, 5)]
                      + [(i, i + 1) for i in (0, 2, 4, 6)])


def cell_tv(corner: Tensor) -> Tensor:
    """Mean squared difference along the 12 edges of each sampled cell: [S, 8, ...] -> [S].

    Total variation where the samples are (so, mostly, near surfaces), at the cost of the
    values the interpolation already fetched; a dense TV would touch every grid point.
    """
    e = _EDGES.to(corner.device)
    d = corner[:, e[:, 0]] - corner[:, e[:, 1]]
    return d.square().flatten(1).mean(-1)


class RadianceField(nn.Module):
    def __init__(self, box: Box, config: NerfConfig, res: int | None = None,
                 n_labels: int = 0) -> None:
        super().__init__()
        if n_labels == 1 or n_labels < 0:
            raise ValueError(f"labels: expected 0 (no label head) or at least 2 ids, "
                             f"got {n_labels}")
        self.n_labels = int(n_labels)
        self.box = box
        self.config = config
        self.res = res or config.res
        self.shape, self.voxel = grid_shape(tuple(box.size), self.res)
        a = config.alpha_init
        self.shift = math.log(-math.log1p(-a) / config.step_ratio)
        n = math.prod(self.shape)
        self.density = nn.Parameter(torch.zeros(n, 1))
        self.features = nn.Parameter(torch.zeros(n, config.features))
        n_dir = (config.sh_degree + 1) ** 2
        self.head = nn.Sequential(nn.Linear(config.features + n_dir, config.hidden), nn.ReLU(),
                                  nn.Linear(config.hidden, 3))
        self.label_head = (nn.Sequential(nn.Linear(config.features, config.label_hidden),
                                         nn.ReLU(), nn.Linear(config.label_hidden,
                                                              self.n_labels - 1))
                           if self.n_labels else None)
        self.register_buffer("lo", torch.tensor(box.lo, dtype=torch.float32))
        self.register_buffer("occ", torch.ones(1, dtype=torch.bool))
        self.register_buffer("occ_coarse", torch.ones(1, dtype=torch.bool))
        self.occ_block = COARSE  # fine cells per coarse occupancy cell (render may lower it)
        self.fill_occupancy()

    # -- geometry -------------------------------------------------------------------------
    @property
    def has_labels(self) -> bool:
        """Whether the field has a label head (trained on label maps)."""
        return self.label_head is not None

    @property
    def near(self) -> float:
        """Distance along every ray before which nothing is sampled (world units)."""
        return self.box.near

    @property
    def step(self) -> float:
        """Ray-marching step in world units."""
        return self.config.step_ratio * self.voxel

    def to_voxel(self, p: Tensor) -> Tensor:  # [S, 3] world -> [S, 3] voxel units
        return (p - self.lo) / self.voxel

    def corners(self, u: Tensor) -> tuple[Tensor, Tensor]:
        """Corner indices [S, 8] and trilinear weights [S, 8] at voxel coords ``u`` [S, 3]."""
        return corners(u, self.shape)

    def raw_density(self, u: Tensor) -> Tensor:  # [S, 3] voxel coords -> [S]
        return trilinear(self.density, self.shape, u)[:, 0]

    def sigma(self, idx: Tensor, w: Tensor, tv: bool = True) -> tuple[Tensor, Tensor]:
        """Density per world unit [S] from `corners` ``idx``, ``w`` [S, 8], and the local
        total variation of the raw density over those cells [S] (see `cell_tv`; empty when
        not ``tv``)."""
        corner = self.density[idx][..., 0]
        raw = (corner * w).sum(-1)
        return activate(raw + self.shift) / self.voxel, cell_tv(corner) if tv else raw[:0]

    def view_residual(self, f: Tensor, sh: Tensor, rgb: Tensor) -> Tensor:
        """|rgb - the colour with the view-dependent SH terms zeroed| summed over channels
        [S]: how much of ``rgb`` [S, 3] (from features ``f`` [S, F] and the SH encoding
        ``sh`` [S, (deg + 1)^2] of the view) depends on the view direction."""
        sh0 = torch.cat([sh[:, :1], torch.zeros_like(sh[:, 1:])], -1)
        rgb0 = F.softplus(self.head(torch.cat([f, sh0], -1)))
        return (rgb - rgb0).abs().sum(-1)

    def colour(self, idx: Tensor, w: Tensor, dirs: Tensor, tv: bool = True,
               labels: bool = False, view: bool = False) -> tuple[Tensor, ...]:
        """Linear radiance [S, 3] from `corners` ``idx``, ``w`` [S, 8] along ``dirs``
        [S, 3], and the local total variation of the features [S] (empty when not ``tv``);
        with ``labels`` (a field with a label head) also the object probabilities
        [S, n_labels - 1] (ids 1 ..); with ``view`` last the `view_residual` [S] (the same
        interpolated features: one gather serves both)."""
        corner = self.features[idx]
        f = (corner * w[..., None]).sum(1)
        rgb, *rest = self.shade(f, dirs, labels=labels, view=view)
        return (rgb, cell_tv(corner) if tv else f[:0, 0], *rest)

    def shade(self, f: Tensor, dirs: Tensor, labels: bool = False,
              view: bool = False) -> tuple[Tensor, ...]:
        """The heads on interpolated features ``f`` [S, F] along ``dirs`` [S, 3]: linear
        radiance [S, 3], with ``labels`` the object probabilities [S, n_labels - 1], with
        ``view`` last the `view_residual` [S]. With ``view`` the first layer is split: the
        features' and the SH degree-0 part (the view-independent colour's input) once, the
        view part added (the same values as `view_residual`'s, to float rounding)."""
        sh = sh_encode(dirs, self.config.sh_degree)
        if view:
            lin1, lin2 = self.head[0], self.head[2]
            nf = f.shape[1]
            h0 = F.linear(f, lin1.weight[:, :nf], lin1.bias) + sh[:, :1] * lin1.weight[:, nf]
            h = h0 + F.linear(sh[:, 1:], lin1.weight[:, nf + 1:])
            rgb = F.softplus(lin2(torch.relu(h)))
            rgb0 = F.softplus(lin2(torch.relu(h0)))
        else:
            rgb = F.softplus(self.head(torch.cat([f, sh], -1)))
        out = [rgb]
        if labels:
            logits = self.label_head(f)  # softmax by hand: torch's is slow over 2 ids
            e = torch.exp(logits - logits.amax(-1, keepdim=True))
            out.append(e / e.sum(-1, keepdim=True))
        if view:
            out.append((rgb - rgb0).abs().sum(-1))
        return tuple(out)

    # -- occupancy and coarse-to-fine ------------------------------------------------------
    @torch.no_grad()
    def fill_occupancy(self) -> None:
        """Mark every cell occupied (the start of training: nothing is carved yet)."""
        self.occ = torch.ones(tuple(s - 1 for s in self.shape), dtype=torch.bool,
                              device=self.density.device)
        self.occ_coarse = torch.ones(tuple(-(-(s - 1) // COARSE) for s in self.shape),
                                     dtype=torch.bool, device=self.density.device)

    @torch.no_grad()
    def occupancy(self, threshold: float | None = None,
                  block: int = COARSE) -> tuple[Tensor, Tensor]:
        """Fine and dilated coarse occupancy grids for ``threshold`` (default
        ``config.occ_threshold``) on the largest one-step opacity of each cell's corners;
        the coarse grid groups ``block`` cells per axis (the march reads ``occ_block``)."""
        raw = self.density.detach().view(*self.shape)
        if raw.device.type == "cpu":  # one numba pass, the same values
            from nerf.fused import corner_max as cell_max

            corner_max = cell_max(raw)  # [nx-1, ny-1, nz-1]
        else:
            corner_max = F.max_pool3d(raw[None, None], 2, stride=1)[0, 0]
        alpha = -torch.expm1(-activate(corner_max + self.shift) * self.config.step_ratio)
        # never prune everything: below the threshold as a whole, keep the denser half
        thr = threshold if threshold is not None else self.config.occ_threshold
        thr = min(thr, float(alpha.mean()))
        occ = alpha > thr
        c = F.max_pool3d(occ[None, None].float(), block, stride=block, ceil_mode=True)
        return occ, F.max_pool3d(c, 3, stride=1, padding=1)[0, 0] > 0

    @torch.no_grad()
    def update_occupancy(self) -> None:
        self.occ, self.occ_coarse = self.occupancy()

    @torch.no_grad()
    def upsample(self, res: int) -> None:
        """Resample both grids to ``res`` points along the longest side (same box)."""
        shape, voxel = grid_shape(tuple(self.box.size), res)
        # keep sigma per world unit: exp(r' + s) / voxel' = exp(r + s) / voxel
        raw = resample(self.density.detach(), self.shape, self.voxel, shape, voxel)
        self.density = nn.Parameter(raw + math.log(voxel / self.voxel))
        self.features = nn.Parameter(
            resample(self.features.detach(), self.shape, self.voxel, shape, voxel))
        self.shape, self.voxel, self.res = shape, voxel, res
        self.update_occupancy()

    def n_params(self) -> int:
        return sum(p.numel() for p in self.parameters())
