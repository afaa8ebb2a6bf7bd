"""A scene file's derived camera, light and exposure are within the request's bounds for any scale and
shape (property test over random boxes, flat and thin scenes, tiny and huge ones, far from the origin),
for every light type derived from them; and the loader's own checks (bounds, references outside the
folder, degenerate geometry) in the project's words."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from renderer.errors import RequestError
from renderer.request import parse_request
from renderer.scenes import load_scene_file
from renderer.scenes.model import MAX_COORDINATE, SceneLimits
from renderer.scenes.presets import derived_view

EVERY_LIGHT = {"lights": [{"type": "spot"}, {"type": "point"}, {"type": "directional"}]}


@st.composite
def scenes(draw) -> np.ndarray:
    """Triangles (T, 3, 3): a random box shape (some axes flat or thin), scale, rotation and offset."""
    scale = 10.0 ** draw(st.floats(-2.5, 4.5))
    extent = np.array([draw(st.sampled_from([0.0, 1e-4, 0.01, 0.3, 1.0])) if draw(st.booleans()) else 1.0
                       for _ in range(3)])
    if np.count_nonzero(extent > 1e-3) < 2:  # a triangle has an area in two directions at least
        extent[np.argsort(extent)[-2:]] = 1.0
    count = draw(st.integers(1, 12))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    corners = rng.random((count, 3, 3)) * extent * scale
    if draw(st.booleans()):  # turned: a tilted floor is not flat along any axis
        angle = draw(st.floats(0.0, math.pi))
        turn = np.array([[1, 0, 0], [0, math.cos(angle), -math.sin(angle)], [0, math.sin(angle), math.cos(angle)]])
        corners = corners @ turn.T
    room = MAX_COORDINATE - 2.0 * float(np.abs(corners).max())
    offset = np.array([draw(st.floats(-1.0, 1.0)) for _ in range(3)]) * max(room, 0.0) * 0.5
    return corners + offset


@settings(max_examples=300, deadline=None)
@given(scenes())
def test_derived_defaults_are_within_the_request_bounds_for_any_scene(triangles):
    camera, light, exposure = derived_view(triangles)
    request = parse_request(EVERY_LIGHT)
    resolved = request.resolve_camera(camera)  # raises naming the field for a bound it breaks
    lights = request.resolve_lights(light)
    assert all(math.isfinite(v) for v in (*resolved.position, *resolved.target, *resolved.up))
    for derived in lights:
        for value in np.ravel([getattr(derived, key) for key in derived.vectors]):
            assert math.isfinite(value)
    assert -20.0 <= exposure <= 20.0
    # The spot sees the scene's centre: it is not behind the light or outside its cone.
    centre = (triangles.reshape(-1, 3).min(axis=0) + triangles.reshape(-1, 3).max(axis=0)) / 2
    axis = np.subtract(light.target, light.position)
    to_centre = centre - np.asarray(light.position)
    if np.linalg.norm(to_centre) > 1e-9 * max(np.linalg.norm(axis), 1.0):
        cosine = axis @ to_centre / (np.linalg.norm(axis) * np.linalg.norm(to_centre))
        assert cosine >= math.cos(math.radians(light.cutoff_deg)) - 1e-9


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path


def test_a_flat_or_huge_scene_file_gets_defaults_within_the_bounds(tmp_path):
    s = 2000.0
    box = "".join(f"v {x} {y} {z}\n" for x in (0, s) for y in (0, s) for z in (0, s))
    scaled = load_scene_file(write(tmp_path, "box.obj", box + "f 1 2 4 3\nf 5 7 8 6\nf 1 5 6 2\n"))
    flat = load_scene_file(write(tmp_path, "quad.obj", "v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nf 1 4 3 2\n"))
    for scene in (scaled, flat):
        request = parse_request(EVERY_LIGHT)
        request.resolve_camera(scene.default_camera)
        request.resolve_lights(scene.default_light)
    assert scaled.default_light.intensity[0] <= 1e6 and scaled.default_exposure > 0  # made up by exposure
    assert flat.default_light.position[1] > 0 and flat.default_camera.position[1] > 0  # above the floor


@pytest.mark.parametrize(("text", "words"), [
    ("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n", "no triangle with an area"),
    ("v 0 0 0\nv 1e6 0 0\nv 0 1 0\nf 1 2 3\n", "beyond"),
    ("v 0 0 0\n" * 20 + "f 1 2 3\n", "ISM_MAX_SCENE_VERTICES"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf " + " ".join(["1", "2", "3"] * 10) + "\n", "ISM_MAX_SCENE_TRIANGLES"),
])
def test_a_scene_file_the_loader_refuses_is_named_with_the_reason(tmp_path, text, words):
    limits = SceneLimits(max_vertices=10, max_triangles=10)
    with pytest.raises(RequestError) as refused:
        load_scene_file(write(tmp_path, "bad.obj", text), limits)
    assert refused.value.field == "scene" and words in refused.value.reason
    assert str(tmp_path) not in refused.value.reason


def test_material_libraries_and_glTF_files_outside_the_scene_folder_are_not_read(tmp_path):
    (tmp_path / "outside.mtl").write_text("newmtl red\nKd 1 0 0\n")
    inner = tmp_path / "scene"
    inner.mkdir()
    obj = write(inner, "a.obj", "mtllib ../outside.mtl\nusemtl red\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    assert all(m.albedo != (1.0, 0.0, 0.0) for m in load_scene_file(obj).materials)
    gltf = write(inner, "b.gltf", '{"asset": {"version": "2.0"}, "images": [{"uri": "../../x.png"}]}')
    with pytest.raises(RequestError, match="outside its folder") as refused:
        load_scene_file(gltf)
    assert str(tmp_path) not in refused.value.reason


@pytest.mark.parametrize("relative", ["cornell/CornellBox-Original.obj", "cornell/CornellBox-Sphere.obj",
                                      "sibenik/sibenik.obj", "sponza/sponza.glb"])
def test_each_hand_set_light_is_inside_its_scene(relative):
    """A preset copied from another scene had put the light above the CornellBox-Sphere's ceiling: its
    every frame was black."""
    from conftest import requires_scene

    from renderer.scenes.presets import SCENE_PRESETS

    path = requires_scene(relative)
    scene = load_scene_file(path)
    light = SCENE_PRESETS[path.stem.lower()].light
    low, high = scene.bounds
    margin = 0.01 * float(np.linalg.norm(high - low))
    assert np.all(np.asarray(light.position) > low + margin) and np.all(np.asarray(light.position) < high - margin), \
        (light.position, low, high)


@pytest.mark.parametrize("relative", ["cornell/CornellBox-Original.obj", "cornell/CornellBox-Sphere.obj"])
def test_the_cornell_box_files_are_lit_by_their_default_light(renderer, relative):
    from conftest import requires_scene

    requires_scene(relative)
    direct = renderer.render(parse_request({"scene": relative, "width": 48, "height": 48, "vpl_count": 16,
                                            "view": "direct"})).linear
    assert (direct.max(axis=2) > 0).mean() > 0.2  # the floor, the walls and the objects, not one line



def test_mostly_specular_materials_are_named_in_the_scenes_notes(renderer, tmp_path):
    """A mirror sphere (Kd 0.01, Ks 0.95) renders black in a Lambertian renderer: the scene says so, in
    its defaults and in every frame's info (the page shows it with the credits), rather than leaving a
    student to think something broke. A file without such materials has no note."""
    (tmp_path / "m.mtl").write_text("newmtl mirror\nKd 0.01 0.01 0.01\nKs 0.95 0.95 0.95\n"
                                    "newmtl wall\nKd 0.7 0.7 0.7\nKs 0.1 0.1 0.1\n")
    (tmp_path / "m.obj").write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                    "usemtl mirror\nf 1 2 3\nusemtl wall\nf 1 3 4\n")
    (notes,) = load_scene_file(tmp_path / "m.obj").notes
    assert notes.startswith("mirror: mostly specular") and "wall" not in notes
    assert renderer.render(parse_request({"scene": str(tmp_path / "m.obj"), "width": 16, "height": 16,
                                          "vpl_count": 4})).info["notes"] == [notes]
    (tmp_path / "m.mtl").write_text("newmtl mirror\nKd 0.5 0.5 0.5\nKs 0.1 0.1 0.1\nnewmtl wall\nKd 0.7 0.7 0.7\n")
    assert load_scene_file(tmp_path / "m.obj").notes == ()


def test_every_light_presets_settings_are_stream_controls_the_request_takes():
    # The page sends them with the preset in one message: a key the stream does not take would have the
    # whole message refused, the preset's lights with it.
    from renderer.request import parse_request
    from renderer.scenes.presets import SCENE_PRESETS
    from server.stream.controls import STREAM_FIELDS

    settings = {name: fields for preset in SCENE_PRESETS.values() for name, fields in preset.preset_settings.items()}
    assert settings, "the Sibenik sun has its VPL sampling"
    for name, fields in settings.items():
        assert set(fields) <= set(STREAM_FIELDS), name
        parse_request(fields)
