"""Meshes in the scene file: the PLY reader, the placement, the refusals, the generator."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.mesh import angle_weighted_normals
from core.ply import PlyError, read_ply, write_ply
from core.scene import Scene, SceneError, load_scene

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"

# A unit square pyramid standing on z = 0: four triangles and the square base as one quad.
PYRAMID_V = np.array([[-0.5, -0.5, 0.0], [0.5, -0.5, 0.0], [0.5, 0.5, 0.0], [-0.5, 0.5, 0.0],
                      [0.0, 0.0, 1.0]])
PYRAMID_POLYS = [[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [3, 2, 1, 0]]


def ascii_ply(path: Path, with_normals: bool = False) -> Path:
    head = ["ply", "format ascii 1.0", "comment a pyramid", f"element vertex {len(PYRAMID_V)}",
            "property float x", "property float y", "property float z"]
    if with_normals:
        head += ["property float nx", "property float ny", "property float nz"]
    head += ["property uchar red", f"element face {len(PYRAMID_POLYS)}",
             "property list uchar int vertex_indices", "end_header"]
    rows = [" ".join(f"{x:g}" for x in v) + (" 0 0 1" if with_normals else "") + " 200"
            for v in PYRAMID_V]
    rows += [f"{len(p)} " + " ".join(map(str, p)) for p in PYRAMID_POLYS]
    path.write_text("\n".join(head + rows) + "\n")
    return path


def scene_text(mesh: str, extra: str = "") -> str:
    return f'[[mesh]]\nfile = "{mesh}"\n{extra}\n'


def test_ascii_ply_with_a_quad_is_split_into_triangles(tmp_path):
    v, f, n = read_ply(ascii_ply(tmp_path / "p.ply"))
    np.testing.assert_array_equal(v, PYRAMID_V)
    assert n is None
    np.testing.assert_array_equal(f[-2:], [[3, 2, 1], [3, 1, 0]])
    assert f.shape == (6, 3)


def test_binary_round_trip_and_big_endian(tmp_path):
    v, f, _ = read_ply(ascii_ply(tmp_path / "p.ply"))
    nrm = angle_weighted_normals(v, f)
    data = write_ply(tmp_path / "b.ply", v, f, nrm)
    v2, f2, n2 = read_ply(tmp_path / "b.ply")
    np.testing.assert_array_equal(v2, v.astype(np.float32))
    np.testing.assert_array_equal(f2, f)
    np.testing.assert_allclose(n2, nrm, atol=1e-7)
    # the same data big endian, with a list property of short counts to read sequentially
    head = data[:data.index(b"end_header")].decode().replace("binary_little_endian",
                                                             "binary_big_endian")
    head = head.replace("list uchar int", "list ushort int") + "end_header\n"
    vert = np.frombuffer(data, "<f4", len(v) * 6, data.index(b"end_header\n") + 11)
    body = vert.astype(">f4").tobytes() + b"".join(
        np.array([3], ">u2").tobytes() + np.asarray(t, ">i4").tobytes() for t in f)
    (tmp_path / "be.ply").write_bytes(head.encode() + body)
    v3, f3, _ = read_ply(tmp_path / "be.ply")
    np.testing.assert_array_equal(v3, v2)
    np.testing.assert_array_equal(f3, f)


def test_mesh_is_placed_and_normals_follow(tmp_path):
    ascii_ply(tmp_path / "p.ply", with_normals=True)
    (tmp_path / "s.toml").write_text(scene_text(
        "p.ply", "translate = [1.0, 2.0, 0.0]\nrotate_z_deg = 90.0\nscale = 0.5"))
    s = load_scene(tmp_path / "s.toml")
    m = s.meshes[0]
    # R_z(90) (0.5 v) + t: (x, y) -> (-y, x)
    want = np.stack([-0.5 * PYRAMID_V[:, 1] + 1.0, 0.5 * PYRAMID_V[:, 0] + 2.0,
                     0.5 * PYRAMID_V[:, 2]], axis=-1)
    np.testing.assert_allclose(m.vertices, want, atol=1e-12)
    np.testing.assert_allclose(m.normals, np.tile([0.0, 0.0, 1.0], (5, 1)), atol=1e-12)
    assert m.has_normals and not m.vertices.flags.writeable
    assert [(o.id, o.kind, o.name) for o in s.objects()][2] == (3, "mesh", "mesh[0]")
    assert (m.albedo, m.specular, m.shininess) == ((0.2, 0.6, 0.3), 0.3, 15.0)
    # equal scenes from the same file, a different one when the placement changes
    assert load_scene(tmp_path / "s.toml") == s
    assert load_scene(tmp_path / "s.toml").key == s.key
    (tmp_path / "t.toml").write_text(scene_text("p.ply", "translate = [1.0, 2.0, 0.1]"))
    assert load_scene(tmp_path / "t.toml") != s


def test_normals_without_ply_normals_are_angle_weighted():
    """A right-angled corner: the three faces at the apex of a cube corner have angles
    90 degrees each, so the apex normal is (1, 1, 1)/sqrt 3 whatever the face areas."""
    v = np.array([[0.0, 0, 0], [2.0, 0, 0], [0, 1.0, 0], [0, 0, 3.0]])
    f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2]])
    n = angle_weighted_normals(v, f)
    np.testing.assert_allclose(n[0], -np.ones(3) / np.sqrt(3.0), atol=1e-12)
    # area weighting (the plain sum of cross products) would not give the diagonal
    area = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]).sum(axis=0)
    assert np.abs(area / np.linalg.norm(area) + np.ones(3) / np.sqrt(3.0)).max() > 0.1


def test_scene_round_trip_with_mesh_and_spheres(tmp_path):
    s = load_scene(SCENES / "torus.toml")
    (tmp_path / "x.toml").write_text(s.to_toml())
    assert load_scene(tmp_path / "x.toml") == s
    t = load_scene(SCENES / "two_spheres.toml")
    (tmp_path / "y.toml").write_text(t.to_toml())
    assert load_scene(tmp_path / "y.toml") == t and len(t.spheres) == 2
    # a one-sphere scene keeps its old dictionary exactly
    assert set(Scene().to_dict()) == {"sphere", "plane", "light", "ambient"}


@pytest.mark.parametrize("ply, extra, match", [
    (None, "", r"^mesh\[0\]\.file: cannot read the PLY mesh 'p\.ply': file not found"),
    (b"hello world", "", r"^mesh\[0\]\.file: cannot read .*: not a PLY file"),
    (b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
     b"property float y\nproperty float z\nend_header\n" + bytes(20), "",
     r"^mesh\[0\]\.file: .*file ends inside the data"),
    (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
     b"property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
     b"0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n", "", r"^mesh\[0\]\.file: .*face index out of range"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n0 0 zero\n", "", r"^mesh\[0\]\.file: .*malformed data"),
    (b"ply\nformat ascii 2.0\nend_header\n", "", r"^mesh\[0\]\.file: .*unsupported format"),
    ("ok", "colour = [1, 0, 0]", r"^mesh\[0\]\.colour: unknown key; expected one of file"),
    ("ok", "scale = 0", r"^mesh\[0\]\.scale: expected a number > 0"),
    ("ok", "albedo = [0.1, 2, 0]", r"^mesh\[0\]\.albedo\[1\]: expected a number <= 1"),
    ("ok", "translate = [0, 0, -0.1]", r"^mesh\[0\]\.translate: mesh below the plane"),
])
def test_mesh_errors_name_the_field(tmp_path, ply, extra, match):
    if ply == "ok":
        ascii_ply(tmp_path / "p.ply")
    elif ply is not None:
        (tmp_path / "p.ply").write_bytes(ply)
    (tmp_path / "s.toml").write_text(scene_text("p.ply", extra))
    with pytest.raises(SceneError, match=match) as e:
        load_scene(tmp_path / "s.toml")
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("text, match", [
    ("[[mesh]]\nscale = 1", r"^mesh\[0\]\.file: missing"),
    ('[[mesh]]\nfile = 3', r"^mesh\[0\]\.file: expected a path"),
    ("[sphere]\ncenter = [3, 3, 0.5]\n[light]\nposition = [0.1, 0.3, 0.2]\n"
     + scene_text("torus.ply", "translate = [0, 0, 0.2]"),
     r"^light\.position: inside the bounding box of mesh\[0\]"),
    ("sphere = []", r"^sphere: expected at least one sphere"),
    ("[[sphere]]\n[[sphere]]\nradius = 'x'", r"^sphere\[1\]\.radius: expected a number"),
    ("[[sphere]]\n[[sphere]]\ncolour = 1", r"^sphere\[1\]\.colour: unknown key"),
    ("[[sphere]]\n[[sphere]]\ncenter = [2, 0, 0.1]\nradius = 0.2",
     r"^sphere\[1\]\.center: sphere below the plane"),
    ("[[sphere]]\n[[sphere]]\ncenter = [0, 2.5, 1.5]\nradius = 0.2",
     r"^light\.position: inside sphere\[1\]"),
    ("[[sphere]]\ncenter = [0, 0, 0.2]\n[[sphere]]\ncenter = [2, 0, 1]",
     r"^sphere\.center: sphere below the plane"),
])
def test_more_objects_errors_name_the_field(tmp_path, text, match):
    if "torus.ply" in text:
        (tmp_path / "torus.ply").write_bytes((SCENES / "torus.ply").read_bytes())
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(SceneError, match=match) as e:
        load_scene(tmp_path / "s.toml")
    assert "\n" not in str(e.value)


def test_light_just_outside_the_bounding_box_is_valid(tmp_path):
    """The negative twin of the bounding-box refusal: 1e-3 above the torus top is fine."""
    (tmp_path / "torus.ply").write_bytes((SCENES / "torus.ply").read_bytes())
    (tmp_path / "s.toml").write_text("[sphere]\ncenter = [3, 3, 0.5]\n"
                                     "[light]\nposition = [0.1, 0.3, 0.401]\n" + scene_text(
        "torus.ply", "translate = [0, 0, 0.2]"))
    s = load_scene(tmp_path / "s.toml")
    assert s.meshes[0].bounds[1][2] < 0.401


def test_generator_reproduces_the_committed_torus(tmp_path):
    out = tmp_path / "torus.ply"
    r = subprocess.run([sys.executable, "-m", "scripts.make_mesh", "--out", str(out)],
                       capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    committed = (SCENES / "torus.ply").read_bytes()
    assert out.read_bytes() == committed
    assert len(committed) <= 1 << 20
    v, f, n = read_ply(out)
    # on the torus: distance from the tube's centre circle is the tube radius 0.2
    ring = np.hypot(v[:, 0], v[:, 1]) - 0.5
    np.testing.assert_allclose(np.hypot(ring, v[:, 2]), 0.2, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)


@pytest.mark.parametrize("args, match", [
    (["--minor", "0.6"], "--minor: expected 0 < minor < major"),
    (["--segments", "2"], "--segments: expected an integer in [3, 4096]"),
    (["--segments", "4000", "--rings", "4000"], "--segments: the mesh would take"),
])
def test_generator_refuses_bad_arguments(tmp_path, args, match):
    r = subprocess.run([sys.executable, "-m", "scripts.make_mesh", "--out", str(tmp_path / "t.ply"),
                        *args], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 2 and match in r.stderr and r.stderr.count("\n") == 1
    assert not (tmp_path / "t.ply").exists()


def test_loading_a_mesh_scene_imports_neither_mitsuba_nor_torch():
    code = ("import sys; from core.scene import load_scene; load_scene('scenes/torus.toml'); "
            "print('mitsuba' in sys.modules, 'torch' in sys.modules, 'drjit' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120, env={"PYTHONPATH": str(ROOT)})
    assert r.stdout.split() == ["False", "False", "False"], r.stderr


def test_ply_errors_are_ply_errors(tmp_path):
    with pytest.raises(PlyError, match="no face element"):
        (tmp_path / "v.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\n"
                                         b"property float x\nproperty float y\n"
                                         b"property float z\nend_header\n0 0 0\n")
        read_ply(tmp_path / "v.ply")
