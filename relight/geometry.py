"""Where the geometry comes from: ``analytic``, ``oracle:DIR`` or ``nerf:CKPT``.

``parse_geometry(spec)`` returns a source with
- ``check(prior)``: raises ValueError (one line, naming the field) if the source cannot serve
  ``prior`` (``shapes``, ``centre``, ``none``); call it before writing anything;
- ``maps(camera, k, prior="shapes")``: the per-camera keyword arguments for
  `relight.relight` at the camera's (h*k, w*k) sub-samples, computed once per camera
  (``nerf:CKPT`` with prior ``none`` also takes ``capture=``, the scene of the capture, to
  refine its normals by its colour: `relight.refine`);
- ``visibility(camera, k, maps, light_position)``: (h*k, w*k) float32 in [0, 1], the
  source's own transmittance from each surface point to the light, per light (prior
  ``none`` only).

Sources:
- ``analytic``: ``{}``: the methods intersect the known shapes exactly; no prior applies.
- ``oracle:DIR``: ``{"depth": ...}`` from a reference render, ``DIR/<frame>/depth.exr``
  (Euclidean distance along the unit ray, 0 where nothing is hit), at sub-sample resolution
  (h*k, w*k): render ``DIR`` with ``camera.scaled(k)`` at supersample 1, whose pixel centres
  are the sub-samples (DESIGN.md). No density to march, so no ``visibility``, no prior ``none``.
- ``nerf:CKPT``: ``{"depth", "opacity"}`` (and for prior ``none`` ``normal``, ``labels``: the
  model's label head) from ``nerf.render_camera(model, camera, k)``; visibility from
  `nerf.visibility.transmittance` of the model's density grid from the depth points, those
  whose normal faces the light moved to the front of the density's skin
  (`nerf.visibility.surface_front`). The checkpoint is loaded, and its grid built, once, on
  first use (``nerf`` imported lazily).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.cameras import Camera
from relight import params

KINDS = ("analytic", "oracle:DIR", "nerf:CKPT")
GEOMETRY = ("depth", "median_depth", "opacity", "normal", "labels")  # every prior's maps
PRIORS = tuple(params.PRIORS)  # shapes, centre, none


def _check_prior(prior: Any) -> None:
    if prior not in PRIORS:
        raise ValueError(f"prior: unknown prior {prior!r}; expected one of {', '.join(PRIORS)}")


@dataclass(frozen=True)
class Analytic:
    spec: str = "analytic"

    def check(self, prior: str) -> None:
        _check_prior(prior)
        if prior != "shapes":
            raise ValueError(f"prior: {prior!r} applies to geometry from depth (oracle:DIR, "
                             f"nerf:CKPT); analytic intersects the known shapes exactly")

    def maps(self, camera: Camera, k: int, prior: str = "shapes") -> dict[str, np.ndarray]:
        return {}

    def visibility(self, camera: Camera, k: int, maps: dict, light_position) -> np.ndarray:
        raise ValueError("geometry: analytic has no visibility map (the shadow rays are "
                         "exact)")


ORACLE_NONE = ("prior: 'none' needs a field to march for the visibility (nerf:CKPT); an "
               "oracle:DIR render has depth, normals and labels but no density")


@dataclass(frozen=True)
class Oracle:
    root: Path
    spec: str = ""

    def check(self, prior: str) -> None:
        _check_prior(prior)
        if prior == "none":
            raise ValueError(ORACLE_NONE)

    def _read(self, camera: Camera, k: int, name: str) -> np.ndarray:
        from core.imageio import read_exr

        path = self.root / camera.name / f"{name}.exr"
        if not path.is_file():
            raise FileNotFoundError(f"geometry: oracle {name} not found: {path}")
        a = read_exr(path)
        want = (camera.h * k, camera.w * k)
        if a.shape[:2] != want:
            hint = (f"; at supersample {k} render {self.root} with the {k}x camera "
                    f"(w, h times {k}) so its pixels are the sub-samples") if k > 1 else ""
            raise ValueError(f"geometry: {path} is {a.shape[1]}x{a.shape[0]}, "
                             f"expected {want[1]}x{want[0]}{hint}")
        return a

    def maps(self, camera: Camera, k: int, prior: str = "shapes") -> dict[str, np.ndarray]:
        out = {"depth": self._read(camera, k, "depth")}
        if prior == "none":
            out["normal"] = self._read(camera, k, "normal")
            out["labels"] = np.rint(self._read(camera, k, "mask")).astype(np.uint8)
        return out

    def visibility(self, camera: Camera, k: int, maps: dict, light_position) -> np.ndarray:
        raise ValueError(ORACLE_NONE)


@dataclass
class Nerf:
    ckpt: Path
    spec: str = ""
    _model: Any = field(default=None, repr=False)
    _grid: Any = field(default=None, repr=False)
    _starts: tuple = field(default=(), repr=False)  # (key, the view's shadow-ray starts)

    def model(self):
        import nerf

        if self._model is None:
            self._model = nerf.load_checkpoint(self.ckpt)
        return self._model

    def grid(self):
        """The field's `nerf.visibility.DensityGrid` for the shadow rays, built once."""
        import nerf.visibility

        if self._grid is None:
            self._grid = nerf.visibility.density_grid(self.model())
        return self._grid

    @property
    def has_labels(self) -> bool:
        """True if the field has a label head (prior ``none`` and the scene fit need it)."""
        return bool(getattr(self.model(), "has_labels", False))

    def render(self, camera: Camera, k: int, outputs: tuple[str, ...] = GEOMETRY
               ) -> dict[str, np.ndarray]:
        """``outputs`` of one fused density march at the camera's (h*k, w*k) sub-samples
        (`nerf.render_camera`): ``depth`` (the surface), ``median_depth``, ``opacity``
        float32 (h*k, w*k), ``normal`` float32 (h*k, w*k, 3), ``labels`` uint8 (h*k, w*k)
        where the field has a label head, ``rgb`` float32 (h*k, w*k, 3) if asked."""
        import nerf

        if not self.has_labels:
            outputs = tuple(n for n in outputs if n != "labels")
        out = nerf.render_camera(self.model(), camera, k=k, outputs=outputs)
        maps = {n: _numpy(out[n]) for n in outputs}
        if "labels" in maps:
            maps["labels"] = np.asarray(maps["labels"], dtype=np.uint8)
        return maps

    def check(self, prior: str) -> None:
        _check_prior(prior)
        if prior == "none" and not self.has_labels:
            raise ValueError(
                f"labels: checkpoint {self.ckpt} has no label head, which prior 'none' needs "
                f"for the materials; retrain it on a dataset with label maps "
                f"(<frame>_label.png, which python -m reference dataset writes) and labels = "
                f"true in the NeRF config (the default)")

    def maps(self, camera: Camera, k: int, prior: str = "shapes",
             capture=None) -> dict[str, np.ndarray]:
        """With prior ``none`` and ``capture`` (the `core.scene.Scene` the images were taken
        under: its light, ambient term and materials), the normals are refined by the
        field's colour under that light (`relight.refine`)."""
        # geometry only: the fused density march, no colour (nerf/geometry_march.py); the
        # colour too (the same march) when the normals are refined by it
        # prior shapes decides from the median depth which shape a ray hit; the others place
        # the point at the surface (nerf.render's depth); validation.evaluate.geometry_input
        # makes the same choice for the matrix (from `render`'s maps of every prior)
        want = (("depth", "opacity", "normal", "labels") if prior == "none" else
                ("median_depth", "opacity") if prior == "shapes" else ("depth", "opacity"))
        if capture is not None:
            _check_capture(prior, capture)
            want += ("rgb",)
        if prior == "none":
            self.check(prior)
        out = self.render(camera, k, want)
        maps = {"depth": out["median_depth" if prior == "shapes" else "depth"],
                "opacity": out["opacity"]}
        if prior == "none":
            maps["normal"] = out["normal"]
            maps["labels"] = out["labels"]
        if capture is not None:
            from relight.refine import refine_normals

            o, d = camera.rays(k)
            vis = self.visibility(camera, k, maps, capture.light.position)
            maps["normal"] = refine_normals(maps["normal"], o + maps["depth"][..., None] * d,
                                            -d, maps["labels"], out["rgb"], vis, capture)
        return maps

    def visibility(self, camera: Camera, k: int, maps: dict, light_position) -> np.ndarray:
        """Transmittance to ``light_position`` (3,) from the depth points of ``maps`` (`maps`'
        depth and normal, (h*k, w*k)), each whose normal faces the light first moved back
        along its camera ray to the front of the density's skin
        (`nerf.visibility.surface_front`: the depth lies behind the surface the images show,
        which moves shadow edges), then pushed off along the shadow ray; 1 where nothing was
        hit. What no light changes (the points, their rays, how far each skin's front lies
        before them) is kept for the last view and serves each further light of it."""
        import nerf.visibility

        hit, pts, dirs, nrm, offsets = self._view_starts(camera, k, maps)
        grid = self.grid()
        light = np.asarray(light_position, np.float64)
        front = nerf.visibility.surface_front(grid, pts, dirs, normals=nrm,
                                              light=None if nrm is None else light,
                                              offsets=offsets)
        vis = np.ones(hit.shape, np.float32)
        vis[hit] = nerf.visibility.transmittance(grid, front, light, normals=nrm)
        return vis

    def _view_starts(self, camera: Camera, k: int, maps: dict) -> tuple:
        """(hit (h*k, w*k) bool, depth points (n, 3) float64, their rays' directions (n, 3),
        normals (n, 3) or None, `nerf.visibility.front_offsets` (n,)) of ``maps``' view: the
        light-free part of `visibility`, computed once while the same view's maps (the same
        depth and normal arrays) come back."""
        import nerf.visibility

        depth, normals = maps["depth"], maps.get("normal")
        key = (camera.c2w.tobytes(), camera.w, camera.h, camera.camera_angle_x, int(k))
        if self._starts and self._starts[0] == key and self._starts[1] is depth and \
                self._starts[2] is normals:
            return self._starts[3]
        self._starts = ()  # the last view's arrays go before this one's are made
        o, d = camera.rays(k)
        hit = depth > 0.0
        dirs = d[hit]
        pts = o[hit] + depth[hit][:, None] * dirs
        nrm = None if normals is None else normals[hit]
        got = (hit, pts, dirs, nrm, nerf.visibility.front_offsets(self.grid(), pts, dirs))
        self._starts = (key, depth, normals, got)
        return got


def _check_capture(prior: str, capture) -> None:
    from core.scene import Scene

    if prior != "none":
        raise ValueError(f"capture: refines the field's own normals, so it applies to prior "
                         f"'none' only, got prior {prior!r}")
    if not isinstance(capture, Scene):
        raise ValueError(f"capture: expected the capture's core.scene.Scene, got "
                         f"{type(capture).__name__}")


def _numpy(v) -> np.ndarray:
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.asarray(v, dtype=np.float32)


def parse_geometry(spec: str) -> Analytic | Oracle | Nerf:
    """A geometry source from its spec. Raises ValueError/FileNotFoundError naming it."""
    if not isinstance(spec, str):
        raise ValueError(f"geometry: expected one of {', '.join(KINDS)}, got {spec!r}")
    if spec == "analytic":
        return Analytic()
    kind, sep, arg = spec.partition(":")
    if sep and kind == "oracle" and arg:
        root = Path(arg)
        if not root.is_dir():
            raise FileNotFoundError(f"geometry: oracle folder not found: {root}")
        return Oracle(root, spec)
    if sep and kind == "nerf" and arg:
        ckpt = Path(arg)
        if not ckpt.exists():
            raise FileNotFoundError(f"geometry: NeRF checkpoint not found: {ckpt}")
        return Nerf(ckpt, spec)
    raise ValueError(f"geometry: bad spec {spec!r}; expected one of {', '.join(KINDS)}")
