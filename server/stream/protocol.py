"""The stream's wire format: the binary frame header, the JSON messages and the parsing of a control
message, in one place.

- client -> server, text: a JSON object of controls (``parse_message``); a binary message is not one.
- server -> client, binary: a 20-byte header ``<4sIHHBBHf`` (magic ``ISMF``, frame id, width, height,
  format 1 = JPEG or 2 = PNG (a still buffer view), flags bit 0 = preview, reserved, render ms)
  followed by the image bytes.
- server -> client, text: ``hello`` once, ``stats`` after each frame, ``error`` for a bad message (and
  ``picked``, ``reference``, ``cancelled`` answering those controls).
"""

from __future__ import annotations

import json
import math
import struct
import time
from collections import deque
from collections.abc import Collection
from typing import TYPE_CHECKING, Any

from fastapi import WebSocket, WebSocketDisconnect

from renderer.errors import RequestError
from renderer.lights import light_schema
from renderer.methods import RADIANCE_VIEWS, VISIBILITY_MAP_VIEWS, describe_methods, view_legends
from renderer.methods.catalog import OVERLAY_VIEWS, SHARED_BUFFERS
from renderer.request import FIELDS

if TYPE_CHECKING:
    from renderer.request import RenderRequest
    from server.render_process import Rendered
    from server.settings import Settings

FRAME_HEADER = struct.Struct("<4sIHHBBHf")
FRAME_MAGIC = b"ISMF"
FORMAT_JPEG = 1
FORMAT_PNG = 2
PNG_SIGNATURE = b"\x89PNG"
# The server's bounds a page can keep within before asking (the hello's limits; server/cost.py).
# The views drawn through the stream's camera (the radiance, the G-buffer's, the VPL overlay): the page
# draws its light and object marks over these, not over a light's maps or the ISM atlas.
CAMERA_VIEWS = (*RADIANCE_VIEWS, *(view for view in SHARED_BUFFERS if view.startswith("gbuffer.")), *OVERLAY_VIEWS)
LIMITS = ("fit_max_side", "max_pixels", "max_reference_paths", "max_gather", "max_splats", "max_sample_pixels",
          "max_gpu_bytes")
# A measurement's reference gets fewer samples per pixel where the path budget asks, but not fewer than
# this (server/stream/reference.py: fit_reference_spp; the page's error view, from the hello's limits).
MIN_FITTED_SPP = 16
FLAG_PREVIEW = 1
MAX_MESSAGE_BYTES = 16 * 1024


def parse_message(text: str, known: Collection[str]) -> dict[str, Any]:
    """One control message as a dict of `known` controls, or an error naming what is wrong."""
    if len(text) > MAX_MESSAGE_BYTES:
        raise RequestError("message", f"longer than {MAX_MESSAGE_BYTES} bytes")
    try:
        message = json.loads(text)
    except json.JSONDecodeError as exc:
        raise RequestError("message", f"not JSON: {exc.msg}") from None
    if not isinstance(message, dict):
        raise RequestError("message", "must be a JSON object")
    unknown = [k for k in message if k not in known]
    if unknown and unknown[0] == "samples":
        raise RequestError("samples", "the stream accumulates a still view itself (1, 2, 4, ... samples): "
                                      "send max_samples, how far it goes")
    if unknown:
        raise RequestError(unknown[0], f"unknown control (known: {', '.join(known)})")
    return message


async def receive_text(websocket: WebSocket) -> str | None:
    """The next text message; None for a binary one (not a control); raises WebSocketDisconnect."""
    message = await websocket.receive()
    if message["type"] == "websocket.disconnect":
        raise WebSocketDisconnect(message.get("code", 1000))
    return message.get("text")


def image_format(image: bytes) -> int:
    """The header's format code of encoded image bytes."""
    return FORMAT_PNG if image.startswith(PNG_SIGNATURE) else FORMAT_JPEG


def pack_frame(frame_id: int, width: int, height: int, preview: bool, render_ms: float, image: bytes,
               fmt: int = FORMAT_JPEG) -> bytes:
    header = FRAME_HEADER.pack(FRAME_MAGIC, frame_id, width, height, fmt, FLAG_PREVIEW if preview else 0, 0,
                               float(render_ms))
    return header + image


def unpack_frame(data: bytes) -> tuple[dict[str, Any], bytes]:
    """The header's fields and the image bytes of a binary frame message (clients, tests)."""
    magic, frame_id, width, height, fmt, flags, _, render_ms = FRAME_HEADER.unpack_from(data)
    if magic != FRAME_MAGIC:
        raise ValueError(f"not a frame: magic {magic!r}")
    header = {"frame_id": frame_id, "width": width, "height": height, "format": fmt,
              "preview": bool(flags & FLAG_PREVIEW), "render_ms": render_ms}
    return header, data[FRAME_HEADER.size:]


def encode_message(kind: str, **fields: Any) -> str:
    """A JSON text message; never a bare NaN or Infinity (which JSON.parse refuses): a non-finite
    number that got this far goes as null."""
    try:
        return json.dumps({"type": kind, **fields}, allow_nan=False)
    except ValueError:
        return json.dumps(_finite({"type": kind, **fields}), allow_nan=False)


def _finite(value: Any) -> Any:
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(item) for item in value]
    return value


def error_message(field: str | None, message: str, **fields: Any) -> str:
    """``error``: the control refused (`field`) and why; a session adds the settings still in force."""
    return encode_message("error", field=field, message=message, **fields)


def scene_title(entry: dict[str, Any]) -> str:
    """A scene's name for people: "Cornell box", "Sibenik (OBJ)" for "sibenik/sibenik.obj"."""
    name = str(entry["name"])
    stem, _, suffix = name.rsplit("/", 1)[-1].partition(".")
    words = stem.replace("_", " ").replace("-", " ").strip()
    title = words[:1].upper() + words[1:]
    kind = {"obj": "OBJ", "gltf": "glTF", "glb": "glTF"}.get(suffix.lower(), suffix.upper())
    return title if entry.get("builtin") or not suffix else f"{title} ({kind})"


def hello_message(scenes: list[dict[str, Any]], device: dict[str, str], server: Settings,
                  settings: dict[str, Any], scene_objects: list[str],
                  scene_light_presets: dict[str, dict[str, Any]] | None = None,
                  scene_light_preset_settings: dict[str, dict[str, Any]] | None = None) -> str:
    """``hello``, once: the scenes (with a title for people), the views and each method's, the method
    catalogue, the views' legends, the light types' schema and the request fields' docs (the page
    builds its choices, legends, sliders and tooltips from them), the views drawn through the camera
    (``camera_views``: the page's marks go over those), the VPL atlas views (``atlas_views``: a click
    there picks a tile, ``ism_tile``), the device, the server's limits (the page keeps
    within them), the settings in force, the scene's objects and light presets (a ``lights`` entry
    each, and the request fields that go with some) and the replica serving the stream."""
    methods = describe_methods()
    return encode_message(
        "hello", scenes=[{**scene, "title": scene_title(scene)} for scene in scenes], device=device,
        limits={**{name: getattr(server, name) for name in LIMITS}, "min_fitted_spp": MIN_FITTED_SPP},
        settings=settings,
        views=list(FIELDS["view"].choices or ()), scene_objects=scene_objects,
        scene_light_presets=scene_light_presets or {},
        scene_light_preset_settings=scene_light_preset_settings or {},
        method_views={m["name"]: m["views"] for m in methods},
        methods=methods, legends=view_legends(), light_types=light_schema(),
        fields={name: {**spec.schema(), "default": spec.default} for name, spec in FIELDS.items()},
        camera_views=list(CAMERA_VIEWS), atlas_views=list(VISIBILITY_MAP_VIEWS), replica=server.replica,
    )


def stats_message(frame_id: int, preview: bool, request: RenderRequest, rendered: Rendered, fps: float,
                  latency_ms: float | None, max_samples: int, settings: dict[str, Any], **fields: Any) -> str:
    """``stats``, after each frame: what it cost (per pass), what it shows (its request and the
    settings in force when it was asked for; ``width`` and ``height`` the frame's own, which a
    path-traced view may have made smaller than the settings' to fit the path budget), how far its
    view has accumulated (``samples`` of ``max_samples``, per pixel for a path-traced method), the
    rate and the latency the client sees, ``unlit`` when the view came out black with nothing lit (see
    renderer/display.py: unlit_hint), and the session's `fields` (``messages``, ``outline``)."""
    info = rendered.info
    return encode_message(
        "stats", frame_id=frame_id, preview=preview, render_ms=round(rendered.render_ms, 2),
        passes=round_passes(rendered.passes), ran=rendered.ran, fps=round(fps, 2), latency_ms=latency_ms,
        bytes=len(rendered.data), width=request.width, height=request.height, vpl_count=request.vpl_count,
        bounces=request.bounces, ism_tile=request.ism_tile, samples=info.get("samples", 1), max_samples=max_samples,
        metrics=info.get("metrics"),
        reference_spp=info.get("reference_spp"), credits=info.get("credits", ""), scene_notes=info.get("notes", []),
        unlit=info.get("unlit"), scene_objects=info.get("objects", []), scene_bounds=info.get("bounds"),
        scene_light_presets=info.get("light_presets", {}),
        scene_light_preset_settings=info.get("light_preset_settings", {}),
        settings=settings, **fields,
    )


def scene_info(defaults: dict[str, Any]) -> dict[str, Any]:
    """The scene's part of a frame's info (credits, objects, light presets, as the render process's
    frames carry them) from the scene's defaults: for the frames made elsewhere (path traced)."""
    return {"credits": defaults.get("credits", ""), "notes": list(defaults.get("notes", [])),
            "objects": list(defaults.get("objects", [])), "bounds": defaults.get("bounds"),
            "light_presets": dict(defaults.get("light_presets", {})),
            "light_preset_settings": dict(defaults.get("light_preset_settings", {}))}


def round_passes(passes: dict[str, float]) -> dict[str, float | None]:
    """Per-pass milliseconds for JSON: NaN (an unreliable timer query) becomes null."""
    return {k: (round(v, 3) if v == v else None) for k, v in passes.items()}


class FrameRate:
    """Frames per second over the last `window` deliveries, or the last `span_s` of busy time when they
    took longer (the newest always), while frames keep coming: an interval longer than `idle_gap_s` is
    the user resting (nothing to render), not a slow frame, and is left out; the rate is the frames
    over the busy time; before two frames came back to back, the rate of the last frame's own busy time
    (the first frame reads 1 / its time, not 0). The span keeps a drag's previews from being averaged
    with the accumulation before it: 20 previews of 50 ms after samples of 4 and 10 s read under 2 fps."""

    def __init__(self, window: int = 30, idle_gap_s: float = 1.0, span_s: float = 2.0) -> None:
        self.intervals: deque[float] = deque(maxlen=window)
        self.idle_gap_s = idle_gap_s
        self.span_s = span_s
        self.last: float | None = None

    def tick(self, now: float | None = None, busy_s: float | None = None) -> float:
        """Count a delivered frame. `busy_s`: how long it took from its request (an interval longer
        than that and than `idle_gap_s` was idle)."""
        now = time.perf_counter() if now is None else now
        if self.last is not None:
            interval = now - self.last
            if interval <= max(self.idle_gap_s, 1.5 * (busy_s or 0.0)):
                self.intervals.append(interval)
                while len(self.intervals) > 1 and sum(self.intervals) > self.span_s:
                    self.intervals.popleft()
        self.last = now
        busy = sum(self.intervals)
        if busy > 0:
            return len(self.intervals) / busy
        return 1.0 / busy_s if busy_s else 0.0
