"""Pydantic models of the render request, generated from the renderer's own field table
(renderer.request.FIELDS) so the two can never disagree on names or bounds. Unknown fields are
rejected (extra="forbid") and types are strict: a boolean or a string is not a number, a number is not
a string, an integer field takes no 3.5 (3.0 is 3), and numbers are finite; null only where the field table says
it means "the default". The renderer's cross-field checks run after the model."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import Body
from pydantic import (
    AllowInfNan,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    StrictBool,
    StrictInt,
    StrictStr,
    create_model,
)

from renderer.lights import MAX_LIGHTS
from renderer.request import CAMERA_FIELDS, FIELDS, LIGHT_FIELDS, MAX_OBJECTS_MOVED, OBJECT_FIELDS, Spec


def _integral(value: Any) -> Any:
    """64.0 is the integer 64 (one number in JSON, as in the renderer's own check); 64.5 is not."""
    return int(value) if isinstance(value, float) and value.is_integer() else value


Number = Annotated[float, Strict(), AllowInfNan(False)]  # an int is a number too; a bool is not
Integer = Annotated[StrictInt, BeforeValidator(_integral)]
Vec3 = tuple[Number, Number, Number]
STRICT_TYPES: dict[str, Any] = {"int": Integer, "float": Number, "str": StrictStr, "bool": StrictBool, "vec3": Vec3}


def _annotation(spec: Spec) -> Any:
    base: Any = Literal[spec.choices] if spec.choices is not None else STRICT_TYPES[spec.kind]  # type: ignore[valid-type]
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
    "scene": (StrictStr, Field("cornell_box", description="a name from GET /api/scenes")),
    "camera": (CameraModel | None, Field(None)),
    "light": (LightModel | None, Field(None)),
    "lights": (list[LightModel] | None, Field(None, min_length=1, max_length=MAX_LIGHTS, description=(
        "up to 8 lights, each with the light fields; light is the shorthand for one (give one of the two)"))),
    "objects": (dict[str, ObjectModel] | None, Field(None, max_length=MAX_OBJECTS_MOVED, description=(
        "moved objects by name (GET /api/scenes lists them): translate, rotate_deg, scale"))),
    "format": (Literal["png", "jpeg", "npy"] | None,
               Field(None, description="response format; default from the Accept header, else png")),
    "quality": (Integer, Field(90, ge=1, le=100, description="JPEG quality")),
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


# A small request of each endpoint, for the OpenAPI document (and schemathesis, which sends them).
SMALL_REQUEST = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000}
EXAMPLES = {
    "small": {"summary": "a small frame", "value": SMALL_REQUEST},
    "reference": {"summary": "a small frame, 16 samples per pixel of the reference",
                  "value": {**SMALL_REQUEST, "reference_spp": 16}},
}
RequestBody = Annotated[RenderRequestModel, Body(openapi_examples=EXAMPLES)]  # type: ignore[valid-type]
