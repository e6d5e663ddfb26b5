"""EXR/PNG files, the sRGB curve and atomic output folders."""

import numpy as np
import pytest

from core.atomic import staged_dir
from core.imageio import read_exr, srgb_decode, srgb_encode, write_exr, write_png


def test_srgb_matches_iec_61966_2_1():
    # IEC 61966-2-1: linear 0.5 -> 0.735357, 0.0031308 -> 0.04045 (the knee), 1 -> 1
    np.testing.assert_allclose(srgb_encode(np.array([0.0, 0.0031308, 0.5, 1.0, 2.0])),
                               [0.0, 0.04045, 0.735357, 1.0, 1.0], atol=2e-6)
    x = np.linspace(0, 1, 101)
    np.testing.assert_allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)


@pytest.mark.parametrize("shape", [(5, 7), (5, 7, 3)])
def test_exr_round_trip_is_exact_float32(tmp_path, shape):
    img = np.random.default_rng(0).normal(size=shape).astype(np.float32)
    write_exr(tmp_path / "a.exr", img)
    np.testing.assert_array_equal(read_exr(tmp_path / "a.exr"), img)
    assert [p.name for p in tmp_path.iterdir()] == ["a.exr"]  # no temporary left


def test_png_preview(tmp_path):
    import imageio.v3 as iio

    write_png(tmp_path / "p.png", np.full((4, 4, 3), 0.5, np.float32))
    assert iio.imread(tmp_path / "p.png")[0, 0, 0] == round(0.735357 * 255)


def test_staged_dir_keeps_old_output_on_failure(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("kept")
    with pytest.raises(RuntimeError), staged_dir(out) as stage:
        (stage / "half.txt").write_text("x")
        raise RuntimeError("boom")
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
    with staged_dir(out) as stage:
        (stage / "a").mkdir()
        (stage / "a" / "new.txt").write_text("n")
    assert (out / "old.txt").read_text() == "kept" and (out / "a" / "new.txt").exists()


def test_staged_dir_creates_new_output(tmp_path):
    with staged_dir(tmp_path / "fresh") as stage:
        (stage / "f").write_text("1")
    assert (tmp_path / "fresh" / "f").read_text() == "1"


def test_atomic_writes_get_the_umask_mode_and_keep_an_existing_one(tmp_path):
    """mkstemp / mkdtemp make 0600 / 0700; what lands is what open() / mkdir() would give."""
    import os

    from core.atomic import DIR_MODE, FILE_MODE, atomic_write_text

    atomic_write_text(tmp_path / "new.txt", "x")
    assert (tmp_path / "new.txt").stat().st_mode & 0o777 == FILE_MODE
    (tmp_path / "old.sh").write_text("")
    os.chmod(tmp_path / "old.sh", 0o750)
    atomic_write_text(tmp_path / "old.sh", "y")
    assert (tmp_path / "old.sh").stat().st_mode & 0o777 == 0o750
    with staged_dir(tmp_path / "out") as stage:
        (stage / "f").write_text("1")
    assert (tmp_path / "out").stat().st_mode & 0o777 == DIR_MODE
    # the twin: the temporary file as mkstemp makes it (what landed before) is private
    import tempfile

    fd, tmp = tempfile.mkstemp(dir=tmp_path)
    os.close(fd)
    assert os.stat(tmp).st_mode & 0o777 == 0o600 != FILE_MODE
