"""Lights as self-describing types, one module each (spot, point, directional), and their registry.

A light knows its own conventions (those of Mitsuba 3's emitters of the same name), checks itself,
gives the light passes its views (one tile of the shadow and RSM atlases each) and its GPU record,
gives the reference its emitter and the stream its motion. The request's light fields, the server's
models, the README table and the page's sliders (the stream's hello carries :func:`light_schema`)
all come from the types' ``fields``. A new light type is a module here (its class), a line in
``LIGHT_TYPES`` and the ``Light`` union (renderer/core/records.py then defines ``LIGHT_<NAME>`` for the
shaders), and its branches in shaders/lights.glsl (its emission, its views); a new record field is a
uniform there and a line in Frame.light_uniforms. Outside these, the page draws each type's mark
(web/js/marks.js) and the black frame's hint names the sun (renderer/display.py).
"""

from __future__ import annotations

from typing import Any

from renderer.errors import RequestError
from renderer.fields import Spec
from renderer.lights.base import LightType, LightView, check_vectors
from renderer.lights.directional import DIRECTIONAL, DirectionalLight
from renderer.lights.point import POINT, PointLight
from renderer.lights.spot import SPOT, SpotLight

__all__ = [
    "DIRECTIONAL", "LIGHT_FIELDS", "LIGHT_TYPES", "MAX_LIGHTS", "MAX_LIGHT_VIEWS", "POINT", "SPOT", "DirectionalLight",
    "Light", "LightType", "LightView", "PointLight", "SpotLight", "check_vectors", "light_schema", "light_type",
    "make_light", "view_count",
]

Light = SpotLight | PointLight | DirectionalLight
LIGHT_TYPES: dict[str, type[SpotLight] | type[PointLight] | type[DirectionalLight]] = {
    cls.type_name: cls for cls in (SpotLight, PointLight, DirectionalLight)
}
MAX_LIGHTS = 8
MAX_LIGHT_VIEWS = max(cls.view_count for cls in LIGHT_TYPES.values()) * MAX_LIGHTS
DEFAULT_TYPE = "spot"  # a light without a type is the scene's light, a spot


def light_type(name: str) -> type[SpotLight] | type[PointLight] | type[DirectionalLight]:
    """The class of a light type by name, or an error naming the known ones."""
    if name not in LIGHT_TYPES:
        raise RequestError("light.type", f"must be one of {', '.join(LIGHT_TYPES)}")
    return LIGHT_TYPES[name]


def view_count(fields: dict[str, Any]) -> int:
    """Shadow-map / RSM tiles of a light given by its request fields."""
    return light_type(fields.get("type", DEFAULT_TYPE)).view_count


def _merged_fields() -> dict[str, Spec]:
    """Every type's fields in one table (the request's ``light`` object), each documented with the
    types that have it: the same spec under several types, or one doc per type."""
    merged: dict[str, Spec] = {"type": Spec("str", None, f"{', '.join(LIGHT_TYPES)} (default: the scene light's, "
                                                         "spot)", choices=tuple(LIGHT_TYPES))}
    names = dict.fromkeys(key for cls in LIGHT_TYPES.values() for key in cls.fields)
    for key in names:
        owners = [cls for cls in LIGHT_TYPES.values() if key in cls.fields]
        by_doc: dict[str, list[str]] = {}
        for cls in owners:
            spec = cls.fields[key]
            by_doc.setdefault(f"{spec.doc}, {spec.unit}" if spec.unit else spec.doc, []).append(cls.type_name)
        doc = "; ".join(f"{', '.join(types)}: {text}" for text, types in by_doc.items())
        first = owners[0].fields[key]
        merged[key] = Spec(first.kind, None, doc, first.lo, first.hi, first.choices, unit=first.unit)
    return merged


LIGHT_FIELDS = _merged_fields()


def light_schema() -> dict[str, Any]:
    """Each type's views and fields as JSON (the stream's hello: the page builds its sliders from it)."""
    return {name: {"views": cls.view_count, "fields": {key: spec.schema() for key, spec in cls.fields.items()}}
            for name, cls in LIGHT_TYPES.items()}


def make_light(fields: dict[str, Any], scene_light: SpotLight, name: str) -> Light:
    """A light from a request's fields for it (``type`` defaults to the scene light's), missing fields
    from the type's ``defaults_from`` the scene's light; a field its type lacks is an error naming it."""
    kind = fields.get("type", scene_light.type)
    cls = LIGHT_TYPES[kind]
    for key in fields:
        if key != "type" and key not in cls.fields:
            raise RequestError(f"{name}.{key}", f"is not a field of a {kind} light (its fields: type, "
                                                f"{', '.join(cls.fields)})")
    values = {**cls.defaults_from(scene_light), **{k: v for k, v in fields.items() if k != "type"}}
    light = cls(**values)  # type: ignore[arg-type]
    light.check(name)
    return light
