"""One stream client's session: its controls (controls.py) and the scheduling of its frames.

Latest wins: at most one frame in flight per connection; controls that arrive meanwhile are merged
into the controls and the next frame shows all of them; a frame made stale by them is stopped. While
the user drags (``interactive``, or a motion control), frames render at reduced resolution and VPL
count; after a quiet moment the full-quality frame follows, and a still view then accumulates 1, 2,
4, ... samples up to ``max_samples`` (a path-traced method: chunks up to ``reference_spp``).

Every reply says how many control messages the stream had received when it was made (``messages``),
so a client knows which of its messages a frame shows; a refused message is answered with an error
that names the control and carries the settings still in force, and a frame that fails returns the
stream to the last frame that did not. ``/api/stream?hold=1`` holds the first frame until the first
control message (a page restoring a shared view renders that view first, not the default one).
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import time
from dataclasses import dataclass, replace
from typing import Any

from fastapi import WebSocket

from renderer.methods import DEFAULT_METHOD, RADIANCE_VIEWS, accumulates
from renderer.request import FIELDS, RenderRequest, RequestError
from server.cost import check_exact_cost
from server.render_process import Output, RenderStopped
from server.requests import scene_defaults
from server.state import AppState
from server.stream import geometry
from server.stream.accumulation import Accumulation
from server.stream.controls import CONTROLS, Controls, display_only, moves
from server.stream.frame_request import frame_request
from server.stream.protocol import (
    FrameRate,
    encode_message,
    error_message,
    hello_message,
    image_format,
    pack_frame,
    parse_message,
    receive_text,
    scene_info,
    stats_message,
)
from server.stream.reference import ProgressiveReference, ViewReference, chunk_request, path_traced
from server.worker import RenderWorker, WorkerStopping

log = logging.getLogger(__name__)
_connection_ids = itertools.count(1)


@dataclass(frozen=True)
class PendingFrame:
    """A frame handed to the worker, with what its delivery needs to know."""

    future: asyncio.Future
    frame_id: int
    preview: bool
    control_time: float | None  # when the oldest control it shows arrived
    request: RenderRequest
    controls: Controls  # in force when it was submitted: what it shows (and what cancel returns to)
    messages: int  # control messages received when it was submitted


class StreamSession:
    """One WebSocket client: its controls, its in-flight frame, its statistics."""

    def __init__(self, websocket: WebSocket, state: AppState, worker: RenderWorker) -> None:
        self.ws = websocket
        self.state = state
        self.worker = worker  # its render process for its whole life (server/render_pool.py)
        self.settings = state.settings
        self.key = f"ws:{next(_connection_ids)}"
        self.controls = Controls(self.settings.default_scene, {
            "width": self.settings.stream_width, "height": self.settings.stream_height,
            "vpl_count": self.settings.stream_vpl_count}, max_samples=self.settings.max_samples)
        self.interactive = False
        self.last_input = 0.0
        self.pending_input: float | None = time.perf_counter()  # oldest control not yet in a frame
        self.dirty = websocket.query_params.get("hold") != "1"  # held: the first frame waits for controls
        self.held = not self.dirty  # until the first message, applied or refused (then the settings in force)
        self.messages = 0  # control messages received (the replies say how many they follow)
        self.cancelled_at = 0  # the last frame id asked for before the last cancel
        self.frame_id = 0
        self.frame_rate = FrameRate()
        self.last_was_preview = False
        self.first_shown = 0.0  # when the last still view's first frame was delivered
        self.accumulation = Accumulation()
        self.progressive = ProgressiveReference(state)  # the mean of a path-traced method's frames
        # What the stats say of the scene (its credits, objects and light presets): the render process
        # puts them in its frames' info; a path-traced frame, made elsewhere, takes them from here.
        self.scene_info: dict[str, Any] = {}
        self.view_reference = ViewReference(state)  # the reference control's
        # The controls of the last full-quality frame delivered, and its samples (what cancel returns to).
        self.last_good: tuple[Controls, int] | None = None

    # -- controls -----------------------------------------------------------------------------------
    async def scene_defaults(self, scene: str) -> dict[str, Any]:
        """The scene's default camera and light, from the renderer's scene cache (loaded there once),
        and its box (``bounds``, the orbit's pivot) from its geometry here (loaded meanwhile)."""
        source = self.state.scenes.resolve(scene)
        loading = geometry.load(source)
        defaults = await scene_defaults(self.state, source, self.key)
        found = await self.geometry(loading)
        return defaults if found is None else {**defaults, "bounds": found.bounds.tolist()}

    async def geometry(self, loading: Any = None) -> geometry.SceneGeometry | None:
        """The current scene's triangles in this process (None where they could not be loaded: the
        render process then answers picks)."""
        try:
            return await asyncio.wrap_future(loading or geometry.load(self.state.scenes.resolve(self.controls.scene)))
        except Exception as exc:  # an exotic file the render process reads: picks go there
            log.warning("scene geometry not loaded here: %s", exc)
            return None

    def reply(self, kind: str, **fields: Any) -> str:
        """A JSON reply, with the count of control messages it follows."""
        return encode_message(kind, messages=self.messages, **fields)

    async def apply(self, text: str) -> None:
        """Merge one control message into the state, all or nothing."""
        message = parse_message(text, CONTROLS)
        if "cancel" in message:
            CONTROLS["cancel"].parse("cancel", message["cancel"])  # true, else refused
            await self.cancel()
            return
        if "resume" in message:
            CONTROLS["resume"].parse("resume", message.pop("resume"))  # true, else refused
            self.accumulation.held = False  # the stopped view goes on from its samples (the loop sees it)
            if not message:  # answered at once: a view with nothing left to add sends no frame
                await self.ws.send_text(self.reply("resumed", settings=self.controls.settings()))
                return
        if "pick" in message:
            await self.pick(message.pop("pick"))
            message = {"object": self.controls.object, **message}  # a selection: display only
        defaults = await self.scene_defaults(self.controls.scene_of(message))
        controls = self.controls.apply(message, defaults)
        request = self.request(controls)  # raises naming the field
        check_exact_cost(request, defaults, self.settings)  # ir's triangles, which only the scene knows
        self.controls = controls.resolved(request, defaults)
        self.scene_info = scene_info(defaults)
        self.accumulation.change(display_only(message))
        self.interactive = bool(message.get("interactive", False)) or moves(message)
        if message.get("reference"):
            await self.ws.send_text(self.view_reference.start(self.request(self.controls)))
        elif message.get("reference") is False:
            cancelled = self.view_reference.cancel()
            if cancelled:
                await self.ws.send_text(cancelled)
        self.last_input = time.perf_counter()
        if self.pending_input is None:
            self.pending_input = self.last_input
        self.dirty = True

    async def cancel(self) -> None:
        """``{"cancel": true}``: stop the frame in flight and return to the controls of the last frame
        delivered at full quality (the page still shows it); answered with ``{"type": "cancelled"}``
        and those settings. Its accumulation stops at the samples it had (a still view's Cancel
        stops accumulating), until the next change."""
        self.worker.stop_running(self.key)
        self.cancelled_at = self.frame_id  # a frame asked for before comes back from a view left: not shown
        samples = None
        if self.last_good is not None:
            self.controls, samples = self.last_good
        self.accumulation.return_to(samples)
        self.dirty = False
        self.interactive = False
        self.pending_input = None
        await self.ws.send_text(self.reply("cancelled", settings=self.controls.settings()))

    async def pick(self, point: Any) -> None:
        """Answer ``{"pick": [x, y]}`` (fractions of the frame from its top left) with the object seen
        there, which becomes the selected one: ``{"type": "picked", "object": name or null, "point":
        the point hit, "outline"}``, a ray cast over the scene's triangles here (geometry.py: it waits
        for no frame), or in the render process where the geometry is not here."""
        x, y = CONTROLS["pick"].parse("pick", point)
        request = self.request(self.controls)
        found = await self.geometry()
        hit: list[float] | None = None
        if found is not None:
            name, hit = await asyncio.to_thread(found.pick, self.controls.camera, request.width / request.height,
                                                x, y, self.controls.objects)
        else:
            name = (await asyncio.wrap_future(self.worker.call(f"pick:{self.key}", "pick", request, x, y)))["object"]
        self.controls = replace(self.controls, object=name)
        await self.ws.send_text(self.reply("picked", object=name, point=hit, x=x, y=y,
                                           outline=self.outline(self.controls, found)))

    def outline(self, controls: Controls, found: geometry.SceneGeometry | None = None) -> list[list[float]] | None:
        """The selected object's box as drawn (8 corners), if its geometry is here."""
        if controls.object is None:
            return None
        if found is None:
            loading = geometry.load(self.state.scenes.resolve(controls.scene))
            if not loading.done() or loading.exception() is not None:
                return None
            found = loading.result()
        if controls.object not in found.object_names:
            return None
        return found.outline(controls.object, controls.objects)

    def request(self, controls: Controls, preview: bool = False) -> RenderRequest:
        """The render request of `controls` (server/stream/frame_request.py)."""
        return frame_request(self.state, controls, preview)

    @property
    def accumulating(self) -> bool:
        """A still view whose full-quality frame has fewer samples than it will get."""
        if self.dirty or self.last_was_preview:
            return False
        return self.accumulation.unfinished(self.target_samples(self.controls))

    @staticmethod
    def target_samples(controls: Controls) -> int:
        """The samples a still view of `controls` accumulates to (a path-traced method: per pixel)."""
        fields = controls.fields
        if path_traced(fields.get("method") or DEFAULT_METHOD):
            return int(fields.get("reference_spp") or FIELDS["reference_spp"].default)
        return controls.max_samples if accumulates(fields.get("view") or "final") else 1

    # -- frames -------------------------------------------------------------------------------------
    def submit(self) -> PendingFrame:
        # A drag in progress: a control came in since the last frame was submitted (it waited for a slow
        # frame: in Sibenik a full frame outlasts the idle window, and the drag would go on at full
        # quality, 4 fps), or the last one is younger than the idle window.
        recent = (time.perf_counter() - self.last_input) * 1e3 < self.settings.idle_refine_ms
        preview = self.interactive and (recent or self.pending_input is not None)
        request = self.request(self.controls, preview)
        reference = path_traced(request.method)
        if reference:  # path traced progressively, a chunk a frame, averaged here
            request = chunk_request(request, self.accumulation.samples, preview)
        elif not preview:  # the render process continues this stream's running mean
            request = request.with_overrides(samples=self.accumulation.next_samples(self.controls.max_samples))
        self.accumulation.redisplay = False
        quality = self.controls.quality
        self.frame_id += 1
        control_time, self.pending_input = self.pending_input, None
        self.dirty = False
        self.last_was_preview = preview

        future: asyncio.Future
        if reference:
            future = asyncio.ensure_future(self.progressive.frame(request, quality,
                                                                  None if preview else self.accumulation,
                                                                  self.scene_info))
        else:  # a still buffer view goes lossless (its values are data, not a picture)
            lossless = not preview and request.view not in RADIANCE_VIEWS
            # While the user drags, the stream's VPLs persist from frame to frame, so a light drag moves them
            # smoothly and re-splats only the ISMs of the VPLs that changed. A full-quality frame draws a
            # fresh set as a request without history does: a still view is the same frame whatever led to
            # it (a shared URL restores it bit for bit).
            history = f"{self.key}/preview" if preview else None
            future = asyncio.wrap_future(self.worker.submit(self.key, request, Output("png" if lossless else "jpeg",
                                                                                      quality), accumulate=not preview,
                                                            history=history))
        # A frame whose client left is never delivered: mark its outcome as seen, so asyncio does not log it.
        future.add_done_callback(lambda f: f.cancelled() or f.exception())
        return PendingFrame(future, self.frame_id, preview, control_time, request, self.controls, self.messages)

    def stop_stale(self, frame: PendingFrame) -> None:
        """New controls made the in-flight frame stale: an accumulation step (several samples) stops
        at once, a single frame only past stale_after_ms (short ones finish: latest wins)."""
        # (A display-only change stops an accumulation step too: the samples it finished are kept, and
        # the kept mean is shown again with the new exposure at once.)
        older_than = 0.0 if frame.request.samples > 1 else self.settings.stale_after_ms / 1e3
        self.worker.stop_running(self.key, older_than)

    async def reference_done(self) -> None:
        ready, message = self.view_reference.finish()
        await self.ws.send_text(message)
        if ready:  # show the kept mean again, now with its metrics
            self.accumulation.redisplay = self.accumulation.samples > 0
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
        except Exception as exc:  # back to the last frame that rendered, and the client is told so
            field = exc.field if isinstance(exc, RequestError) else None
            if self.last_good is not None and frame.controls is self.controls:
                self.controls, samples = self.last_good
                self.accumulation.return_to(samples)
            await self.ws.send_text(self.error(field, self.state.scenes.redact(f"render failed: {exc}")))
            return
        if frame.frame_id <= self.cancelled_at:
            return  # it finished despite the cancel (a path-traced chunk runs to its end): not shown
        request = frame.request
        if not frame.preview:
            self.accumulation.delivered = int(rendered.info.get("samples", 1))
            if self.accumulation.delivered == 1:
                self.first_shown = time.perf_counter()
            self.last_good = (frame.controls, self.accumulation.delivered)  # a frame to return to
        await self.ws.send_bytes(pack_frame(frame.frame_id, request.width, request.height, frame.preview,
                                            rendered.render_ms, rendered.data, image_format(rendered.data)))
        now = time.perf_counter()
        fps = self.frame_rate.tick(now, busy_s=rendered.render_ms / 1e3)
        latency = round((now - frame.control_time) * 1e3, 2) if frame.control_time is not None else None
        await self.ws.send_text(stats_message(frame.frame_id, frame.preview, request, rendered, fps, latency,
                                              self.target_samples(frame.controls), frame.controls.settings(),
                                              messages=frame.messages, outline=self.outline(frame.controls)))

    def error(self, field: str | None, message: str) -> str:
        """An error reply: what was refused, and the settings still in force (the client shows them)."""
        if self.state.metrics is not None:
            self.state.metrics.refused(field)
        return error_message(field, message, messages=self.messages, settings=self.controls.settings())

    async def receive(self, text: str | None, in_flight: PendingFrame | None) -> None:
        """Apply a message from the client; a bad one is answered with an error and the stream goes on."""
        self.messages += 1
        try:
            if text is None:
                raise RequestError("message", "binary messages are not controls: send JSON text")
            await self.apply(text)
            if in_flight is not None and self.dirty:
                self.stop_stale(in_flight)
        except RequestError as exc:
            await self.ws.send_text(self.error(exc.field, str(exc)))
        except RecursionError:
            await self.ws.send_text(self.error("message", "message: nested too deeply"))
        except WorkerStopping:
            raise
        except Exception as exc:  # whatever a message does, the stream goes on
            log.warning("control message failed: %s", exc, exc_info=True)
            await self.ws.send_text(self.error(None, f"message: could not apply it ({type(exc).__name__})"))
        finally:  # a held stream's first message ends the hold even when refused: the settings in force show
            self.dirty, self.held = self.dirty or self.held, False

    # -- the loop -----------------------------------------------------------------------------------
    async def run(self) -> None:
        defaults = await self.scene_defaults(self.controls.scene)
        self.controls = self.controls.for_scene(self.controls.scene, defaults)
        self.scene_info = scene_info(defaults)
        await self.ws.send_text(hello_message(self.state.scenes.listing(), self.worker.device, self.settings,
                                              self.controls.settings(), defaults.get("objects", []),
                                              defaults.get("light_presets", {}),
                                              defaults.get("light_preset_settings", {})))
        receive: asyncio.Task = asyncio.create_task(receive_text(self.ws))
        assert self.state.shutdown is not None and self.state.draining is not None
        shutdown = asyncio.create_task(self.state.shutdown.wait())
        draining = asyncio.create_task(self.state.draining.wait())
        in_flight: PendingFrame | None = None
        try:
            while True:
                # Draining: the frame that renders is delivered first; one still waiting is dropped (it could
                # wait behind a long render). Then off to another replica.
                if draining.done() and (in_flight is None or not self.worker.running_for(self.key)):
                    raise WorkerStopping("the server is draining")
                now = time.perf_counter()
                idle_ms = (now - self.last_input) * 1e3
                refine = self.last_was_preview and idle_ms >= self.settings.idle_refine_ms
                # A client that answers each frame with new controls (a scripted camera path) sends them
                # within milliseconds of the first frame; a sample started meanwhile would hold them up
                # to a whole pass (an ISM splat: 70 ms in Sibenik), so the second sample waits a moment.
                settle_ms = self.settings.settle_ms - (now - self.first_shown) * 1e3
                accumulate = self.accumulating and (self.accumulation.delivered > 1 or settle_ms <= 0)
                if in_flight is None and (self.dirty or refine or accumulate):
                    in_flight = self.submit()
                waiting: set[asyncio.Future] = {receive, shutdown}
                if not draining.done():
                    waiting.add(draining)
                if self.view_reference.task is not None:
                    waiting.add(self.view_reference.task)
                if in_flight is not None:
                    waiting.add(in_flight.future)
                timeout = None
                if in_flight is None and self.last_was_preview:
                    timeout = max(self.settings.idle_refine_ms - idle_ms, 0) / 1e3 + 1e-3
                elif in_flight is None and self.accumulating and not accumulate:
                    timeout = settle_ms / 1e3 + 1e-3
                done, _ = await asyncio.wait(waiting, timeout=timeout, return_when=asyncio.FIRST_COMPLETED)
                if shutdown in done:
                    raise WorkerStopping("the server is stopping")
                if self.view_reference.task is not None and self.view_reference.task in done:
                    await self.reference_done()
                if in_flight is not None and in_flight.future in done:
                    await self.deliver(in_flight)
                    in_flight = None
                if receive in done:
                    # receive.result() raises WebSocketDisconnect when the client left
                    await self.receive(receive.result(), in_flight)
                    receive = asyncio.create_task(receive_text(self.ws))
        finally:
            receive.cancel()
            shutdown.cancel()
            draining.cancel()
            self.worker.cancel(self.key)
