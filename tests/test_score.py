"""``python -m validation.score``: its numbers against an independent computation, and bad input.

Trees are written here (random linear images, a mask with the sphere, the plane and a third
object). The independent PSNR is the formula written out in numpy (the sRGB transfer function
of IEC 61966-2-1, clipping, the mean squared error over the region's pixels); the scorer's
must equal it to 0.01 dB. Its negative twin: the same formula on linear values (the wrong
definition) differs from the scorer's by more than 0.01 dB, so the comparison can tell them
apart. A perturbed prediction scores lower. Each bad input exits 2 with one line, no output.
"""

from __future__ import annotations

import csv
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.imageio import write_exr

ROOT = Path(__file__).resolve().parent.parent
H, W = 24, 32
RADIANCE = ("ambient", "diffuse", "specular", "composite")


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "validation.score", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


def srgb(x: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 encoding of values clipped to [0, 1], written out independently."""
    x = np.clip(x, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)


def independent_psnr(truth, pred, region, encode=True) -> float:
    t, p = (srgb(truth), srgb(pred)) if encode else (truth, pred)
    err = (t - p)[region]
    return 10.0 * math.log10(1.0 / float(np.mean(err.astype(np.float64) ** 2)))


def mask_image() -> np.ndarray:
    yy, xx = np.mgrid[0:H, 0:W]
    m = np.where(yy < 4, 0, 2).astype(np.float32)
    m[(yy - 12) ** 2 + (xx - 10) ** 2 < 36] = 1
    m[(yy > 14) & (xx > 22)] = 3
    return m


def frame_images(rng: np.random.Generator) -> dict[str, np.ndarray]:
    imgs = {c: rng.uniform(0.0, 1.2, (H, W, 3)).astype(np.float32) for c in RADIANCE}
    imgs["shadow"] = rng.uniform(0.0, 1.0, (H, W)).astype(np.float32)
    return imgs


def write_tree(root: Path, frames: dict[str, dict[str, np.ndarray]]) -> Path:
    for name, imgs in frames.items():
        for c, img in imgs.items():
            write_exr(root / name / f"{c}.exr", img)
    return root


@pytest.fixture()
def trees(tmp_path):
    """(truth dir, pred dir, truth images, pred images) with two frames; pred = truth + noise."""
    rng = np.random.default_rng(7)
    truth = {f"r_{i}": {**frame_images(rng), "mask": mask_image()} for i in range(2)}
    pred = {}
    for name, imgs in truth.items():
        pred[name] = {c: np.clip(imgs[c] + rng.normal(0, 0.03, imgs[c].shape), 0, None)
                      .astype(np.float32) for c in (*RADIANCE, "shadow")}
    return (write_tree(tmp_path / "truth", truth), write_tree(tmp_path / "pred", pred),
            truth, pred)


def read_rows(out: Path) -> dict[tuple[str, str, str], dict[str, str]]:
    with open(out / "metrics.csv") as f:
        return {(r["view"], r["component"], r["region"]): r for r in csv.DictReader(f)}


def region(mask: np.ndarray, name: str) -> np.ndarray:
    ids = {"sphere": 1, "plane": 2, "object_3": 3}
    return np.ones(mask.shape, bool) if name == "all" else mask == ids[name]


@pytest.mark.slow
def test_psnr_equals_an_independent_computation(trees, tmp_path):
    t_dir, p_dir, truth, pred = trees
    r = cli("--truth", str(t_dir), "--pred", str(p_dir), "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    rows = read_rows(tmp_path / "s")
    assert set(rows) == {(v, c, reg) for v in truth for c in (*RADIANCE, "shadow")
                         for reg in ("all", "sphere", "plane", "object_3")}
    for (v, c, reg), row in rows.items():
        m = region(truth[v]["mask"], reg)
        t, p = truth[v][c].astype(np.float64), pred[v][c].astype(np.float64)
        want = independent_psnr(t, p, m, encode=c != "shadow")
        assert abs(float(row["psnr"]) - want) < 0.01, (v, c, reg, row["psnr"], want)
        assert float(row["mse"]) == pytest.approx(10 ** (-want / 10), rel=1e-6)
        err = np.abs(t - p)
        assert float(row["max_abs_err"]) == pytest.approx(
            float((err.max(axis=-1) if err.ndim == 3 else err)[m].max()), rel=1e-6)
        assert int(row["pixels"]) == int(m.sum()) and row["source"] == "exr"
        assert 0.0 < float(row["ssim"]) < 1.0
    # negative twin: the wrong definition (PSNR of linear values) is told apart at 0.01 dB
    v = "r_0"
    lin = independent_psnr(truth[v]["composite"].astype(np.float64),
                           pred[v]["composite"].astype(np.float64),
                           region(truth[v]["mask"], "all"), encode=False)
    assert abs(float(rows[(v, "composite", "all")]["psnr"]) - lin) > 0.01
    html = (tmp_path / "s" / "report.html").read_text()
    assert 'id="summary-table"' in html and 'id="per-view-table"' in html
    assert html.count('src="data:image/png;base64,') == 2 * (5 * 3 + 1)


@pytest.mark.slow
def test_a_perturbed_prediction_scores_lower(trees, tmp_path):
    t_dir, p_dir, truth, pred = trees
    worse = {v: {c: (img + np.float32(0.05)).astype(np.float32) for c, img in imgs.items()}
             for v, imgs in pred.items()}
    w_dir = write_tree(tmp_path / "worse", worse)
    assert cli("--truth", str(t_dir), "--pred", str(p_dir), "--out",
               str(tmp_path / "a")).returncode == 0
    assert cli("--truth", str(t_dir), "--pred", str(w_dir), "--out",
               str(tmp_path / "b")).returncode == 0
    a, b = read_rows(tmp_path / "a"), read_rows(tmp_path / "b")
    for key in a:
        assert float(b[key]["psnr"]) < float(a[key]["psnr"]), key
        assert float(b[key]["ssim"]) <= float(a[key]["ssim"]), key
    # and the truth scored against itself is perfect
    assert cli("--truth", str(t_dir), "--pred", str(t_dir), "--out",
               str(tmp_path / "c")).returncode == 0
    assert all(math.isinf(float(r["psnr"])) and float(r["max_abs_err"]) == 0.0
               for r in read_rows(tmp_path / "c").values())


@pytest.mark.slow
def test_png_prediction_is_decoded_from_srgb(trees, tmp_path):
    """A subset of components, as 8-bit sRGB PNG: scored against the decoded linear values."""
    import imageio.v3 as iio

    t_dir, _, truth, _ = trees
    p_dir = tmp_path / "png"
    u8 = {}
    for v, imgs in truth.items():
        u8[v] = np.round(srgb(imgs["composite"].astype(np.float64)) * 255).astype(np.uint8)
        (p_dir / v).mkdir(parents=True)
        iio.imwrite(p_dir / v / "composite.png", u8[v])
    r = cli("--truth", str(t_dir), "--pred", str(p_dir), "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    rows = read_rows(tmp_path / "s")
    assert {c for _, c, _ in rows} == {"composite"}
    for v in truth:
        t = srgb(truth[v]["composite"].astype(np.float64))
        want = 10 * math.log10(1 / float(np.mean((t - u8[v] / 255.0) ** 2)))
        row = rows[(v, "composite", "all")]
        assert row["source"] == "png" and abs(float(row["psnr"]) - want) < 0.01
        assert float(row["psnr"]) > 50.0  # 8-bit rounding only


def _bad(tmp_path: Path, t_dir: Path, p_dir: Path) -> None:
    out = tmp_path / "out"
    r = cli("--truth", str(t_dir), "--pred", str(p_dir), "--out", str(out))
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert not out.exists() and not list(tmp_path.glob(".out*"))
    return lines[0]


def test_missing_frame(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    for f in (p_dir / "r_1").iterdir():
        f.unlink()
    (p_dir / "r_1").rmdir()
    assert "r_1" in _bad(tmp_path, t_dir, p_dir)


def test_extra_frame_without_truth(trees, tmp_path):
    t_dir, p_dir, truth, _ = trees
    write_tree(p_dir, {"r_9": {"composite": truth["r_0"]["composite"]}})
    assert "r_9" in _bad(tmp_path, t_dir, p_dir)


def test_size_mismatch(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    write_exr(p_dir / "r_0" / "diffuse.exr", np.zeros((H, W - 1, 3), np.float32))
    line = _bad(tmp_path, t_dir, p_dir)
    assert "diffuse.exr" in line and "size mismatch" in line


def test_unreadable_file(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    (p_dir / "r_1" / "specular.exr").write_bytes(b"not an exr file")
    line = _bad(tmp_path, t_dir, p_dir)
    assert "specular.exr" in line and "unreadable" in line


def test_no_components(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    for f in (p_dir / "r_0").iterdir():
        f.unlink()
    write_exr(p_dir / "r_0" / "depth.exr", np.zeros((H, W), np.float32))
    line = _bad(tmp_path, t_dir, p_dir)
    assert "r_0" in line and "no component" in line


def test_truth_without_mask(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    (t_dir / "r_0" / "mask.exr").unlink()
    assert "mask.exr" in _bad(tmp_path, t_dir, p_dir)


def test_truth_missing_a_component_the_prediction_gives(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    (t_dir / "r_1" / "shadow.exr").unlink()
    assert "shadow.exr" in _bad(tmp_path, t_dir, p_dir)



def png16(path: Path, a: np.ndarray) -> None:
    """A 16-bit RGB or RGBA PNG written by hand (the PNG writer at hand has no such mode)."""
    import struct
    import zlib

    h, w, c = a.shape
    raw = b"".join(b"\x00" + a[y].astype(">u2").tobytes() for y in range(h))

    def chunk(t: bytes, d: bytes) -> bytes:
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))

    ihdr = struct.pack(">IIBBBBB", w, h, 16, {3: 2, 4: 6}[c], 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr)
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.mark.slow
def test_rgba_png_and_16_bit_grey_shadow(trees, tmp_path):
    """RGBA PNG: straight colour composited over black (rgb * alpha) before decoding, as the
    dataset PNGs are; a 16-bit grey shadow PNG is taken as it is (no transfer function)."""
    import imageio.v3 as iio

    t_dir, _, truth, _ = trees
    p_dir = tmp_path / "png"
    rng = np.random.default_rng(3)
    want = {}
    for v, imgs in truth.items():
        (p_dir / v).mkdir(parents=True)
        rgb = np.round(srgb(imgs["composite"].astype(np.float64)) * 255).astype(np.uint8)
        alpha = np.where(truth[v]["mask"] > 0, 255, 0).astype(np.uint8)[..., None]
        rgb[alpha[..., 0] == 0] = rng.integers(0, 255, (int((alpha == 0).sum()), 3))
        iio.imwrite(p_dir / v / "composite.png", np.concatenate([rgb, alpha], axis=-1))
        shadow = np.round(imgs["shadow"] * 65535).astype(np.uint16)
        iio.imwrite(p_dir / v / "shadow.png", shadow)
        enc = rgb / 255.0 * (alpha / 255.0)
        t = srgb(imgs["composite"].astype(np.float64))
        want[(v, "composite")] = 10 * math.log10(1 / float(np.mean((t - enc) ** 2)))
        want[(v, "shadow")] = 10 * math.log10(
            1 / float(np.mean((imgs["shadow"].astype(np.float64) - shadow / 65535.0) ** 2)))
    r = cli("--truth", str(t_dir), "--pred", str(p_dir), "--out", str(tmp_path / "s"))
    assert r.returncode == 0, r.stderr
    rows = read_rows(tmp_path / "s")
    for (v, c), w in want.items():
        assert abs(float(rows[(v, c, "all")]["psnr"]) - w) < 0.01, (v, c)
    assert want[("r_0", "shadow")] > 90.0  # 16 bits kept: far above 8-bit rounding's ~59 dB


def test_16_bit_colour_png_is_refused(trees, tmp_path):
    """The PNG reader would keep only the high 8 bits of it: refused, not silently rounded."""
    t_dir, p_dir, truth, _ = trees
    png16(p_dir / "r_0" / "composite.png", np.zeros((H, W, 3), np.uint16))
    (p_dir / "r_0" / "composite.exr").unlink()
    line = _bad(tmp_path, t_dir, p_dir)
    assert "composite.png" in line and "16-bit" in line


def test_png_that_is_not_a_png(trees, tmp_path):
    t_dir, p_dir, _, _ = trees
    (p_dir / "r_1" / "diffuse.exr").unlink()
    (p_dir / "r_1" / "diffuse.png").write_bytes(b"GIF89a")
    line = _bad(tmp_path, t_dir, p_dir)
    assert "diffuse.png" in line and "unreadable" in line
