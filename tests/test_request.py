"""The render request format: defaults, validation messages that name the field, overrides."""

from __future__ import annotations

import dataclasses
import json

import pytest

from renderer.request import FIELDS, RenderRequest, RequestError, load_request, parse_request
from renderer.scenes import build_cornell_box


def test_defaults_match_the_documented_table():
    request = RenderRequest()
    for name, spec in FIELDS.items():
        assert getattr(request, name) == spec.default, name


def test_empty_request_renders_the_cornell_box_with_its_own_camera_and_light():
    request = parse_request({})
    scene = build_cornell_box()
    assert request.scene == "cornell_box"
    assert request.resolve_camera(scene.default_camera) == scene.default_camera
    assert request.resolve_light(scene.default_light) == scene.default_light


def test_partial_camera_and_light_override_field_by_field():
    request = parse_request({"camera": {"fov_y": 20}, "light": {"intensity": [0, 1, 2]}})
    scene = build_cornell_box()
    camera = request.resolve_camera(scene.default_camera)
    assert camera.fov_y == 20.0 and camera.position == scene.default_camera.position
    light = request.resolve_light(scene.default_light)
    assert light.intensity == (0.0, 1.0, 2.0) and light.cutoff_deg == scene.default_light.cutoff_deg


@pytest.mark.parametrize(
    ("data", "field", "words"),
    [
        ({"widht": 5}, "widht", "unknown field"),
        ({"camera": {"fov": 40}}, "camera.fov", "unknown field"),
        ({"width": 8}, "width", ">= 16"),
        ({"width": 12.5}, "width", "integer"),
        ({"width": "512"}, "width", "integer"),
        ({"vpl_count": 5000}, "vpl_count", "<= 4096"),
        ({"point_count": 10}, "point_count", ">= 1000"),
        ({"ism_size": 48}, "ism_size", "power of two"),
        ({"view": "albedo"}, "view", "must be one of"),
        ({"light": {"cutoff_deg": 95}}, "light.cutoff_deg", "<= 89"),
        ({"light": {"intensity": [1, 2]}}, "light.intensity", "3 numbers"),
        ({"light": {"intensity": [1, -2, 3]}}, "light.intensity[1]", ">= 0"),
        ({"light": {"type": "area"}}, "light.type", "must be one of"),
        ({"camera": {"position": [0, float("nan"), 0]}}, "camera.position[1]", "finite"),
        ({"points_per_ism": 5000, "point_count": 2000}, "points_per_ism", "<= point_count"),
        ({"vpl_count": 4096, "rsm_size": 32}, "vpl_count", "rsm_size"),
        ({"camera": "front"}, "camera", "object"),
    ],
)
def test_bad_fields_are_named_in_the_error(data, field, words):
    with pytest.raises(RequestError) as info:
        parse_request(data)
    assert info.value.field == field
    assert words in str(info.value)


def test_frame_errors_name_the_field():
    scene = build_cornell_box()
    with pytest.raises(RequestError, match="light.beam_deg"):
        parse_request({"light": {"beam_deg": 70, "cutoff_deg": 60}}).resolve_light(scene.default_light)
    with pytest.raises(RequestError, match="camera.target"):
        parse_request({"camera": {"position": [1, 1, 1], "target": [1, 1, 1]}}).resolve_camera(scene.default_camera)
    with pytest.raises(RequestError, match="camera.up: must not be parallel"):
        parse_request({"camera": {"position": [0, 0, 0], "target": [0, 1, 0], "up": [0, 2, 0]}}).resolve_camera(
            scene.default_camera
        )
    with pytest.raises(RequestError, match="camera.up: must not be zero"):
        parse_request({"camera": {"up": [0, 0, 0]}}).resolve_camera(scene.default_camera)


def test_overrides_are_validated_and_round_trip(tmp_path):
    path = tmp_path / "request.json"
    path.write_text(json.dumps({"width": 64, "height": 32, "light": {"intensity": [1, 1, 1]}}))
    request = load_request(path)
    assert request.base_dir == str(tmp_path)
    changed = request.with_overrides(vpl_count=16, view="direct")
    assert (changed.width, changed.vpl_count, changed.view) == (64, 16, "direct")
    assert dict(changed.light)["intensity"] == (1.0, 1.0, 1.0)
    with pytest.raises(RequestError, match="vpl_count"):
        request.with_overrides(vpl_count=0)
    assert parse_request(changed.to_dict()) == changed


def test_requests_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        parse_request({}).width = 3  # type: ignore[misc]


def test_each_method_names_the_request_fields_it_does_not_use():
    from renderer.methods import METHODS
    from renderer.request import FIELDS

    ignores = {name: m.ignored_fields for name, m in METHODS.items()}
    assert ignores["ism"] == ()
    assert "points_per_ism" in ignores["ir"] and "ism_size" not in ignores["ir"]  # its exact maps share the atlas
    assert {"ism_size", "ism_triangles"} <= set(ignores["rsm"]) and "vpl_count" not in ignores["rsm"]
    assert "vpl_count" in ignores["reference"] and "bounces" not in ignores["reference"]
    # Every field is the path tracer's, the shown image's, or one the reference ignores (and leaves out of
    # its cache key): samples, interleave, r_min ... were silently ignored and not listed.
    from renderer.methods.catalog import PATH_TRACER_FIELDS
    from renderer.request import DISPLAY_FIELDS

    assert {"samples", "interleave", "r_min", "rsm_size", "shadow_map_size"} <= set(ignores["reference"])
    assert set(FIELDS) == {*ignores["reference"], *PATH_TRACER_FIELDS, "method", "visibility", "view", *DISPLAY_FIELDS}
    # ... and each of the path tracer's fields keys its cache, none of the fields it ignores does.
    from renderer.reference import cache_key

    base = parse_request({})
    changed = {"scene": "cornell/CornellBox-Original.obj", "width": 64, "height": 64, "seed": 5, "reference_spp": 16,
               "bounces": 2, "vpl_count": 64, "interleave": 1, "r_min": 0.01, "samples": 4, "rsm_size": 128}
    keys = {name: cache_key(parse_request({name: value})) != cache_key(base) for name, value in changed.items()}
    assert keys == {name: name in PATH_TRACER_FIELDS for name in changed}
    assert all(field in FIELDS for fields in ignores.values() for field in fields)


def test_a_bound_and_a_value_are_shown_as_written():
    # %g kept six digits: "reference.spp: must be <= 65536, not 1e+08", "not 1.23457e+06".
    with pytest.raises(RequestError, match=r"^width: must be <= 4096, not 1234567$"):
        parse_request({"width": 1234567})
    with pytest.raises(RequestError, match=r"^exposure: must be <= 20, not 1000000000$"):
        parse_request({"exposure": 1e9})
    with pytest.raises(RequestError, match=r"^exposure: must be >= -20, not -20.5$"):
        parse_request({"exposure": -20.5})
    with pytest.raises(RequestError, match=r"^exposure: must be <= 20, not 20.0000001$"):
        parse_request({"exposure": 20.0000001})


def test_the_display_fields_are_the_field_tables_and_the_hello_marks_them():
    # One flag on the spec: the renderer's accumulation key, the stream's display-only controls and the
    # page's view keys (through the hello) all read it.
    from renderer.request import DISPLAY_FIELDS, FIELDS
    from server.stream.controls import CONTROLS

    assert DISPLAY_FIELDS == ("exposure", "tone_map")
    assert all(CONTROLS[name].display_only for name in DISPLAY_FIELDS)
    assert [name for name, spec in FIELDS.items() if spec.schema().get("display")] == list(DISPLAY_FIELDS)
