"""Cameras and rays: the one convention every part of the project uses.

NeRF-synthetic ``transforms*.json``: ``camera_angle_x``, ``frames[].file_path``,
``frames[].transform_matrix`` (camera-to-world, OpenGL: the camera looks along -z, +y up,
+x right), optional integers ``w``, ``h`` (default 800; ``h`` defaults to ``w``).

Pixel (i, j) -- column i, row j from the top -- has its centre at (i + 0.5, j + 0.5) and the
camera-space direction ((u - w/2)/f, -(v - h/2)/f, -1), normalised, with
f = w / (2 tan(camera_angle_x / 2)). Supersampling k puts sub-samples at
(i + (a + 0.5)/k, j + (b + 0.5)/k): exactly the pixel centres of a kw x kh image with the same
``camera_angle_x``, so ``rays(camera, k)`` is a plain (kh, kw) grid and `box_downsample`
averages it back. Importing this module imports neither Mitsuba nor torch.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.vectors import norm3

DEFAULT_ANGLE_X = 0.7494921684265137  # the report's Blender cameras
DEFAULT_RADIUS = 4.03


class CameraError(ValueError):
    """Invalid camera input; the message names the field and what was expected."""


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera. ``c2w``: (4, 4) float64 camera-to-world, OpenGL axes."""

    c2w: np.ndarray
    w: int = 800
    h: int = 800
    camera_angle_x: float = DEFAULT_ANGLE_X
    name: str = "view"

    def __post_init__(self) -> None:
        c2w = np.asarray(self.c2w, dtype=np.float64)
        if c2w.shape != (4, 4) or not np.all(np.isfinite(c2w)):
            raise CameraError(f"{self.name}.transform_matrix: expected a finite 4x4 matrix")
        if not np.allclose(c2w[:3, :3].T @ c2w[:3, :3], np.eye(3), atol=1e-4):
            raise CameraError(f"{self.name}.transform_matrix: rotation part is not orthonormal")
        c2w.setflags(write=False)
        object.__setattr__(self, "c2w", c2w)
        for k in ("w", "h"):
            v = getattr(self, k)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise CameraError(f"{k}: expected a positive integer, got {v!r}")
        a = self.camera_angle_x
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not 0 < a < math.pi:
            raise CameraError(f"camera_angle_x: expected a number in (0, pi), got {a!r}")

    @property
    def focal(self) -> float:
        """f = w / (2 tan(camera_angle_x / 2)), in pixels."""
        return self.w / (2.0 * math.tan(0.5 * self.camera_angle_x))

    @property
    def origin(self) -> np.ndarray:
        """(3,) camera centre in world space."""
        return self.c2w[:3, 3].copy()

    def scaled(self, k: int) -> Camera:
        """The same camera at k times the resolution (its pixel centres are the sub-samples)."""
        return Camera(self.c2w, self.w * k, self.h * k, self.camera_angle_x, self.name)

    def rays(self, k: int = 1, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
        """World rays through the k x k sub-samples of every pixel.

        Returns ``rays_o``, ``rays_d``: (h*k, w*k, 3) arrays, ``rays_d`` unit length.
        """
        return rays(self, k, dtype=dtype)


def camera_directions(w: int, h: int, camera_angle_x: float) -> np.ndarray:
    """(h, w, 3) float64 unit camera-space directions through pixel centres."""
    f = w / (2.0 * math.tan(0.5 * camera_angle_x))
    u = np.arange(w, dtype=np.float64) + 0.5
    v = np.arange(h, dtype=np.float64) + 0.5
    d = np.empty((h, w, 3))
    d[..., 0] = ((u - 0.5 * w) / f)[None, :]
    d[..., 1] = (-(v - 0.5 * h) / f)[:, None]
    d[..., 2] = -1.0
    d /= norm3(d)[..., None]
    return d


def rays(camera: Camera, k: int = 1, dtype=np.float64) -> tuple[np.ndarray, np.ndarray]:
    """World-space rays for the k x k sub-samples of each pixel of ``camera``.

    Returns ``rays_o``, ``rays_d``: (h*k, w*k, 3), directions unit length.
    """
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise CameraError(f"supersample: expected a positive integer, got {k!r}")
    d_cam = camera_directions(camera.w * k, camera.h * k, camera.camera_angle_x)
    d = d_cam @ camera.c2w[:3, :3].T
    d /= norm3(d)[..., None]
    o = np.broadcast_to(camera.c2w[:3, 3], d.shape)
    return np.ascontiguousarray(o, dtype=dtype), np.ascontiguousarray(d, dtype=dtype)


def box_downsample(img: np.ndarray, k: int) -> np.ndarray:
    """Average k x k blocks: (h*k, w*k, ...) -> (h, w, ...), reducing in float64."""
    if k == 1:
        return img
    hk, wk = img.shape[:2]
    if hk % k or wk % k:
        raise ValueError(f"image {hk}x{wk} is not a multiple of supersample {k}")
    x = np.asarray(img, dtype=np.float64).reshape(hk // k, k, wk // k, k, *img.shape[2:])
    return x.mean(axis=(1, 3)).astype(img.dtype, copy=False)


def look_at(eye, target=(0.0, 0.0, 0.0), up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) OpenGL camera-to-world matrix at ``eye`` looking at ``target``."""
    eye, target, up = (np.asarray(x, dtype=np.float64) for x in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:  # looking straight along up: pick any right vector
        right = np.cross((0.0, 1.0, 0.0), back)
    right /= np.linalg.norm(right)
    true_up = np.cross(back, right)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = right, true_up, back, eye
    return m


def hemisphere_views(n: int, *, radius: float = DEFAULT_RADIUS, seed: int = 0,
                     min_elevation_deg: float = 10.0, max_elevation_deg: float = 80.0,
                     target=(0.0, 0.0, 0.0)) -> list[np.ndarray]:
    """``n`` camera-to-world matrices on the upper hemisphere, looking at ``target``.

    Directions are uniform in solid angle over the elevation band (deterministic in ``seed``).
    """
    rng = np.random.default_rng(seed)
    zlo, zhi = (math.sin(math.radians(e)) for e in (min_elevation_deg, max_elevation_deg))
    z = rng.uniform(zlo, zhi, n)
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    s = np.sqrt(1.0 - z * z)
    dirs = np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=-1)
    return [look_at(np.asarray(target) + radius * d, target) for d in dirs]


def frame_name(file_path: str) -> str:
    """``./test/r_0`` -> ``r_0`` (the last part, extension dropped)."""
    name = Path(str(file_path)).name
    return name.rsplit(".", 1)[0] if name.endswith((".png", ".exr", ".jpg")) else name


def load_cameras(path: str | Path) -> list[Camera]:
    """Read a NeRF-synthetic ``transforms*.json``. Raises `CameraError` with one line."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise CameraError(f"cameras: file not found: {path}") from None
    except json.JSONDecodeError as e:
        raise CameraError(f"cameras: malformed JSON in {path}: {e}") from None
    return cameras_from_dict(data)


def cameras_from_dict(data) -> list[Camera]:
    if not isinstance(data, dict):
        raise CameraError("cameras: expected a JSON object with camera_angle_x and frames")
    if "camera_angle_x" not in data:
        raise CameraError("camera_angle_x: missing; expected the horizontal field of view "
                          "in radians")
    angle = data["camera_angle_x"]
    w = data.get("w", 800)
    h = data.get("h", w)
    frames = data.get("frames")
    if not isinstance(frames, list) or not frames:
        raise CameraError("frames: expected a non-empty list of frames")
    cams = []
    for idx, fr in enumerate(frames):
        if not isinstance(fr, dict) or "transform_matrix" not in fr or "file_path" not in fr:
            raise CameraError(f"frames[{idx}]: expected an object with file_path and "
                              "transform_matrix")
        try:
            m = np.asarray(fr["transform_matrix"], dtype=np.float64)
        except (TypeError, ValueError):
            raise CameraError(f"frames[{idx}].transform_matrix: expected a 4x4 matrix of "
                              "numbers") from None
        if m.shape != (4, 4):
            raise CameraError(f"frames[{idx}].transform_matrix: expected a 4x4 matrix, got "
                              f"shape {m.shape}")
        name = frame_name(fr["file_path"])
        try:
            cams.append(Camera(m, w, h, angle, name))
        except CameraError as e:
            msg = str(e)
            raise CameraError(msg if not msg.startswith(name + ".") else
                              f"frames[{idx}]." + msg[len(name) + 1:]) from None
    names = [c.name for c in cams]
    if len(set(names)) != len(names):
        raise CameraError("frames[].file_path: frame names must be unique")
    return cams


def cameras_to_dict(cameras: list[Camera], file_paths: list[str] | None = None) -> dict:
    """The NeRF-synthetic JSON structure for ``cameras`` (all share w, h, camera_angle_x)."""
    c0 = cameras[0]
    if any((c.w, c.h, c.camera_angle_x) != (c0.w, c0.h, c0.camera_angle_x) for c in cameras):
        raise CameraError("cameras: all frames of one file must share w, h and camera_angle_x")
    paths = file_paths or [f"./{c.name}" for c in cameras]
    return {
        "camera_angle_x": c0.camera_angle_x,
        "w": c0.w,
        "h": c0.h,
        "frames": [{"file_path": p, "transform_matrix": c.c2w.tolist()}
                   for p, c in zip(paths, cameras, strict=True)],
    }


def write_cameras(path: str | Path, cameras: list[Camera],
                  file_paths: list[str] | None = None) -> None:
    """Write a NeRF-synthetic ``transforms*.json`` (atomically)."""
    from core.atomic import atomic_write_text

    atomic_write_text(path, json.dumps(cameras_to_dict(cameras, file_paths), indent=2))
