"""The NeRF sources trained and fitted concurrently (`validation.sources`): the same weights
and fits as one after the other, each built once under its cache lock."""

from __future__ import annotations

import multiprocessing
import os
from pathlib import Path

import pytest
import torch

from core.children import Child
from core.scene import load_scene
from validation.backend import RealBackend
from validation.config import config_from_dict
from validation.sources import build_sources, nerf_key
from validation.store import Cache

ROOT = Path(__file__).resolve().parent.parent
SOURCES = ["nerf", "nerf+depth"]


def small_config(cache: Path):
    return config_from_dict({
        "matrix": {"resolution": 12, "supersample": 2, "views": 2, "grid_cells": 1,
                   "cache_dir": str(cache), "geometries": ["analytic", *SOURCES]},
        "lights": [{"name": "a", "position": [0.0, 2.5, 1.5]}],
        "colours": [{"name": "y", "albedo": [0.8, 0.7, 0.05]}],
        "training": {"views": 20, "resolution": 16, "steps": 40, "budget_s": 600},
        "speed": {"spp": [1]}, "sweeps": {"enabled": False},
        "fit": {"enabled": True, "views": 6}})


def _weights(path: Path) -> dict[str, torch.Tensor]:
    return torch.load(path, map_location="cpu", weights_only=True)["state"]


def _same(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_concurrent_sources_equal_sequential_ones(tmp_path):
    base = load_scene(ROOT / "scenes" / "default.toml")
    runs = {}
    for mode in ("parallel", "serial"):
        cfg = small_config(tmp_path / mode)
        backend = RealBackend(progress=False)
        backend.reference(base)
        runs[mode] = (cfg, build_sources(cfg, base, backend, SOURCES, log=lambda m: None,
                                         parallel=mode == "parallel"))
    (_, (par, par_fits, par_st)), (_, (ser, ser_fits, ser_st)) = runs.values()
    for s in SOURCES:
        assert _same(_weights(par[s].checkpoint), _weights(ser[s].checkpoint)), s
        assert par_st[f"train_{s}_s"] > 0 and ser_st[f"train_{s}_s"] > 0
        assert (par_fits.get(s) is None) == (ser_fits.get(s) is None)
        if s in par_fits:
            assert par_fits[s].toml == ser_fits[s].toml and par_fits[s].fit_s > 0
    # the comparison sees one weight off by one float step
    w = _weights(par["nerf"].checkpoint)
    off = dict(w, density=torch.nextafter(w["density"], w["density"] + 1))
    assert not _same(w, off)
    # built once, where the parent looks for them: a second call trains nothing
    cfg = runs["parallel"][0]
    again, _, st = build_sources(cfg, base, RealBackend(progress=False), SOURCES,
                                 log=lambda m: None)
    assert all(st[f"train_{s}_s"] == 0.0 for s in SOURCES)
    assert all(again[s].digest == par[s].digest for s in SOURCES)
    for s in SOURCES:
        entry = Cache(cfg.cache_path()).lookup("nerf", nerf_key(cfg, base, RealBackend(
            progress=False), source=s))
        assert entry is not None and entry / "model.ckpt" == par[s].checkpoint


def test_a_child_that_dies_is_an_error_not_a_wait():
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=os._exit, args=(3,), daemon=True)
    proc.start()
    send.close()
    with pytest.raises(RuntimeError, match=r"building nerf\+depth died \(exit 3\)"):
        Child.attach(proc, recv, "building nerf+depth").result()


def test_a_childs_exception_is_raised_here():
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    send.send(("error", ValueError("training.views: too few")))
    send.close()
    proc = ctx.Process(target=os._exit, args=(0,), daemon=True)
    proc.start()
    with pytest.raises(ValueError, match="^training.views: too few$"):
        Child.attach(proc, recv, "building nerf").result()
