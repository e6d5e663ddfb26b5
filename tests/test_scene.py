"""The scene contract of DESIGN.md: defaults, round trip, and every invalid value refused."""

import math

import pytest

from core.scene import Scene, SceneError, load_scene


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
