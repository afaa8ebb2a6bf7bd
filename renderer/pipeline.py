"""Render passes as data: declared slots, an ordered pipeline that checks its edges, per-pass timers.

A pass declares the slots it reads (by name) and the slots it writes (:class:`Slot`: name, format,
size class, one line of description). The pipeline allocates every written slot from that
declaration, so a pass never allocates in ``execute``; it checks once, when built, that each slot a
pass reads was written by an earlier pass or is a scene input, and names both ends of a bad edge.
A debug view is "read back this slot".
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import moderngl
import numpy as np

from renderer.shaders import ShaderLibrary

# Slots that come from the scene and the frame rather than from a pass.
SCENE_INPUTS = ("scene.vertices", "scene.points")

_TEXTURE_FORMATS = {  # format name -> (components, dtype)
    "rgba32f": (4, "f4"),
    "rgba16f": (4, "f2"),
    "r32f": (1, "f4"),
    "rgba8": (4, "f1"),
}

VPL_STRIDE_BYTES = 48  # struct Vpl { vec4 position; vec4 normal; vec4 flux; } in std430


@dataclass(frozen=True)
class Slot:
    """A resource one pass writes and later passes read."""

    name: str
    format: str  # a key of _TEXTURE_FORMATS, "depth", or "ssbo"
    size: str  # size class: screen, shadow, rsm, atlas, vpl, atlas_words
    doc: str


@dataclass(frozen=True)
class Layout:
    """Everything that sizes a resource or changes a shader: a change here means reallocation."""

    width: int
    height: int
    vpl_count: int
    ism_size: int
    points_per_ism: int
    point_count: int
    rsm_size: int
    shadow_map_size: int
    visibility: str
    vpl_sampling: str
    indirect_scale: int = 1

    @property
    def tiles_per_row(self) -> int:
        return int(np.ceil(np.sqrt(self.vpl_count)))

    @property
    def atlas_size(self) -> tuple[int, int]:
        rows = -(-self.vpl_count // self.tiles_per_row)
        return self.tiles_per_row * self.ism_size, rows * self.ism_size

    @property
    def indirect_size(self) -> tuple[int, int]:
        return -(-self.width // self.indirect_scale), -(-self.height // self.indirect_scale)

    def size_of(self, size_class: str) -> tuple[int, int]:
        sizes = {
            "screen": (self.width, self.height),
            # the indirect gather's resolution, and room for its k x k deinterleaved sub-images
            "indirect": self.indirect_size,
            "indirect_interleaved": (self.indirect_size[0] + 7, self.indirect_size[1] + 7),
            "shadow": (self.shadow_map_size, self.shadow_map_size),
            "rsm": (self.rsm_size, self.rsm_size),
            "atlas": self.atlas_size,
        }
        return sizes[size_class]

    def buffer_bytes(self, size_class: str) -> int:
        if size_class == "vpl":
            return self.vpl_count * VPL_STRIDE_BYTES
        if size_class == "atlas_words":
            width, height = self.atlas_size
            return width * height * 4
        raise KeyError(size_class)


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

    def release(self, names: Sequence[str]) -> None:
        for name in names:
            item = self._items.pop(name, None)
            if item is not None and hasattr(item, "release"):
                item.release()


@dataclass
class Gpu:
    """What passes get at setup: the context and the shader library."""

    ctx: moderngl.Context
    shaders: ShaderLibrary


class RenderPass:
    """Base class of a pass. Subclasses set ``name``, ``inputs`` and ``outputs`` and implement
    ``setup`` (programs, framebuffers) and ``execute`` (draws/dispatches, no allocation)."""

    name: ClassVar[str]
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[Slot, ...]] = ()

    def enabled(self, layout: Layout) -> bool:
        """False for a pass the layout does not need (e.g. ISMs when visibility is off)."""
        return True

    def wanted(self, frame: Any) -> bool:
        """False for a frame that does not need this pass (a debug view that is not shown)."""
        return True

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        raise NotImplementedError

    def execute(self, frame: Any, resources: Resources) -> None:
        raise NotImplementedError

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


def allocate_slot(ctx: moderngl.Context, slot: Slot, layout: Layout) -> Any:
    """Create the GL object a slot declares."""
    if slot.format == "ssbo":
        return ctx.buffer(reserve=max(layout.buffer_bytes(slot.size), 16))
    size = layout.size_of(slot.size)
    if slot.format == "depth":
        texture = ctx.depth_texture(size)
    else:
        components, dtype = _TEXTURE_FORMATS[slot.format]
        texture = ctx.texture(size, components, dtype=dtype)
    texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
    texture.repeat_x = texture.repeat_y = False
    return texture


@dataclass
class PassTimings:
    """Per-pass milliseconds of one frame, from GL timer queries (or CPU time around glFinish)."""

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
    for drivers whose timer queries are not trustworthy."""

    def __init__(self, ctx: moderngl.Context, names: Sequence[str], mode: str = "query") -> None:
        self.ctx = ctx
        self.mode = mode
        self.queries = {name: ctx.query(time=True) for name in names} if mode == "query" else {}
        self._cpu: dict[str, float] = {}

    def run(self, name: str, work: Any) -> None:
        if self.mode == "query":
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
