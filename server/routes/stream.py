"""WebSocket ``/api/stream``: JSON controls in, binary JPEG frames and JSON stats out.

Protocol (see the README for every key; the wire format is in server/stream/protocol.py):
- client -> server, text: a JSON object of controls, e.g. ``{"orbit": [5, 0], "interactive": true}``,
  ``{"vpl_count": 512}``, ``{"light": {"cutoff_deg": 40}}``, ``{"scene": "sibenik/sibenik.obj"}``.
- server -> client: binary frames, and text ``hello`` once, ``stats`` after each frame,
  ``picked`` (the object under a ``pick``), ``error`` (field, message) for a bad message; the stream
  goes on.

Latest wins: at most one frame in flight per connection; controls that arrive meanwhile are merged
into the connection's state and the next frame shows all of them. While the user drags
(``interactive``), frames render at reduced resolution and VPL count; after a quiet moment the
full-quality frame follows.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import time
from dataclasses import asdict, dataclass
from typing import Any
from urllib.parse import urlsplit

import numpy as np
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from renderer.display import to_display
from renderer.lights import LIGHT_TYPES, MAX_LIGHTS
from renderer.methods import REFERENCE, views_of
from renderer.request import FIELDS, RenderRequest, RequestError, parse_request
from server.encode import encode_jpeg
from server.reference_jobs import reference_components
from server.render_process import Output, Rendered, RenderStopped
from server.requests import build_request, check_objects, default_camera, default_light, scene_defaults
from server.state import AppState, get_state, get_worker
from server.stream import motion as controls
from server.stream.protocol import (
    FrameRate,
    encode_message,
    error_message,
    pack_frame,
    parse_message,
    receive_text,
    round_passes,
)
from server.worker import WorkerStopping

log = logging.getLogger(__name__)
router = APIRouter(prefix="/api")

# The stream owns `samples`: a still view accumulates 1, 2, 4, ... up to max_samples on its own.
STREAM_FIELDS = tuple(k for k in FIELDS if k not in ("scene", "samples"))
MOTION_KEYS = ("orbit", "pan", "zoom", "light_aim", "light_move", "object_move", "object_rotate")
CONTROL_KEYS = ("cancel", "camera", "reset_view", "light", "lights", "light_index", "objects", "object", "pick",
                "scene",
                "quality",
                "interactive",
                "max_samples",
                "reference", *MOTION_KEYS, *STREAM_FIELDS)
REFERENCE_PREVIEW_SPP = 4
REFERENCE_CHUNK_SPP = 16
DISPLAY_CONTROLS = {"exposure", "tone_map", "quality", "reference"}
_connection_ids = itertools.count(1)


@dataclass(frozen=True)
class PendingFrame:
    """A frame handed to the worker, with what its delivery needs to know."""

    future: asyncio.Future
    frame_id: int
    preview: bool
    control_time: float | None  # when the oldest control it shows arrived
    request: RenderRequest
    settings: dict[str, Any]  # the controls in force when it was submitted, which it shows
    controls: dict[str, Any] | None = None  # the same as StreamSession.snapshot() gives them (for cancel)


def edit_lights(message: dict[str, Any], lights: list[dict[str, Any]],
                index: int) -> tuple[list[dict[str, Any]], int]:
    """The lights after a message's ``lights`` (the whole list), ``light_index`` (which light the
    light controls change) and ``light`` (fields of that light; a new ``type`` keeps only the fields
    the new type has, the rest come from the scene's light)."""
    if "lights" in message:
        given = message["lights"]
        if not isinstance(given, list) or not 1 <= len(given) <= MAX_LIGHTS:
            raise RequestError("lights", f"must be a list of 1 to {MAX_LIGHTS} light objects")
        if not all(isinstance(light, dict) for light in given):
            raise RequestError("lights", "must be a list of light objects")
        lights = [dict(light) for light in given]
        index = min(index, len(lights) - 1)
    if "light_index" in message:
        index = message["light_index"]
        if not isinstance(index, int) or isinstance(index, bool) or not 0 <= index < len(lights):
            raise RequestError("light_index", f"must be an integer from 0 to {len(lights) - 1}")
    if "light" in message:
        patch = message["light"]
        if not isinstance(patch, dict):
            raise RequestError("light", "must be an object")
        current = lights[index]
        new_type = patch.get("type", current.get("type"))
        if new_type != current.get("type"):
            kind = LIGHT_TYPES.get(new_type) if isinstance(new_type, str) else None
            current = {k: v for k, v in current.items() if kind is not None and k in kind.fields_of_type}
        lights[index] = {**current, **patch}
    return lights, index


class StreamSession:
    """One WebSocket client: its controls, its in-flight frame, its statistics."""

    def __init__(self, websocket: WebSocket, state: AppState) -> None:
        self.ws = websocket
        self.state = state
        self.worker = get_worker(websocket)
        self.settings = state.settings
        self.key = f"ws:{next(_connection_ids)}"
        self.scene = self.settings.default_scene
        self.fields: dict[str, Any] = {"width": self.settings.stream_width, "height": self.settings.stream_height,
                                       "vpl_count": self.settings.stream_vpl_count}
        self.camera: dict[str, Any] = {}
        self.lights: list[dict[str, Any]] = [{}]  # [{}]: the scene's light
        self.light_index = 0  # the light that light, light_move and light_aim change
        self.objects: dict[str, dict[str, Any]] = {}  # moved objects: name -> translate, rotate_deg, scale
        self.quality = 80
        self.interactive = False
        self.last_input = 0.0
        self.pending_input: float | None = time.perf_counter()  # oldest control not yet in a frame
        self.dirty = True
        self.frame_id = 0
        self.frame_rate = FrameRate()
        self.last_was_preview = False
        self.max_samples = self.settings.max_samples
        self.samples = 0  # samples in the last full-quality frame of the current view (0: none yet)
        self.redisplay = False  # the next frame shows the kept mean again (a display-only change)
        self.delivered_samples = 0  # samples of the last full-quality frame delivered
        self.reference_task: asyncio.Future | None = None  # a reference of the current view being path traced
        self.reference_request: RenderRequest | None = None
        self.reference_sum: np.ndarray | None = None  # method reference: chunk images x their spp, summed
        self.generation = 0  # counts view changes: a reference chunk of an older view is not summed
        self.last_good: dict[str, Any] | None = None  # the controls of the last full-quality frame delivered

    # -- controls -----------------------------------------------------------------------------------
    async def scene_defaults(self, scene: str) -> dict[str, Any]:
        """The scene's default camera and light, from the renderer's scene cache (loaded there once)."""
        return await scene_defaults(self.state, self.state.scenes.resolve(scene), self.key)

    async def apply(self, text: str) -> None:
        """Merge one control message into the state, all or nothing."""
        message = parse_message(text, CONTROL_KEYS)
        if message.get("cancel"):
            await self.cancel()
            return
        if "pick" in message:
            await self.pick(message.pop("pick"))
            if not message:
                return  # a pick alone changes nothing: the accumulation goes on
        scene, camera = self.scene, dict(self.camera)
        lights, light_index = [dict(light) for light in self.lights], self.light_index
        objects = {name: dict(fields) for name, fields in self.objects.items()}
        fields, quality = dict(self.fields), self.quality
        if "scene" in message:
            if not isinstance(message["scene"], str):
                raise RequestError("scene", "must be a string")
            scene = message["scene"]
        # The camera and light resolve against the scene's defaults, so a null or missing field falls
        # back to the scene's (a new scene starts from its own camera and light).
        defaults = await self.scene_defaults(scene)
        if "scene" in message:
            camera, lights, light_index = dict(defaults["camera"]), [dict(defaults["light"])], 0
            objects = {}
            fields["exposure"] = defaults.get("exposure", 0.0)  # unless the message sets it too
        for key in STREAM_FIELDS:
            if key in message:
                fields[key] = message[key]
        max_samples = self.max_samples
        if "max_samples" in message:
            max_samples = message["max_samples"]
            if not isinstance(max_samples, int) or isinstance(max_samples, bool) or not 1 <= max_samples <= 1024:
                raise RequestError("max_samples", "must be an integer from 1 to 1024")
        if "reference" in message and not isinstance(message["reference"], bool):
            raise RequestError("reference", "must be true (path-trace the current view for its metrics)")
        if "interactive" in message and not isinstance(message["interactive"], bool):
            raise RequestError("interactive", "must be true or false")
        if "quality" in message:
            quality = message["quality"]
            if not isinstance(quality, int) or isinstance(quality, bool) or not 1 <= quality <= 100:
                raise RequestError("quality", "must be an integer from 1 to 100")
        if message.get("reset_view"):  # the scene's own camera again
            camera = dict(defaults["camera"])
        if "camera" in message:
            if not isinstance(message["camera"], dict):
                raise RequestError("camera", "must be an object")
            camera.update(message["camera"])
        lights, light_index = edit_lights(message, lights, light_index)
        if "objects" in message:  # per object: its fields replace that object's transform
            if not isinstance(message["objects"], dict):
                raise RequestError("objects", "must be an object: {name: {translate, rotate_deg, scale}}")
            objects.update(message["objects"])
        camera = self._resolved_camera(camera, defaults)
        camera, lights[light_index] = self.apply_motion(message, camera, lights[light_index])
        if "object_move" in message or "object_rotate" in message:
            name = message.get("object")
            if not isinstance(name, str) or name not in defaults.get("objects", []):
                raise RequestError("object", "object_move and object_rotate need object: the name of one of the "
                                             "scene's objects")
            transform = dict(objects.get(name, {}))
            if "object_move" in message:
                transform = controls.move_object(transform, camera, *controls.parse_vector(
                    message["object_move"], "object_move"))
            if "object_rotate" in message:
                transform = controls.rotate_object(transform, controls.parse_vector(
                    [message["object_rotate"]], "object_rotate", 1)[0])
            objects[name] = transform
        candidate = self._request(scene, fields, camera, lights, objects=objects)  # raises naming the field
        camera = asdict(candidate.resolve_camera(default_camera(defaults)))  # target != eye, up not parallel
        lights = [asdict(light) for light in candidate.resolve_lights(default_light(defaults))]
        check_objects(candidate, defaults)
        self.scene, self.camera, self.fields, self.quality = scene, camera, fields, quality
        self.lights, self.light_index, self.objects = lights, light_index, objects
        self.max_samples = max_samples
        # Any change restarts the accumulation, but for the display's: the mean is linear, it is kept
        # and shown again with the new exposure or tone map.
        self.redisplay = set(message) <= DISPLAY_CONTROLS and self.samples > 0
        if not self.redisplay:
            self.samples = self.delivered_samples = 0
            self.generation += 1
        self.interactive = bool(message.get("interactive", False)) or any(k in message for k in MOTION_KEYS)
        if message.get("reference"):
            self.start_reference()
        self.last_input = time.perf_counter()
        if self.pending_input is None:
            self.pending_input = self.last_input
        self.dirty = True

    def snapshot(self) -> dict[str, Any]:
        """The controls in force, to return to (the last delivered full-quality frame's)."""
        return {"scene": self.scene, "camera": dict(self.camera), "lights": [dict(light) for light in self.lights],
                "light_index": self.light_index, "objects": {k: dict(v) for k, v in self.objects.items()},
                "fields": dict(self.fields), "quality": self.quality, "max_samples": self.max_samples,
                "samples": self.delivered_samples}

    async def cancel(self) -> None:
        """``{"cancel": true}``: stop the frame in flight and return to the controls of the last frame
        delivered at full quality (the page still shows it); answered with ``{"type": "cancelled"}``
        and those settings. Its accumulation goes on from the samples it had."""
        self.worker.stop_running(self.key)
        good = self.last_good
        if good is not None:
            self.scene, self.camera, self.lights = good["scene"], dict(good["camera"]), list(good["lights"])
            self.light_index, self.objects = good["light_index"], dict(good["objects"])
            self.fields = dict(good["fields"])
            self.quality, self.max_samples = good["quality"], good["max_samples"]
            self.samples = self.delivered_samples = good["samples"]
        self.dirty = False
        self.interactive = False
        self.pending_input = None
        self.generation += 1
        await self.ws.send_text(encode_message("cancelled", settings=self.settings_in_force()))

    async def pick(self, point: Any) -> None:
        """Answer ``{"pick": [x, y]}`` (fractions of the frame from its top left) with the object seen
        there: ``{"type": "picked", "object": name or null}``, ray cast in the render process."""
        x, y = controls.parse_vector(point, "pick")
        if not (0.0 <= x <= 1.0 and 0.0 <= y <= 1.0):
            raise RequestError("pick", "must be [x, y] with both in [0, 1] (fractions of the frame)")
        request = self._request(self.scene, self.fields, self.camera, self.lights)
        picked = await asyncio.wrap_future(self.worker.call(f"pick:{self.key}", "pick", request, x, y))
        await self.ws.send_text(encode_message("picked", object=picked["object"], x=x, y=y))

    @staticmethod
    def _resolved_camera(camera: dict[str, Any], defaults: dict[str, Any]) -> dict[str, Any]:
        """The camera with every field set and checked (motion controls need a whole camera); the
        full request, with its cost bounds, is built once after the motion."""
        return asdict(parse_request({"camera": camera}).resolve_camera(default_camera(defaults)))

    @staticmethod
    def apply_motion(message: dict[str, Any], camera: dict[str, Any],
                     light: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """The camera and light after the message's motion controls, in a fixed order."""
        if "orbit" in message:
            camera = controls.orbit(camera, *controls.parse_vector(message["orbit"], "orbit"))
        if "pan" in message:
            camera = controls.pan(camera, *controls.parse_vector(message["pan"], "pan"))
        if "zoom" in message:
            camera = controls.zoom(camera, controls.parse_vector([message["zoom"]], "zoom", 1)[0])
        if "light_aim" in message:
            light = controls.aim_light(light, *controls.parse_vector(message["light_aim"], "light_aim"))
        if "light_move" in message:
            light = controls.move_light(light, camera, *controls.parse_vector(message["light_move"], "light_move"))
        return camera, light

    def _request(self, scene: str, fields: dict[str, Any], camera: dict[str, Any], lights: list[dict[str, Any]],
                 preview: bool = False, objects: dict[str, dict[str, Any]] | None = None) -> RenderRequest:
        data = dict(fields)
        if preview:
            divisor = self.settings.preview_divisor
            data["width"] = max(16, int(fields.get("width", 512)) // divisor)
            data["height"] = max(16, int(fields.get("height", 512)) // divisor)
            data["vpl_count"] = min(int(fields.get("vpl_count", 256)), self.settings.preview_vpl_count)
        data["scene"] = scene
        data["camera"] = dict(camera)
        data["objects"] = dict(self.objects if objects is None else objects)
        if len(lights) == 1:  # the shorthand, so errors name `light.<field>` as the client spelled it
            data["light"] = dict(lights[0])
        else:
            data["lights"] = [dict(light) for light in lights]
        return build_request(self.state, data)

    def settings_in_force(self) -> dict[str, Any]:
        return {"scene": self.scene, **self.fields, "quality": self.quality, "camera": self.camera,
                "light": self.lights[self.light_index], "lights": self.lights, "light_index": self.light_index,
                "objects": self.objects,
                "max_samples": self.max_samples}

    @property
    def accumulating(self) -> bool:
        """A still view whose full-quality frame has fewer samples than it will get."""
        if self.dirty or self.last_was_preview or self.samples == 0:
            return False
        if self.fields.get("method") == REFERENCE:
            return self.samples < int(self.fields.get("reference_spp", FIELDS["reference_spp"].default))
        return self.samples < self.max_samples

    # -- frames -------------------------------------------------------------------------------------
    def submit(self) -> PendingFrame:
        # A drag in progress: a control came in since the last frame was submitted (it waited for a slow
        # frame: in Sibenik a full frame outlasts the idle window, and the drag would go on at full
        # quality, 4 fps), or the last one is younger than the idle window.
        recent = (time.perf_counter() - self.last_input) * 1e3 < self.settings.idle_refine_ms
        preview = self.interactive and (recent or self.pending_input is not None)
        request = self._request(self.scene, self.fields, self.camera, self.lights, preview=preview)
        reference = request.method == REFERENCE
        if reference:
            # Path traced progressively, in chunks of REFERENCE_CHUNK_SPP samples per pixel with their own
            # seeds (each a short job: a drag waits for at most one chunk), averaged here.
            spp = REFERENCE_PREVIEW_SPP if preview else min(REFERENCE_CHUNK_SPP, request.reference_spp)
            chunk = 0 if preview else self.samples // REFERENCE_CHUNK_SPP
            request = request.with_overrides(reference_spp=spp, seed=(request.seed * 1009 + chunk) % 2**31)
        elif not preview:
            # 1, 2, 4, ... samples: the render process continues this stream's running mean.
            # A display change shows the kept mean again (at least the samples last delivered).
            samples = max(self.delivered_samples, 1) if self.redisplay else min(max(1, 2 * self.samples),
                                                                                 self.max_samples)
            request = request.with_overrides(samples=samples)
            self.samples = samples
        self.redisplay = False
        quality = self.quality
        self.frame_id += 1
        control_time, self.pending_input = self.pending_input, None
        self.dirty = False
        self.last_was_preview = preview

        if reference:
            future = asyncio.ensure_future(self.reference_frame(request, quality, accumulate=not preview))
        else:
            future = asyncio.wrap_future(self.worker.submit(self.key, request, Output("jpeg", quality),
                                                            accumulate=not preview))
        # A frame whose client left is never delivered: mark its outcome as seen, so asyncio does not log it.
        future.add_done_callback(lambda f: f.cancelled() or f.exception())
        return PendingFrame(future, self.frame_id, preview, control_time, request, self.settings_in_force(),
                            self.snapshot())

    def stop_stale(self, frame: PendingFrame) -> None:
        """New controls made the in-flight frame stale: an accumulation step (several samples) stops
        at once, a single frame only past stale_after_ms (short ones finish: latest wins)."""
        # (A display-only change stops an accumulation step too: the samples it finished are kept, and
        # the kept mean is shown again with the new exposure at once.)
        older_than = 0.0 if frame.request.samples > 1 else self.settings.stale_after_ms / 1e3
        self.worker.stop_running(self.key, older_than)

    async def reference_frame(self, request: RenderRequest, quality: int, accumulate: bool) -> Rendered:
        """A stream frame of the reference method: one chunk path traced in the reference pool, averaged
        with the earlier chunks of this view, encoded off the event loop."""
        started, generation = time.perf_counter(), self.generation
        image = (await reference_components(self.state, request))[request.view].astype(np.float64)
        spp = request.reference_spp
        if accumulate and generation == self.generation:  # not a chunk of a view changed meanwhile
            if self.samples == 0 or self.reference_sum is None:
                self.reference_sum = np.zeros_like(image)
            self.reference_sum += image * spp
            self.samples += spp
            image = self.reference_sum / self.samples
            spp = self.samples
        display = to_display(image.astype(np.float32), True, request.exposure, request.tone_map)
        jpeg = await asyncio.to_thread(encode_jpeg, display, quality)
        return Rendered(jpeg, request.width, request.height, {}, ["reference"], (time.perf_counter() - started) * 1e3,
                        {"samples": spp, "reference_spp": spp})

    def start_reference(self) -> None:
        """Path-trace the current view in the background; frames carry metrics once it exists."""
        if self.reference_task is not None and not self.reference_task.done():
            self.reference_task.cancel()
        request = self._request(self.scene, self.fields, self.camera, self.lights)
        self.reference_task = asyncio.ensure_future(reference_components(self.state, request))
        self.reference_task.add_done_callback(lambda f: f.cancelled() or f.exception())
        self.reference_request = request

    async def reference_done(self) -> None:
        task, self.reference_task = self.reference_task, None
        assert task is not None
        try:
            task.result()
        except Exception as exc:
            field = exc.field if isinstance(exc, RequestError) else "reference"
            await self.ws.send_text(error_message(field, f"reference failed: {exc}"))
            return
        spp = self.reference_request.reference_spp if self.reference_request else None
        await self.ws.send_text(encode_message("reference", status="ready", reference_spp=spp))
        self.redisplay = self.samples > 0  # show the kept mean again, now with its metrics
        self.dirty = True

    async def deliver(self, frame: PendingFrame) -> None:
        try:
            rendered = frame.future.result()
        except asyncio.CancelledError:
            return
        except WorkerStopping:
            raise
        except RenderStopped:
            return  # replaced by newer controls: their frame follows
        except Exception as exc:
            field = exc.field if isinstance(exc, RequestError) else None
            await self.ws.send_text(error_message(field, self.state.scenes.redact(f"render failed: {exc}")))
            return
        request = frame.request
        if not frame.preview:
            self.delivered_samples = int(rendered.info.get("samples", 1))
            if frame.controls is not None:  # a frame to return to: the controls that made it
                self.last_good = {**frame.controls, "samples": self.delivered_samples}
        await self.ws.send_bytes(pack_frame(frame.frame_id, request.width, request.height, frame.preview,
                                            rendered.render_ms, rendered.data))
        now = time.perf_counter()
        fps = self.frame_rate.tick(now, busy_s=rendered.render_ms / 1e3)
        latency = round((now - frame.control_time) * 1e3, 2) if frame.control_time is not None else None
        await self.ws.send_text(encode_message(
            "stats", frame_id=frame.frame_id, preview=frame.preview, render_ms=round(rendered.render_ms, 2),
            passes=round_passes(rendered.passes), ran=rendered.ran, fps=round(fps, 2), latency_ms=latency,
            bytes=len(rendered.data),
            width=request.width, height=request.height, vpl_count=request.vpl_count,
            samples=rendered.info.get("samples", 1), max_samples=self.max_samples,
            metrics=rendered.info.get("metrics"), reference_spp=rendered.info.get("reference_spp"),
            credits=rendered.info.get("credits", ""), scene_objects=rendered.info.get("objects", []),
            settings=frame.settings,
        ))

    # -- the loop -----------------------------------------------------------------------------------
    async def run(self) -> None:
        defaults = await self.scene_defaults(self.scene)
        self.camera, self.lights, self.light_index = dict(defaults["camera"]), [dict(defaults["light"])], 0
        self.objects = {}
        self.fields["exposure"] = defaults.get("exposure", 0.0)
        await self.ws.send_text(encode_message(
            "hello", scenes=self.state.scenes.listing(), device=self.worker.device,
            limits={"fit_max_side": self.settings.fit_max_side},
            settings=self.settings_in_force(), views=list(FIELDS["view"].choices or ()),
            scene_objects=defaults.get("objects", []),
            method_views={method: list(views_of(method)) for method in FIELDS["method"].choices or ()},
        ))
        receive: asyncio.Task = asyncio.create_task(receive_text(self.ws))
        assert self.state.shutdown is not None
        shutdown = asyncio.create_task(self.state.shutdown.wait())
        in_flight: PendingFrame | None = None
        try:
            while True:
                idle_ms = (time.perf_counter() - self.last_input) * 1e3
                refine = self.last_was_preview and idle_ms >= self.settings.idle_refine_ms
                if in_flight is None and (self.dirty or refine or self.accumulating):
                    in_flight = self.submit()
                waiting: set[asyncio.Future] = {receive, shutdown}
                if self.reference_task is not None:
                    waiting.add(self.reference_task)
                if in_flight is not None:
                    waiting.add(in_flight.future)
                timeout = None
                if in_flight is None and self.last_was_preview:
                    timeout = max(self.settings.idle_refine_ms - idle_ms, 0) / 1e3 + 1e-3
                done, _ = await asyncio.wait(waiting, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
                if shutdown in done:
                    raise WorkerStopping("the server is stopping")
                if self.reference_task is not None and self.reference_task in done:
                    await self.reference_done()
                if in_flight is not None and in_flight.future in done:
                    await self.deliver(in_flight)
                    in_flight = None
                if receive in done:
                    text = receive.result()  # raises WebSocketDisconnect when the client left
                    try:
                        if text is None:
                            raise RequestError("message", "binary messages are not controls: send JSON text")
                        await self.apply(text)
                        if in_flight is not None and self.dirty:
                            self.stop_stale(in_flight)
                    except RequestError as exc:
                        await self.ws.send_text(error_message(exc.field, str(exc)))
                    except RecursionError:
                        await self.ws.send_text(error_message("message", "message: nested too deeply"))
                    except WorkerStopping:
                        raise
                    except Exception as exc:  # whatever a message does, the stream goes on
                        log.warning("control message failed: %s", exc, exc_info=True)
                        await self.ws.send_text(error_message(None, f"message: could not apply it "
                                                                    f"({type(exc).__name__})"))
                    receive = asyncio.create_task(receive_text(self.ws))
        finally:
            receive.cancel()
            shutdown.cancel()
            self.worker.cancel(self.key)


def origin_allowed(websocket: WebSocket, allowed: list[str]) -> bool:
    """A browser's WebSocket must come from the server's own origin or an allowed one. Clients
    that send no Origin (scripts, curl) are not browsers a page could misuse, and pass."""
    origin = websocket.headers.get("origin")
    if origin is None or "*" in allowed or origin in allowed:
        return True
    host = websocket.headers.get("host", "")
    return urlsplit(origin).netloc == host


@router.websocket("/stream")
async def stream(websocket: WebSocket) -> None:
    state = get_state(websocket)
    if not origin_allowed(websocket, state.settings.allowed_origins):
        # Before accept: the handshake is refused (HTTP 403), a cross-site page gets nothing.
        await websocket.close(code=1008, reason="origin not allowed")
        return
    await websocket.accept()
    if state.stream_count >= state.settings.max_clients:
        await websocket.close(code=1013, reason="too many clients")
        return
    state.stream_count += 1
    try:
        await StreamSession(websocket, state).run()
    except WebSocketDisconnect:
        pass
    except WorkerStopping:
        await websocket.close(code=1012, reason="server restarting")
    except RuntimeError as exc:  # sending on a socket that closed meanwhile
        log.info("stream ended: %s", exc)
    finally:
        state.stream_count -= 1
