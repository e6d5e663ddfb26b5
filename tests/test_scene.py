"""The scene contract of DESIGN.md: defaults, round trip, and every invalid value refused."""

import math

import numpy as np
import pytest

from core.scene import CONTACT_TOL, Scene, SceneError, load_scene


def write(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


def test_defaults_are_the_contract():
    s = Scene()
    assert s.sphere.center == (0.0, 0.0, 0.5) and s.sphere.radius == 0.5
    assert s.sphere.albedo == (0.8, 0.7, 0.05)
    assert (s.sphere.specular, s.sphere.shininess) == (0.4, 20.0)
    assert (s.plane.height, s.plane.extent, s.plane.albedo) == (0.0, 4.0, (0.8, 0.8, 0.8))
    assert s.light.position == (0.0, 2.5, 1.5) and s.light.intensity == (8.0, 8.0, 8.0)
    assert s.ambient.radiance == (0.05, 0.05, 0.05)


def test_empty_file_gives_defaults(tmp_path):
    assert load_scene(write(tmp_path, "")) == Scene()


def test_default_scene_file_matches_defaults():
    assert load_scene("scenes/default.toml") == Scene()


def test_toml_round_trip(tmp_path):
    s = Scene().replace(sphere_center=(0.3, -0.2, 1.0), sphere_radius=0.25,
                        light_position=(1.0, 2.0, 3.0), plane_height=0.5)
    assert load_scene(write(tmp_path, s.to_toml())) == s
    assert s.key != Scene().key and s.key == load_scene(write(tmp_path, s.to_toml())).key


def test_scene_is_frozen():
    with pytest.raises(AttributeError):
        Scene().sphere.radius = 2.0  # type: ignore[misc]


def test_replace_rejects_unknown_field():
    with pytest.raises(SceneError, match="^light_colour: unknown field"):
        Scene().replace(light_colour=(1, 1, 1))


@pytest.mark.parametrize("text, match", [
    ("[sphere]\ncolour = [1, 0, 0]", r"^sphere\.colour: unknown key; expected one of center"),
    ("[camera]\nfov = 1", r"^camera: unknown section"),
    ("[sphere]\nradius = 'big'", r"^sphere\.radius: expected a number, got 'big'"),
    ("[sphere]\nradius = true", r"^sphere\.radius: expected a number"),
    ("[sphere]\ncenter = [0, 0]", r"^sphere\.center: expected a list of 3 numbers, got 2"),
    ("[sphere]\ncenter = 1.0", r"^sphere\.center: expected a list of 3 numbers"),
    ("[sphere]\nradius = nan", r"^sphere\.radius: expected a finite number, got nan"),
    ("[light]\nintensity = [8, inf, 8]", r"^light\.intensity\[1\]: expected a finite number"),
    ("[sphere]\nalbedo = [0.5, -0.1, 0.2]", r"^sphere\.albedo\[1\]: expected a number >= 0"),
    ("[plane]\nalbedo = [0.5, 1.5, 0.2]", r"^plane\.albedo\[1\]: expected a number <= 1"),
    ("[sphere]\nradius = 0", r"^sphere\.radius: expected a number > 0"),
    ("[sphere]\nspecular = -1", r"^sphere\.specular: expected a number >= 0"),
    ("[sphere]\nshininess = 0.5", r"^sphere\.shininess: expected a number >= 1"),
    ("[plane]\nextent = -4", r"^plane\.extent: expected a number > 0"),
    ("[ambient]\nradiance = [0, 0, -1]", r"^ambient\.radiance\[2\]: expected a number >= 0"),
    ("[sphere]\ncenter = [0, 0, 0.2]", r"^sphere\.center: sphere below the plane"),
    ("[plane]\nheight = 0.1", r"^sphere\.center: sphere below the plane"),
    ("[light]\nposition = [0, 0, 0.7]", r"^light\.position: inside the sphere"),
    ("[light]\nposition = [3, 0, -1]", r"^light\.position: not above the plane"),
    ("[light]\nposition = [3, 0, 0]", r"^light\.position: not above the plane"),
    ("[sphere\nradius = 1", r"^scene: malformed TOML"),
    ("sphere = 3", r"^sphere: expected a table"),
])
def test_invalid_scene_names_the_field(tmp_path, text, match):
    with pytest.raises(SceneError, match=match) as e:
        load_scene(write(tmp_path, text))
    assert "\n" not in str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(SceneError, match=r"^scene: file not found: .*nope\.toml"):
        load_scene(tmp_path / "nope.toml")


def test_resting_sphere_and_light_just_outside_are_valid():
    s = Scene().replace(sphere_center=(0.0, 0.0, 0.5), light_position=(0.0, 0.0, 1.0 + 1e-6))
    assert math.isclose(s.sphere.center[2] - s.sphere.radius, s.plane.height)


def _resting(radius: float, height: float) -> str:
    """A sphere resting on the plane as ``relight fit`` writes it (center.z = height +
    radius), every number rounded to 6 significant digits as a user might."""
    cz = height + radius
    return (f"[sphere]\ncenter = [0.1, -0.2, {cz:.6g}]\nradius = {radius:.6g}\n"
            f"[plane]\nheight = {height:.6g}\n[light]\nposition = [0, 30, 30]\n")


def test_a_resting_sphere_rounded_to_6_digits_still_loads(tmp_path):
    rng = np.random.default_rng(0)
    cases = [(0.5, -0.00108426), (0.4987654321, -0.001084263), (0.123456789, 0.987654321),
             (2.0, -1.2345678), (0.25, 0.0)]
    cases += [(float(r), float(h)) for r, h in zip(10 ** rng.uniform(-2, 1, 300),
                                                   rng.uniform(-2, 2, 300), strict=True)]
    old_rule_refuses = 0
    for r, h in cases:
        s = load_scene(write(tmp_path, _resting(r, h)))
        bottom = s.sphere.center[2] - s.sphere.radius
        old_rule_refuses += bottom < s.plane.height - 1e-12
        assert s.plane.height - bottom <= CONTACT_TOL * (abs(s.sphere.center[2])
                                                         + s.sphere.radius + abs(s.plane.height))
    assert old_rule_refuses > 0  # the cases reach the tolerance, which 1e-12 did not allow


def test_a_sinking_sphere_is_refused_and_the_message_shows_the_difference(tmp_path):
    text = ("[sphere]\ncenter = [0, 0, 0.6234]\nradius = 0.5\n"
            "[plane]\nheight = 0.123456789\n")
    with pytest.raises(SceneError) as e:
        load_scene(write(tmp_path, text))
    assert str(e.value) == (
        "sphere.center: sphere below the plane (center.z - radius = 0.1234 < plane.height = "
        "0.123456789); expected center.z >= height + radius")
    # just within the tolerance loads, just beyond it is refused
    h, r = 0.123456789, 0.5
    size = (h + r) + r + h
    for gap, ok in ((0.99 * CONTACT_TOL * size, True), (1.01 * CONTACT_TOL * size, False)):
        def make(gap=gap):
            return Scene().replace(plane_height=h, sphere_radius=r,
                                   sphere_center=(0.0, 0.0, h + r - gap))
        if ok:
            assert make().sphere.center[2] == h + r - gap
        else:
            with pytest.raises(SceneError, match=r"^sphere\.center: sphere below the plane"):
                make()
