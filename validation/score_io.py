"""Reading the two trees `validation.score` compares: a reference render and a prediction.

A tree is ``DIR/<frame>/<component>.exr`` (float32 linear, the layout ``python -m reference
render`` writes). The truth must be such a tree with a ``mask.exr`` per frame (object ids:
0 none, 1 sphere, 2 plane, 3, 4, ... other objects). A prediction may give any subset of the
components ``ambient``, ``diffuse``, ``specular``, ``composite``, ``shadow``, each as EXR or,
when there is no EXR of that name, as a PNG (8 bit, or 16-bit grey; 16 bit with colour or
alpha is refused: the PNG reader keeps only its high 8 bits): colour PNGs are decoded from sRGB
to linear (an alpha channel is composited over black first, ``rgb * alpha``, as the dataset
PNGs are), a ``shadow`` PNG is read as plain values in [0, 1]. Grey radiance is repeated to
three channels; a shadow with three equal channels is reduced to one. Other files are
ignored. Every failure is a `core.cli.UserError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.cli import UserError
from core.imageio import read_exr, srgb_decode
from validation.metrics import COMPONENTS

MASK = "mask"


def frames(root: Path, what: str) -> list[str]:
    """Sorted names of the frame folders under ``root`` (those holding an image)."""
    if not root.is_dir():
        raise UserError(f"--{what}: {root} is not a folder")
    names = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")
                   and any(q.suffix in (".exr", ".png") for q in p.iterdir()))
    if not names:
        raise UserError(f"--{what}: no frame folders (<frame>/<component>.exr) in {root}")
    return names


def check_frames(truth: list[str], pred: list[str]) -> None:
    """The two trees must hold the same frames: the first one missing from either is named."""
    for name in truth:
        if name not in pred:
            raise UserError(f"--pred: frame {name!r} of the truth is missing")
    for name in pred:
        if name not in truth:
            raise UserError(f"--truth: frame {name!r} of the prediction is missing")


def component_files(folder: Path) -> dict[str, Path]:
    """{component: file} of the components in ``folder`` (EXR before PNG), in `COMPONENTS`
    order; {} when it holds none (or is no folder)."""
    found = {}
    for c in COMPONENTS:
        for ext in (".exr", ".png"):
            if (folder / f"{c}{ext}").is_file():
                found[c] = folder / f"{c}{ext}"
                break
    return found


def components(folder: Path) -> dict[str, Path]:
    """{component: file} of the components a prediction frame gives (EXR before PNG)."""
    found = component_files(folder)
    if not found:
        raise UserError(f"--pred: {folder} has no component image (expected one of "
                        f"{', '.join(f'{c}.exr' for c in COMPONENTS)}, or .png)")
    return found


def _png_header(path: Path) -> tuple[int, int]:
    """(bit depth, colour type) from the IHDR chunk."""
    head = path.read_bytes()[:26]
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        raise UserError(f"{path}: unreadable: not a PNG file")
    return head[24], head[25]


def _read_png(path: Path, component: str) -> np.ndarray:
    import imageio.v3 as iio

    depth, colour = _png_header(path)
    if depth == 16 and colour in (2, 4, 6):  # Pillow would silently drop the low 8 bits
        raise UserError(f"{path}: a 16-bit PNG with colour or alpha is read at 8 bits only; "
                        "write it as EXR (float32 linear) or as an 8-bit sRGB PNG")
    raw = np.asarray(iio.imread(path))
    if raw.dtype == np.uint8:
        x = raw.astype(np.float64) / 255.0
    elif raw.dtype == np.uint16:
        x = raw.astype(np.float64) / 65535.0
    else:
        raise UserError(f"{path}: unreadable: PNG of type {raw.dtype}; expected 8 or 16 bit")
    if x.ndim == 3 and x.shape[2] in (2, 4):  # grey or colour with alpha: over black
        x = x[..., :-1] * x[..., -1:]
    if x.ndim == 3 and x.shape[2] == 1:
        x = x[..., 0]
    return x if component == "shadow" else srgb_decode(x)


def read_image(path: Path, component: str) -> np.ndarray:
    """(h, w, 3) float64 linear for radiance, (h, w) for ``shadow`` and ``mask``."""
    try:
        img = (_read_png(path, component) if path.suffix == ".png"
               else np.asarray(read_exr(path), dtype=np.float64))
    except UserError:
        raise
    except Exception as e:  # OpenEXR and imageio raise many kinds on a damaged file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise UserError(f"{path}: unreadable: {msg}") from None
    if component in ("shadow", MASK):
        if img.ndim == 3:
            if img.shape[2] != 3 or not np.array_equal(img, img[..., :1].repeat(3, axis=2)):
                raise UserError(f"{path}: {component} must have one channel, got shape "
                                f"{img.shape}")
            img = img[..., 0]
    elif img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim not in (2, 3) or (img.ndim == 3 and img.shape[2] != 3):
        raise UserError(f"{path}: expected (h, w) or (h, w, 3), got shape {img.shape}")
    return img


def truth_frame(folder: Path, wanted: list[str]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """({component: image} for ``wanted``, mask (h, w)) of one truth frame, EXR only."""
    mask_path = folder / f"{MASK}.exr"
    if not mask_path.is_file():
        raise UserError(f"--truth: {mask_path} is missing (regions come from the truth's mask)")
    mask = read_image(mask_path, MASK)
    imgs = {}
    for c in wanted:
        p = folder / f"{c}.exr"
        if not p.is_file():
            raise UserError(f"--truth: {p} is missing")
        imgs[c] = read_image(p, c)
        if imgs[c].shape[:2] != mask.shape:
            raise UserError(f"--truth: {p} is {imgs[c].shape[1]}x{imgs[c].shape[0]}, its "
                            f"mask {mask.shape[1]}x{mask.shape[0]}")
    return imgs, mask


def pred_frame(files: dict[str, Path], truth: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """{component: image} of one prediction frame, each the size of the truth's."""
    out = {}
    for c, p in files.items():
        img = read_image(p, c)
        t = truth[c]
        if img.shape != t.shape:
            raise UserError(f"--pred: {p} is {img.shape[1]}x{img.shape[0]}, the truth's "
                            f"{t.shape[1]}x{t.shape[0]} (size mismatch)")
        out[c] = img
    return out


# -- a benchmark (`python -m reference benchmark`) and the predictions for it ------------------
BENCH_FILES = ("conditions.json", "transforms_test.json")


def benchmark(root: Path) -> tuple[list[str], list[str]]:
    """(condition names, evaluation view names) of the benchmark at ``root``; a
    `core.cli.UserError` naming ``--benchmark`` when it is not one."""
    import json

    from core.cameras import frame_name

    if not root.is_dir():
        raise UserError(f"--benchmark: {root} is not a folder")
    for f in BENCH_FILES:
        if not (root / f).is_file():
            raise UserError(f"--benchmark: {root} is not a benchmark (no {f}; "
                            "`python -m reference benchmark` writes one)")
    try:
        conds = [c["name"] for c in json.loads((root / "conditions.json").read_text())]
        views = [frame_name(f["file_path"])
                 for f in json.loads((root / "transforms_test.json").read_text())["frames"]]
    except (ValueError, KeyError, TypeError) as e:
        raise UserError(f"--benchmark: {root} is not a benchmark (conditions.json or "
                        f"transforms_test.json unreadable: {e})") from None
    if not conds or not views:
        raise UserError(f"--benchmark: {root} is not a benchmark (no conditions or no views)")
    for c in conds:
        if not (root / "test" / c).is_dir():
            raise UserError(f"--benchmark: {root / 'test' / c} is missing (the truth of "
                            f"condition {c!r})")
    return conds, views


def prediction(pred_dir: Path, condition: str, view: str) -> dict[str, Path]:
    """{component: file} a prediction gives for one condition and view: the components of
    ``<condition>/<view>/`` (`components`), and ``<condition>/<view>.exr`` or ``.png`` as
    the composite where that folder does not hold one; {} when there is none."""
    found = component_files(pred_dir / condition / view)
    if "composite" not in found:
        for ext in (".exr", ".png"):
            p = pred_dir / condition / f"{view}{ext}"
            if p.is_file():
                found["composite"] = p
                break
    return dict(sorted(found.items(), key=lambda kv: COMPONENTS.index(kv[0])))


def check_finite(img: np.ndarray, path: Path) -> np.ndarray:
    """``img`` unchanged, or a `core.cli.UserError` naming ``path`` if it holds NaN or inf."""
    bad = ~np.isfinite(img)
    if bad.any():
        raise UserError(f"--pred: {path} holds {int(bad.sum())} non-finite value(s) (NaN or "
                        "inf); a benchmark prediction must be finite")
    return img
