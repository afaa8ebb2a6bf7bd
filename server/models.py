"""Pydantic models of the render request, generated from the renderer's own field table
(renderer.request.FIELDS) so the two can never disagree on names or bounds. Unknown fields are
rejected (extra="forbid"); the renderer's cross-field checks run after the model."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from renderer.lights import MAX_LIGHTS
from renderer.request import CAMERA_FIELDS, FIELDS, LIGHT_FIELDS, MAX_OBJECTS_MOVED, OBJECT_FIELDS, Spec

Vec3 = tuple[float, float, float]


def _annotation(spec: Spec) -> Any:
    if spec.choices is not None:
        base: Any = Literal[spec.choices]  # type: ignore[valid-type]
    elif spec.kind == "vec3":
        base = Vec3
    else:
        base = {"int": int, "float": float, "str": str, "bool": bool}[spec.kind]
    return base | None if spec.nullable or spec.default is None else base


def _field(spec: Spec) -> Any:
    bounds: dict[str, Any] = {}
    if spec.kind in ("int", "float"):
        if spec.lo is not None:
            bounds["ge"] = spec.lo
        if spec.hi is not None:
            bounds["le"] = spec.hi
    return Field(spec.default, description=spec.doc, **bounds)


def _model(name: str, specs: dict[str, Spec], extra: dict[str, Any] | None = None) -> type[BaseModel]:
    fields = {key: (_annotation(spec), _field(spec)) for key, spec in specs.items()}
    fields.update(extra or {})
    return create_model(name, __config__=ConfigDict(extra="forbid"), **fields)  # type: ignore[call-overload]


CameraModel = _model("Camera", CAMERA_FIELDS)
LightModel = _model("Light", LIGHT_FIELDS)
ObjectModel = _model("ObjectTransform", OBJECT_FIELDS)
RenderFields = {k: v for k, v in FIELDS.items() if k != "scene"}

RenderRequestModel = _model("RenderRequest", RenderFields, {
    "scene": (str, Field("cornell_box", description="a name from GET /api/scenes")),
    "camera": (CameraModel | None, Field(None)),
    "light": (LightModel | None, Field(None)),
    "lights": (list[LightModel] | None, Field(None, min_length=1, max_length=MAX_LIGHTS, description=(
        "up to 8 lights, each with the light fields; light is the shorthand for one (give one of the two)"))),
    "objects": (dict[str, ObjectModel] | None, Field(None, max_length=MAX_OBJECTS_MOVED, description=(
        "moved objects by name (GET /api/scenes lists them): translate, rotate_deg, scale"))),
    "format": (Literal["png", "jpeg", "npy"] | None,
               Field(None, description="response format; default from the Accept header, else png")),
    "quality": (int, Field(90, ge=1, le=100, description="JPEG quality")),
})


def request_fields(model: BaseModel) -> dict[str, Any]:
    """The renderer's request fields a client set (nested objects without unset fields)."""
    data = model.model_dump(exclude_unset=True, exclude={"format", "quality"})
    for key in ("camera", "light"):
        if data.get(key) is not None:
            data[key] = {k: v for k, v in data[key].items() if v is not None}
    if data.get("objects") is not None:
        data["objects"] = {name: {k: v for k, v in fields.items() if v is not None}
                           for name, fields in data["objects"].items()}
    if data.get("lights") is not None:
        data["lights"] = [{k: v for k, v in light.items() if v is not None} for light in data["lights"]]
    return data
