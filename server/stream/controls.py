"""The stream's controls: one frozen value of what a stream shows, and the one table of controls that
changes it.

A control message is a JSON object of controls (the README lists them). ``CONTROLS`` maps each key to
a :class:`Control`: how its value is checked (``parse``, raising :class:`RequestError` naming the
control), what it does to the value (``apply``; none for the controls the session acts on itself:
cancel, pick, interactive, reference), whether it moves something (``motion``: it implies a drag, and
it is applied after the other controls, to the whole camera) and whether it only changes how the kept
mean is shown (``display_only``: the accumulation goes on). Every render-request field is a control
of its own row, made from the request's field table. The known keys, the motion keys, the
display-only keys, the settings in force (what stats report) and what cancel returns to (a value) all
follow from the value and the table: a new control is a row here, plus a function in motion.py when
it moves something.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, NamedTuple

from renderer.lights import LIGHT_TYPES, MAX_LIGHTS
from renderer.request import DISPLAY_FIELDS, FIELDS, RenderRequest, RequestError, parse_request
from server.requests import check_objects, default_camera, default_light
from server.stream import motion

Json = dict[str, Any]


@dataclass(frozen=True)
class Controls:
    """What a stream shows, as its client set it. Never changed in place (its dicts neither): every
    message gives a new value, so a frame keeps the value it was made with and cancel returns to one."""

    scene: str
    fields: Json  # the render-request fields the client set (width, height, vpl_count, exposure, ...)
    camera: Json = field(default_factory=dict)
    lights: tuple[Json, ...] = ({},)  # ({},): the scene's light
    light_index: int = 0  # the light that light, light_move and light_aim change
    objects: dict[str, Json] = field(default_factory=dict)  # moved objects: name -> translate, rotate_deg, scale
    quality: int = 80  # of the JPEG frames
    max_samples: int = 64  # a still view accumulates up to this many samples
    object: str | None = None  # the selected object: what object_move and object_rotate move, outlined

    @property
    def light(self) -> Json:
        return self.lights[self.light_index]

    def with_light(self, light: Json) -> Controls:
        """The selected light replaced by `light`."""
        lights = list(self.lights)
        lights[self.light_index] = light
        return replace(self, lights=tuple(lights))

    def for_scene(self, scene: str, defaults: Json) -> Controls:
        """`scene` from its own camera, light and exposure, no object moved (a new scene, or the first)."""
        return replace(self, scene=scene, camera=dict(defaults["camera"]), lights=(dict(defaults["light"]),),
                       light_index=0, objects={}, object=None,
                       fields={**self.fields, "exposure": defaults.get("exposure", 0.0)})

    def scene_of(self, message: Mapping[str, Any]) -> str:
        """The scene a message leaves in force (`apply` wants that scene's defaults)."""
        return CONTROLS["scene"].parse("scene", message["scene"]) if "scene" in message else self.scene

    def apply(self, message: Mapping[str, Any], defaults: Json) -> Controls:
        """The value after a message of known controls, in the table's order, or the error of the first
        control that is wrong. `defaults`: the scene's (``scene_of(message)``) camera, light and objects.
        The camera and lights are then still as the client gave them: :meth:`resolved` completes them."""
        context = Context(message, defaults)
        controls = self
        for moving in (False, True):
            if moving:  # the motion controls move the whole camera, every field set and checked
                camera = parse_request({"camera": controls.camera}).resolve_camera(default_camera(defaults))
                controls = replace(controls, camera=asdict(camera))
                if "light_aim" in message or "light_move" in message:  # and the whole light: a light
                    # just retyped in this message has only its type (a sun without its direction); the
                    # request checks it first, naming light.<field> or lights[i].<field> as a frame would
                    fields = controls.request_fields()
                    lights = parse_request({key: fields[key] for key in ("light", "lights") if key in fields})
                    light = lights.resolve_lights(default_light(defaults))[controls.light_index]
                    controls = controls.with_light(asdict(light))
            for key, control in CONTROLS.items():
                if key in message and control.motion == moving:
                    value = control.parse(key, message[key])
                    if control.apply is not None:
                        controls = control.apply(controls, value, context)
        return controls

    def resolved(self, request: RenderRequest, defaults: Json) -> Controls:
        """The value with the camera and lights its `request` resolved against the scene's (target not
        the eye, up not parallel), its moved objects checked to be the scene's."""
        camera = asdict(request.resolve_camera(default_camera(defaults)))
        lights = tuple(asdict(light) for light in request.resolve_lights(default_light(defaults)))
        check_objects(request, defaults)
        return replace(self, camera=camera, lights=lights)

    def request_fields(self) -> Json:
        """The render request of the value, as the fields to build it from."""
        data = {**self.fields, "scene": self.scene, "camera": dict(self.camera), "objects": dict(self.objects)}
        if len(self.lights) == 1:  # the shorthand, so errors name `light.<field>` as the client spelled it
            data["light"] = dict(self.lights[0])
        else:
            data["lights"] = [dict(light) for light in self.lights]
        return data

    def settings(self) -> Json:
        """The settings in force, as hello, stats and cancelled report them: the value's fields, the
        request fields among them flat, and the selected light again as ``light``."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        return {**values.pop("fields"), **values, "light": self.light}


class Context(NamedTuple):
    """What a control's apply may read besides its own value."""

    message: Mapping[str, Any]  # the whole message
    defaults: Json  # the scene's camera, light, exposure, object names and (once known) ``bounds``


Parse = Callable[[str, Any], Any]  # (key, value as sent) -> value, or RequestError naming the key
Apply = Callable[[Controls, Any, Context], Controls]


def as_given(key: str, value: Any) -> Any:
    """A value checked later (a request field, with the whole request) or not at all."""
    return value


@dataclass(frozen=True)
class Control:
    parse: Parse = as_given
    apply: Apply | None = None  # None: the session acts on it
    motion: bool = False  # moves the camera, a light or an object: a drag; applied after the others
    display_only: bool = False  # only how the kept mean is shown: the accumulation goes on


# -- checks ---------------------------------------------------------------------------------------
def checked(accept: Callable[[Any], bool], rule: str) -> Parse:
    def parse(key: str, value: Any) -> Any:
        if not accept(value):
            raise RequestError(key, rule)
        return value
    return parse


def integer(low: int, high: int) -> Parse:
    """An integer control; a whole float is its integer (3.0 is 3), as for the request's fields."""
    def parse(key: str, value: Any) -> int:
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not (isinstance(value, int) and not isinstance(value, bool) and low <= value <= high):
            raise RequestError(key, f"must be an integer from {low} to {high}")
        return value
    return parse


def boolean(rule: str = "must be true or false") -> Parse:
    return checked(lambda v: isinstance(v, bool), rule)


def only_true(rule: str) -> Parse:
    """An action, not a setting: false would mean nothing, so it is refused rather than taken as a
    change (which would restart a still view's accumulation)."""
    return checked(lambda v: v is True, rule)


def vector(key: str, value: Any) -> list[float]:
    return motion.parse_vector(value, key)


def number(key: str, value: Any) -> float:
    if not (isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)):
        raise RequestError(key, "must be a finite number")
    return float(value)


def parse_lights(key: str, value: Any) -> tuple[Json, ...]:
    if not isinstance(value, list) or not 1 <= len(value) <= MAX_LIGHTS:
        raise RequestError(key, f"must be a list of 1 to {MAX_LIGHTS} light objects")
    if not all(isinstance(light, dict) for light in value):
        raise RequestError(key, "must be a list of light objects")
    return tuple(dict(light) for light in value)


def parse_point(key: str, value: Any) -> tuple[float, float]:
    x, y = motion.parse_vector(value, key)
    if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
        raise RequestError(key, "must be [x, y] with both in [0, 1] (fractions of the frame)")
    return x, y


def is_object(value: Any) -> bool:
    return isinstance(value, dict)


# -- what the controls do -------------------------------------------------------------------------
def set_field(name: str) -> Apply:
    return lambda controls, value, _: replace(controls, **{name: value})


def set_request_field(key: str) -> Apply:
    return lambda controls, value, _: replace(controls, fields={**controls.fields, key: value})


def select_light(controls: Controls, index: Any, _: Context) -> Controls:
    if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(controls.lights):
        raise RequestError("light_index", f"must be an integer from 0 to {len(controls.lights) - 1}")
    return replace(controls, light_index=index)


def edit_light(controls: Controls, patch: Json, _: Context) -> Controls:
    """The selected light's fields patched; a new ``type`` keeps only the fields the new type has (the
    rest come from the scene's light)."""
    current = controls.light
    new_type = patch.get("type", current.get("type"))
    if new_type != current.get("type"):
        kind = LIGHT_TYPES.get(new_type) if isinstance(new_type, str) else None
        current = {k: v for k, v in current.items() if kind is not None and k in kind.fields_of_type}
    return controls.with_light({**current, **patch})


def select_object(controls: Controls, name: Any, context: Context) -> Controls:
    if name is not None and (not isinstance(name, str) or name not in context.defaults.get("objects", [])):
        raise RequestError("object", "must be null or the name of one of the scene's objects")
    return replace(controls, object=name)


def move_object(key: str, parse: Parse, change: Callable[[Json, Controls, Any], Json]) -> Apply:
    """Control `key`, a motion of the selected object (the message's ``object``, applied before the
    motions, or the one selected before): `change(transform, controls, value parsed)` gives its new
    transform. The object is checked before the value (an error names it first)."""
    def apply(controls: Controls, value: Any, context: Context) -> Controls:
        name = controls.object
        if name is None:
            raise RequestError("object", "object_move and object_rotate need object: the name of one of the "
                                         "scene's objects (or a pick that selected one)")
        transform = change(dict(controls.objects.get(name, {})), controls, parse(key, value))
        return replace(controls, objects={**controls.objects, name: transform})
    return apply


def orbit(controls: Controls, turn: list[float], context: Context) -> Controls:
    """The camera orbited about the point of its view axis nearest the scene's centre, when the eye
    is outside the scene's box (a model seen from outside turns about its middle); inside it (a nave,
    an atrium), or before the box is known, about the camera's target."""
    camera = motion.pivot_on_axis(controls.camera, context.defaults.get("bounds"))
    return replace(controls, camera=motion.orbit(camera, *turn))


# The stream owns `samples`: a still view accumulates 1, 2, 4, ... up to max_samples on its own.
STREAM_FIELDS = tuple(k for k in FIELDS if k not in ("scene", "samples"))

# In the order they apply (a new scene first, the fields after it; lights before light_index before
# light), motions last; an error names the first wrong control in this order.
CONTROLS: dict[str, Control] = {
    "cancel": Control(only_true("must be true (back to the last full-quality frame's controls)")),
    "resume": Control(only_true("must be true (a still view a cancel stopped goes on accumulating)")),
    "pick": Control(parse_point),  # answered with the object there, which becomes the selected one
    "scene": Control(checked(lambda v: isinstance(v, str), "must be a string"),
                     lambda controls, scene, context: controls.for_scene(scene, context.defaults)),
    **{key: Control(apply=set_request_field(key), display_only=key in DISPLAY_FIELDS) for key in STREAM_FIELDS},
    "max_samples": Control(integer(1, 1024), set_field("max_samples")),
    "reference": Control(boolean("must be true (path-trace the current view for its metrics) or false (stop)"),
                         display_only=True),
    "interactive": Control(boolean()),
    "quality": Control(integer(1, 100), set_field("quality"), display_only=True),
    "reset_view": Control(only_true("must be true (the scene's own camera)"), lambda controls, _, context: replace(
        controls, camera=dict(context.defaults["camera"]))),
    "camera": Control(checked(is_object, "must be an object"),
                      lambda controls, pose, _: replace(controls, camera={**controls.camera, **pose})),
    "lights": Control(parse_lights, lambda controls, lights, _: replace(
        controls, lights=lights, light_index=min(controls.light_index, len(lights) - 1))),
    "light_index": Control(apply=select_light),
    "light": Control(checked(is_object, "must be an object"), edit_light),
    "objects": Control(checked(is_object, "must be an object: {name: {translate, rotate_deg, scale}}"),
                       lambda controls, moved, _: replace(controls, objects={**controls.objects, **moved})),
    # The selected object: a selection changes no pixel (the page outlines it from the stats).
    "object": Control(apply=select_object, display_only=True),
    "orbit": Control(vector, orbit, motion=True),
    "pan": Control(vector, lambda controls, v, _: replace(controls, camera=motion.pan(controls.camera, *v)),
                   motion=True),
    "zoom": Control(number, lambda controls, v, _: replace(controls, camera=motion.zoom(controls.camera, v)),
                    motion=True),
    "light_aim": Control(vector, lambda controls, v, _: controls.with_light(
        motion.aim_light(controls.light, *v, controls.camera)), motion=True),
    "light_move": Control(vector, lambda controls, v, _: controls.with_light(
        motion.move_light(controls.light, controls.camera, *v)), motion=True),
    "object_move": Control(apply=move_object("object_move", vector, lambda transform, controls, v: motion.move_object(
        transform, controls.camera, *v)), motion=True),
    "object_rotate": Control(apply=move_object("object_rotate", number, lambda transform, _, degrees: (
        motion.rotate_object(transform, degrees))), motion=True),
}


def moves(message: Mapping[str, Any]) -> bool:
    """The message moves something (a drag: preview frames until it rests)."""
    return any(CONTROLS[key].motion for key in message)


def display_only(message: Mapping[str, Any]) -> bool:
    """The message changes only how the kept mean is shown (an empty one changes nothing)."""
    return all(CONTROLS[key].display_only for key in message)
