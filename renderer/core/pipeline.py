"""The pipeline: passes as data, their edges checked, culled to what a view needs, rerun only on change.

A pass declares the slots it reads (by name), the slots it writes (:class:`Slot`: name, format, size
class, one line of description, and how the slot is shown when it is a view) and the frame aspects
it depends on (``camera``, ``lights``, ``gather``, ...: see :class:`renderer.core.frame.Frame`).

:class:`Pipeline` owns a method's passes, their resources, the :class:`Layout` they are allocated for
and the timer. Per frame it

1. culls, backwards from the slot the requested view shows, every pass that view does not need;
2. skips every pass whose frame aspects and input slots are unchanged since it last ran: a camera
   move reruns the G-buffer and the gather, not the shadow map, RSM, VPLs and ISMs;
3. copies back, instead of rerunning, a ``kept`` pass whose outputs for a still view's first sample
   were copied aside before its later samples overwrote them (kept.py);
4. times the passes that ran.

The edges (every slot read is written upstream or is a scene input, no slot written twice) are
checked once per pass list, naming both ends of a bad edge.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, ClassVar

import moderngl
import numpy as np

from renderer.core.kept import KeptOutputs
from renderer.core.shaders import ShaderLibrary
from renderer.errors import RenderCancelled
from renderer.layout import TEXTURE_FORMATS, VIEW_MAPPINGS, Layout, Slot, allocated_slots, slot_bytes

if TYPE_CHECKING:
    from renderer.core.frame import Frame

__all__ = ["VIEW_MAPPINGS", "Gpu", "Layout", "Pipeline", "RenderPass", "Resources", "Slot", "slot_bytes"]

# Slots that come from the scene rather than from a pass.
SCENE_INPUTS = ("scene.vertices", "scene.points")
TEXTURE_DTYPES = {"f1": np.uint8, "f2": np.float16, "f4": np.float32}  # moderngl's dtype -> numpy's

class Resources:
    """Named GL resources of one pipeline: textures and buffers by slot name."""

    def __init__(self) -> None:
        self._items: dict[str, Any] = {}

    def __contains__(self, name: str) -> bool:
        return name in self._items

    def __getitem__(self, name: str) -> Any:
        return self._items[name]

    def __setitem__(self, name: str, value: Any) -> None:
        self._items[name] = value

    def texture(self, name: str) -> moderngl.Texture:
        item = self._items[name]
        assert isinstance(item, moderngl.Texture), f"{name} is not a texture"
        return item

    def buffer(self, name: str) -> moderngl.Buffer:
        item = self._items[name]
        assert isinstance(item, moderngl.Buffer), f"{name} is not a buffer"
        return item

    def release_all(self) -> None:
        for item in self._items.values():
            if hasattr(item, "release"):
                item.release()
        self._items.clear()


@dataclass
class Gpu:
    """What passes get at setup: the context and the shader library."""

    ctx: moderngl.Context
    shaders: ShaderLibrary
    # Bound while passes are rebuilt: moderngl rebinds the current framebuffer after creating one,
    # which must not be a framebuffer that was just released.
    idle_framebuffer: moderngl.Framebuffer | None = None


class RenderPass:
    """Base class of a pass. Subclasses set ``name``, ``inputs``, ``outputs`` and ``depends`` (frame
    aspects) and implement ``setup`` (programs, framebuffers) and ``execute`` (draws/dispatches, no
    allocation). ``inputs`` may be set per instance where a method configures the pass."""

    name: ClassVar[str]
    inputs: tuple[str, ...] = ()
    outputs: ClassVar[tuple[Slot, ...]] = ()
    depends: ClassVar[tuple[str, ...]] = ()
    # Slots read whose content an aspect in `depends` already states (the G-buffer is the camera's): left
    # out of the signature, so a rewrite of the same content (a restarted still view) keeps the pass.
    unversioned: tuple[str, ...] = ()
    # Outputs worth a copy for a still view's first sample (kept.py): the light side, whose later samples
    # draw other VPLs. Only colour textures and buffers; setup must not rely on their contents.
    kept: ClassVar[bool] = False
    # While the pass runs, the frame's stop request (else None): a pass that can run for seconds asks it
    # between its batches and raises RenderCancelled (the exact maps of ir, one scene draw per VPL).
    should_stop: Callable[[], bool] | None = None

    def check_stop(self, ctx: moderngl.Context, progress: str) -> None:
        """Between a long pass's batches: wait for the batches queued so far (a GL call returns before
        its work is done, so the stop would come only after all of them), then raise RenderCancelled
        if the frame was asked to stop. Without a stop request to ask, nothing waits."""
        if self.should_stop is None:
            return
        ctx.finish()
        if self.should_stop():
            raise RenderCancelled(f"stopped in the {self.name} pass {progress}")

    def reads(self, view: str) -> tuple[str, ...]:
        """The slots this pass reads to show `view` (all its inputs, but for the present pass)."""
        return self.inputs

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        raise NotImplementedError

    def execute(self, frame: Frame, resources: Resources) -> None:
        raise NotImplementedError

    def restored(self) -> None:
        """The pipeline copied this pass's outputs back from a first sample (a kept pass's hook)."""

    def release(self) -> None:
        """Release pass-private resources (programs are owned by the shader library)."""


class PipelineError(RuntimeError):
    pass


def check_edges(passes: Sequence[RenderPass]) -> None:
    """Every slot read must be written by an earlier pass (or be a scene input); no slot written twice."""
    written: dict[str, str] = {name: "scene" for name in SCENE_INPUTS}
    for render_pass in passes:
        for slot_name in render_pass.inputs:
            if slot_name not in written:
                later = [p.name for p in passes if any(s.name == slot_name for s in p.outputs)]
                hint = f" (it is written later, by {', '.join(later)})" if later else " (no pass writes it)"
                raise PipelineError(f"pass '{render_pass.name}' reads slot '{slot_name}'{hint}")
        for slot in render_pass.outputs:
            if slot.name in written:
                raise PipelineError(
                    f"slot '{slot.name}' is written by both '{written[slot.name]}' and '{render_pass.name}'"
                )
            written[slot.name] = render_pass.name


def view_slots(passes: Iterable[RenderPass]) -> dict[str, Slot]:
    """The views of a pass list: every slot with a view mapping, by view name, in pipeline order."""
    return {slot.view_name: slot for p in passes for slot in p.outputs if slot.view is not None}


def cull(passes: Sequence[RenderPass], view: str, outputs: Iterable[str]) -> list[RenderPass]:
    """The passes needed to write `outputs` when showing `view`, in pipeline order."""
    writer = {slot.name: p for p in passes for slot in p.outputs}
    needed: set[str] = set()
    wanted = list(outputs)
    while wanted:
        slot_name = wanted.pop()
        render_pass = writer.get(slot_name)
        if render_pass is None or render_pass.name in needed:
            continue
        needed.add(render_pass.name)
        wanted.extend(render_pass.reads(view))
    return [p for p in passes if p.name in needed]


def allocate_slot(ctx: moderngl.Context, slot: Slot, layout: Layout) -> Any:
    """Create the GL object a slot declares."""
    if slot.format == "ssbo":
        return ctx.buffer(reserve=max(layout.buffer_bytes(slot.size), 16))
    size = layout.size_of(slot.size)
    if slot.format == "depth":
        texture = ctx.depth_texture(size)
    else:
        components, dtype = TEXTURE_FORMATS[slot.format]
        texture = ctx.texture(size, components, dtype=dtype)
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    texture.repeat_x = texture.repeat_y = False
    return texture


@dataclass
class PassTimings:
    """Per-pass milliseconds of one frame (only the passes that ran), from GL timer queries or CPU
    time around glFinish."""

    passes: dict[str, float] = field(default_factory=dict)

    @property
    def total_ms(self) -> float:
        return float(sum(v for v in self.passes.values() if v == v))  # NaN-safe


def _elapsed_ms(query: moderngl.Query) -> float:
    """A timer query's milliseconds; NaN for the wrapped values some drivers report for the first
    query after a context's shaders are compiled (seen on llvmpipe: 2^32 - 1 ns)."""
    elapsed = query.elapsed
    return float("nan") if elapsed >= 0xFFFF0000 else elapsed / 1e6


class PassTimer:
    """Times passes with GL_TIME_ELAPSED queries; ``mode="finish"`` times on the CPU around glFinish,
    for drivers whose timer queries are not trustworthy. Queries are made once per name (moderngl
    cannot release them)."""

    def __init__(self, ctx: moderngl.Context, mode: str = "query") -> None:
        self.ctx = ctx
        self.mode = mode
        self.queries: dict[str, moderngl.Query] = {}
        self._cpu: dict[str, float] = {}

    def run(self, name: str, work: Callable[[], Any]) -> None:
        if self.mode == "query":
            if name not in self.queries:
                self.queries[name] = self.ctx.query(time=True)
            with self.queries[name]:
                work()
        else:
            self.ctx.finish()
            start = time.perf_counter()
            work()
            self.ctx.finish()
            self._cpu[name] = (time.perf_counter() - start) * 1e3

    def collect(self, ran: Sequence[str]) -> PassTimings:
        if self.mode == "query":
            return PassTimings({name: _elapsed_ms(self.queries[name]) for name in ran})
        return PassTimings({name: self._cpu[name] for name in ran})


class Pipeline:
    """One method's passes on one context: resources for a layout, culling, reuse and timing.

    Not thread-safe: the thread that owns the context drives it.
    """

    def __init__(self, gpu: Gpu, passes: Sequence[RenderPass], timer: PassTimer, output_slots: Sequence[str]) -> None:
        check_edges(passes)
        self.gpu = gpu
        self.passes = list(passes)
        self.timer = timer
        self.output_slots = tuple(output_slots)
        self.views = view_slots(self.passes)
        self.resources = Resources()
        self.layout: Layout | None = None
        # Reuse bookkeeping: what each pass last ran on, and a version per slot that changes whenever
        # its writer runs, so downstream passes see the change.
        self._ran_on: dict[str, tuple[Any, ...]] = {}
        self._slot_versions: dict[str, int] = {}
        self._version_counter = 0
        self._kept = KeptOutputs(gpu.ctx)
        self._live_first: set[str] = set()  # kept passes whose outputs are now of a first sample

    def slot_bytes(self, layout: Layout) -> int:
        """GPU memory of this pipeline's slots at `layout`, kept copies included (pass-private scratch
        not counted)."""
        return sum(slot_bytes(slot, layout) for slot in allocated_slots(self.passes))

    @property
    def by_name(self) -> dict[str, RenderPass]:
        return {p.name: p for p in self.passes}

    # -- resources ----------------------------------------------------------------------------------
    def configure(self, layout: Layout) -> None:
        """(Re)allocate every slot and set up every pass when the layout changes."""
        if layout == self.layout:
            return
        self.release_resources()
        for render_pass in self.passes:
            for slot in render_pass.outputs:
                self.resources[slot.name] = allocate_slot(self.gpu.ctx, slot, layout)
        for render_pass in self.passes:
            render_pass.setup(self.gpu, layout, self.resources)
        self.layout = layout

    def release_resources(self) -> None:
        if self.gpu.idle_framebuffer is not None:
            self.gpu.idle_framebuffer.use()
        for render_pass in self.passes if self.layout is not None else ():
            render_pass.release()
        self._kept.release()
        self.resources.release_all()
        self.layout = None
        self.invalidate()

    def invalidate(self) -> None:
        """Forget what ran: the next frame reruns every pass it needs."""
        self._ran_on.clear()
        self._slot_versions.clear()
        self._kept.forget()
        self._live_first.clear()

    # -- frames -------------------------------------------------------------------------------------
    def schedule(self, view: str) -> list[RenderPass]:
        """The passes that showing `view` needs, in order."""
        if view not in self.views:
            raise KeyError(view)
        return cull(self.passes, view, self.output_slots)

    def execute(self, frame: Frame, should_stop: Callable[[], bool] | None = None) -> list[str]:
        """Run the frame's needed passes whose inputs changed; returns the names of those that ran.

        `should_stop` is asked before each pass; when it says so the frame stops with
        :class:`~renderer.errors.RenderCancelled` (passes that did not run will rerun next time).
        """
        assert self.layout == frame.layout, "configure the pipeline for the frame's layout first"
        versions = dict(self._slot_versions)
        versions.update(frame.scene_input_versions())
        first = frame.sample == 0 and frame.vpl_history is None
        ran = []
        for render_pass in self.schedule(frame.view):
            name = render_pass.name
            signature = (
                tuple(frame.aspect(aspect) for aspect in render_pass.depends),
                tuple(versions.get(slot, 0) for slot in render_pass.reads(frame.view)
                      if slot not in render_pass.unversioned),
            )
            if self._ran_on.get(name) == signature:
                continue
            if render_pass.kept and self._kept.holds(name, signature):
                # Its outputs as they were, with the versions they had: what read them then reads them now.
                kept = f"kept:{name}"
                self.timer.run(kept, lambda n=name: versions.update(self._kept.restore(n, self.resources)))
                self._slot_versions.update({slot.name: versions[slot.name] for slot in render_pass.outputs})
                self._ran_on[name] = signature
                self._live_first.add(name)
                render_pass.restored()
                ran.append(kept)
                continue
            if should_stop is not None and should_stop():
                # Safe to stop here: passes that did not run keep their old signature, and what ran
                # bumped its slot versions, so everything downstream reruns next time.
                raise RenderCancelled(f"stopped before the {name} pass")
            if render_pass.kept and not first and name in self._live_first:
                self._kept.save(name, self._ran_on[name], render_pass.outputs, versions, self.resources, self.layout)
            render_pass.should_stop = should_stop
            try:
                self.timer.run(name, lambda p=render_pass: p.execute(frame, self.resources))
            finally:
                render_pass.should_stop = None
            self._ran_on[name] = signature
            if render_pass.kept:
                (self._live_first.add if first else self._live_first.discard)(name)
            for slot in render_pass.outputs:
                self._version_counter += 1
                versions[slot.name] = self._slot_versions[slot.name] = self._version_counter
            ran.append(name)
        return ran

    def read_slot(self, name: str, flip: bool = True) -> np.ndarray:
        """A texture slot as (H, W, C) (top row first unless flip=False), or a buffer as float32 values."""
        item = self.resources[name]
        if isinstance(item, moderngl.Buffer):
            return np.frombuffer(item.read(), dtype=np.float32)
        texture: moderngl.Texture = item
        dtype = TEXTURE_DTYPES[texture.dtype] if not texture.depth else np.float32
        components = 1 if texture.depth else texture.components
        data = np.frombuffer(texture.read(), dtype=dtype).reshape(texture.height, texture.width, components)
        return data[::-1] if flip else data

    def read_rgb(self, name: str) -> np.ndarray:
        """A colour texture slot's first three channels as a contiguous (H, W, 3) array, top row first.
        glReadPixels drops the fourth channel as it copies: slicing [..., :3] out of the four-channel
        read in numpy took 2 ms at 512x512 (a strided copy) against 0.5 ms for this, on every frame."""
        texture: moderngl.Texture = self.resources[name]
        dtype = TEXTURE_DTYPES[texture.dtype]
        framebuffer = self.gpu.ctx.framebuffer([texture])
        try:
            data = framebuffer.read(components=3, dtype=texture.dtype)
        finally:
            framebuffer.release()
        return np.frombuffer(data, dtype=dtype).reshape(texture.height, texture.width, 3)[::-1].copy()

    def release(self) -> None:
        self.release_resources()
