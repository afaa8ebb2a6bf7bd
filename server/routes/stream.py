"""WebSocket ``/api/stream``: JSON controls in, binary JPEG frames and JSON stats out.

Protocol (see the README for every key):
- client -> server, text: a JSON object of controls, e.g. ``{"orbit": [5, 0], "interactive": true}``,
  ``{"vpl_count": 512}``, ``{"light": {"cutoff_deg": 40}}``, ``{"scene": "sibenik/sibenik.obj"}``.
- server -> client, binary: a 20-byte header ``<4sIHHBBHf`` (magic ``ISMF``, frame id, width, height,
  format 1 = JPEG, flags bit 0 = preview, reserved, render ms) and the JPEG bytes.
- server -> client, text: ``{"type": "hello"}`` once, ``{"type": "stats"}`` after each frame,
  ``{"type": "error", "field": ..., "message": ...}`` for a bad message (the stream goes on).

Latest wins: at most one frame in flight per connection; controls that arrive meanwhile are merged
into the connection's state and the next frame shows all of them. While the user drags
(``interactive``), frames render at reduced resolution and VPL count; after a quiet moment the
full-quality frame follows.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import logging
import math
import struct
import time
from collections import deque
from functools import lru_cache
from typing import Any

import numpy as np
from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from renderer.request import FIELDS, Camera, RenderRequest, RequestError, SpotLight
from server.encode import encode_jpeg
from server.routes.render import build_request
from server.settings import Settings

log = logging.getLogger(__name__)
router = APIRouter(prefix="/api")

FRAME_HEADER = struct.Struct("<4sIHHBBHf")
FRAME_MAGIC = b"ISMF"
FORMAT_JPEG = 1
FLAG_PREVIEW = 1
MAX_MESSAGE_BYTES = 16 * 1024
STREAM_FIELDS = tuple(k for k in FIELDS if k != "scene")
MOTION_KEYS = ("orbit", "pan", "zoom", "light_aim", "light_move")
CONTROL_KEYS = ("camera", "light", "scene", "quality", "interactive", *MOTION_KEYS, *STREAM_FIELDS)
_connection_ids = itertools.count(1)


@lru_cache(maxsize=8)
def scene_defaults(source: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The scene's default camera and light as dicts (loads the scene file once; off the event loop)."""
    from dataclasses import asdict

    from renderer.scene import load_scene

    scene = load_scene(source)
    return asdict(scene.default_camera), asdict(scene.default_light)


def _vec(value: Any, name: str, length: int = 2) -> list[float]:
    if (not isinstance(value, list | tuple) or len(value) != length
            or not all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise RequestError(name, f"must be a list of {length} finite numbers")
    return [float(v) for v in value]


def _rotate(vector: np.ndarray, axis: np.ndarray, degrees: float) -> np.ndarray:
    """Rodrigues' rotation of `vector` about unit `axis`."""
    angle = math.radians(degrees)
    return (vector * math.cos(angle) + np.cross(axis, vector) * math.sin(angle)
            + axis * np.dot(axis, vector) * (1 - math.cos(angle)))


def orbit(camera: dict[str, Any], yaw: float, pitch: float) -> None:
    """Turn the eye around the target: yaw about world up, pitch about the camera's right axis."""
    target, position = np.array(camera["target"]), np.array(camera["position"])
    up = np.array([0.0, 1.0, 0.0])
    offset = _rotate(position - target, up, -yaw)
    right = np.cross(offset, up)
    if np.linalg.norm(right) > 1e-9:
        rotated = _rotate(offset, right / np.linalg.norm(right), pitch)
        # Stop short of the poles, where the view would flip.
        if abs(np.dot(rotated / np.linalg.norm(rotated), up)) < 0.995:
            offset = rotated
    camera["position"] = tuple((target + offset).tolist())
    camera["up"] = (0.0, 1.0, 0.0)


def image_plane_shift(camera: dict[str, Any], dx: float, dy: float) -> np.ndarray:
    """World vector for a move of (dx, dy) in the camera's image plane (x right, y down), in
    fractions of the view height at the target."""
    target, position = np.array(camera["target"]), np.array(camera["position"])
    forward = target - position
    distance = np.linalg.norm(forward)
    right = np.cross(forward, np.array(camera["up"], dtype=np.float64))
    right /= max(np.linalg.norm(right), 1e-12)
    true_up = np.cross(right, forward / distance)
    height = 2.0 * distance * math.tan(math.radians(camera["fov_y"]) / 2)
    return (dx * right - dy * true_up) * height


def translate(item: dict[str, Any], shift: np.ndarray) -> None:
    """Move a camera's or a light's position and target together."""
    for key in ("position", "target"):
        item[key] = tuple((np.array(item[key]) + shift).tolist())


def pan(camera: dict[str, Any], dx: float, dy: float) -> None:
    """Move eye and target sideways so the scene follows the mouse; dx, dy as in image_plane_shift."""
    translate(camera, -image_plane_shift(camera, dx, dy))


def zoom(camera: dict[str, Any], factor: float) -> None:
    """Scale the eye's distance to the target by `factor` (< 1 moves closer)."""
    if not 0.01 <= factor <= 100:
        raise RequestError("zoom", "must be between 0.01 and 100")
    target, position = np.array(camera["target"]), np.array(camera["position"])
    offset = (position - target) * factor
    if np.linalg.norm(offset) < 1e-3:
        offset *= 1e-3 / max(np.linalg.norm(offset), 1e-12)
    camera["position"] = tuple((target + offset).tolist())


def move_light(light: dict[str, Any], camera: dict[str, Any], dx: float, dy: float) -> None:
    """Move the spot (position and aim point together) in the camera's image plane, like pan."""
    translate(light, image_plane_shift(camera, dx, dy))


def aim_light(light: dict[str, Any], yaw: float, pitch: float) -> None:
    """Turn the spot's axis: yaw about world up, pitch about the light's right axis."""
    position, target = np.array(light["position"]), np.array(light["target"])
    direction = _rotate(target - position, np.array([0.0, 1.0, 0.0]), -yaw)
    right = np.cross(direction, np.array([0.0, 1.0, 0.0]))
    if np.linalg.norm(right) > 1e-9:
        direction = _rotate(direction, right / np.linalg.norm(right), pitch)
    light["target"] = tuple((position + direction).tolist())


class StreamSession:
    """One WebSocket client: its controls, its in-flight frame, its statistics."""

    def __init__(self, websocket: WebSocket, settings: Settings) -> None:
        self.ws = websocket
        self.app_state = websocket.app.state
        self.worker = self.app_state.worker
        self.settings = settings
        self.key = f"ws:{next(_connection_ids)}"
        self.scene = settings.default_scene
        self.fields: dict[str, Any] = {"width": settings.stream_width, "height": settings.stream_height,
                                       "vpl_count": settings.stream_vpl_count}
        self.camera: dict[str, Any] = {}
        self.light: dict[str, Any] = {}
        self.quality = 80
        self.interactive = False
        self.last_input = 0.0
        self.pending_input: float | None = time.perf_counter()  # oldest control not yet in a frame
        self.dirty = True
        self.frame_id = 0
        self.delivered: deque[float] = deque(maxlen=30)
        self.last_was_preview = False

    # -- controls -----------------------------------------------------------------------------------
    async def load_scene_defaults(self, scene: str) -> tuple[dict[str, Any], dict[str, Any]]:
        source = self.app_state.scenes.resolve(scene)
        camera, light = await asyncio.to_thread(scene_defaults, source)
        return dict(camera), dict(light)

    async def apply(self, text: str) -> None:
        """Merge one control message into the state, all or nothing."""
        if len(text) > MAX_MESSAGE_BYTES:
            raise RequestError("message", f"longer than {MAX_MESSAGE_BYTES} bytes")
        try:
            message = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RequestError("message", f"not JSON: {exc.msg}") from None
        if not isinstance(message, dict):
            raise RequestError("message", "must be a JSON object")
        unknown = [k for k in message if k not in CONTROL_KEYS]
        if unknown:
            raise RequestError(unknown[0], f"unknown control (known: {', '.join(CONTROL_KEYS)})")
        scene, camera, light = self.scene, dict(self.camera), dict(self.light)
        fields, quality = dict(self.fields), self.quality
        if "scene" in message:
            if not isinstance(message["scene"], str):
                raise RequestError("scene", "must be a string")
            scene = message["scene"]
            camera, light = await self.load_scene_defaults(scene)
        for key in STREAM_FIELDS:
            if key in message:
                fields[key] = message[key]
        if "quality" in message:
            quality = message["quality"]
            if not isinstance(quality, int) or isinstance(quality, bool) or not 1 <= quality <= 100:
                raise RequestError("quality", "must be an integer from 1 to 100")
        if isinstance(message.get("camera"), dict):
            camera.update(message["camera"])
        elif "camera" in message:
            raise RequestError("camera", "must be an object")
        if isinstance(message.get("light"), dict):
            light.update(message["light"])
        elif "light" in message:
            raise RequestError("light", "must be an object")
        if "orbit" in message:
            orbit(camera, *_vec(message["orbit"], "orbit"))
        if "pan" in message:
            pan(camera, *_vec(message["pan"], "pan"))
        if "zoom" in message:
            zoom(camera, _vec([message["zoom"]], "zoom", 1)[0])
        if "light_aim" in message:
            aim_light(light, *_vec(message["light_aim"], "light_aim"))
        if "light_move" in message:
            move_light(light, camera, *_vec(message["light_move"], "light_move"))
        candidate = self._request(scene, fields, camera, light)  # raises RequestError naming the field
        candidate.resolve_camera(Camera(**camera))  # the frame checks: target != eye, up not parallel
        candidate.resolve_light(SpotLight(**light))
        self.scene, self.camera, self.light, self.fields, self.quality = scene, camera, light, fields, quality
        self.interactive = bool(message.get("interactive", False)) or any(k in message for k in MOTION_KEYS)
        self.last_input = time.perf_counter()
        if self.pending_input is None:
            self.pending_input = self.last_input
        self.dirty = True

    def _request(self, scene: str, fields: dict[str, Any], camera: dict[str, Any], light: dict[str, Any],
                 preview: bool = False) -> RenderRequest:
        data = dict(fields)
        if preview:
            divisor = self.settings.preview_divisor
            data["width"] = max(16, int(fields.get("width", 512)) // divisor)
            data["height"] = max(16, int(fields.get("height", 512)) // divisor)
            data["vpl_count"] = min(int(fields.get("vpl_count", 256)), self.settings.preview_vpl_count)
        data["scene"] = scene
        data["camera"] = dict(camera)
        data["light"] = dict(light)
        return build_request(self.app_state, data)

    def settings_in_force(self) -> dict[str, Any]:
        return {"scene": self.scene, **self.fields, "quality": self.quality, "camera": self.camera,
                "light": self.light}

    # -- frames -------------------------------------------------------------------------------------
    def submit(self) -> asyncio.Future:
        preview = self.interactive and (time.perf_counter() - self.last_input) * 1e3 < self.settings.idle_refine_ms
        request = self._request(self.scene, self.fields, self.camera, self.light, preview=preview)
        quality = self.quality
        self.frame_id += 1
        frame_id, control_time = self.frame_id, self.pending_input
        self.pending_input = None
        self.dirty = False
        self.last_was_preview = preview

        def encode(result: Any) -> dict[str, Any]:
            jpeg = encode_jpeg(result.display, quality)
            return {"jpeg": jpeg, "passes": result.timings.passes, "render_ms": result.frame_ms,
                    "width": request.width, "height": request.height, "info": result.info}

        future = self.worker.submit(self.key, request, encode)
        wrapped = asyncio.wrap_future(future)
        wrapped.frame_meta = (frame_id, preview, control_time, request)  # type: ignore[attr-defined]
        return wrapped

    async def deliver(self, done: asyncio.Future) -> None:
        frame_id, preview, control_time, request = done.frame_meta  # type: ignore[attr-defined]
        try:
            payload = done.result()
        except asyncio.CancelledError:
            return
        except Exception as exc:
            field = exc.field if isinstance(exc, RequestError) else None
            await self.send_json({"type": "error", "field": field, "message": f"render failed: {exc}"})
            return
        header = FRAME_HEADER.pack(FRAME_MAGIC, frame_id, payload["width"], payload["height"], FORMAT_JPEG,
                                   FLAG_PREVIEW if preview else 0, 0, float(payload["render_ms"]))
        await self.ws.send_bytes(header + payload["jpeg"])
        now = time.perf_counter()
        self.delivered.append(now)
        span = self.delivered[-1] - self.delivered[0]
        fps = (len(self.delivered) - 1) / span if span > 0 else 0.0
        passes = {k: (round(v, 3) if v == v else None) for k, v in payload["passes"].items()}
        await self.send_json({
            "type": "stats", "frame_id": frame_id, "preview": preview, "render_ms": round(payload["render_ms"], 2),
            "passes": passes, "fps": round(fps, 2),
            "latency_ms": round((now - control_time) * 1e3, 2) if control_time is not None else None,
            "width": request.width, "height": request.height, "vpl_count": request.vpl_count,
            "credits": payload["info"].get("credits", ""), "settings": self.settings_in_force(),
        })

    async def send_json(self, data: dict[str, Any]) -> None:
        await self.ws.send_text(json.dumps(data))

    # -- the loop -----------------------------------------------------------------------------------
    async def run(self) -> None:
        self.camera, self.light = await self.load_scene_defaults(self.scene)
        await self.send_json({"type": "hello", "scenes": self.app_state.scenes.listing(),
                              "device": self.worker.device, "settings": self.settings_in_force(),
                              "views": list(FIELDS["view"].choices or ())})
        receive: asyncio.Task = asyncio.create_task(self.ws.receive_text())
        in_flight: asyncio.Future | None = None
        try:
            while True:
                idle_ms = (time.perf_counter() - self.last_input) * 1e3
                refine = self.last_was_preview and idle_ms >= self.settings.idle_refine_ms
                if in_flight is None and (self.dirty or refine):
                    in_flight = self.submit()
                waiting: set[asyncio.Future] = {receive} | ({in_flight} if in_flight is not None else set())
                timeout = None
                if in_flight is None and self.last_was_preview:
                    timeout = max(self.settings.idle_refine_ms - idle_ms, 0) / 1e3 + 1e-3
                done, _ = await asyncio.wait(waiting, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
                if in_flight is not None and in_flight in done:
                    await self.deliver(in_flight)
                    in_flight = None
                if receive in done:
                    text = receive.result()  # raises WebSocketDisconnect when the client left
                    try:
                        await self.apply(text)
                    except RequestError as exc:
                        await self.send_json({"type": "error", "field": exc.field, "message": str(exc)})
                    receive = asyncio.create_task(self.ws.receive_text())
        finally:
            receive.cancel()
            self.worker.cancel(self.key)


@router.websocket("/stream")
async def stream(websocket: WebSocket) -> None:
    settings: Settings = websocket.app.state.settings
    await websocket.accept()
    state = websocket.app.state
    if state.stream_count >= settings.max_clients:
        await websocket.close(code=1013, reason="too many clients")
        return
    state.stream_count += 1
    try:
        await StreamSession(websocket, settings).run()
    except WebSocketDisconnect:
        pass
    except RuntimeError as exc:  # sending on a socket that closed meanwhile
        log.info("stream ended: %s", exc)
    finally:
        state.stream_count -= 1
