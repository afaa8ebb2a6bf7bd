"""The first sample's light side, kept while a still view accumulates.

A still view's later samples draw their own VPL sets and splat their own ISMs (sampling.py), so
they overwrite what the first sample made. A camera move then starts again from sample 0 and, with
nothing kept, redrew and re-splatted all of it although the light had not moved: in Sibenik at
512x512 with 256 VPLs a 160 ms frame instead of 85 (the stream's, back to back). A pass that
declares ``kept = True`` (the VPLs, the ISMs, their pull-push and the later bounces) has its outputs
copied aside, on the GPU, just before a later sample first overwrites a first sample's, and copied
back when a frame asks for exactly that first sample again (same signature: the same aspects and
input versions). One copy per pass: the first sample of the last still view.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import moderngl

from renderer.layout import Layout, Slot


@dataclass
class _Copy:
    signature: Any = None  # what the kept outputs were made from (None: nothing kept)
    versions: dict[str, int] = field(default_factory=dict)  # the slots' versions then
    items: dict[str, Any] = field(default_factory=dict)  # slot name -> its copy (texture or buffer)


class KeptOutputs:
    """Copies of kept passes' outputs, allocated on first use for the pipeline's layout."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._copies: dict[str, _Copy] = {}
        self._framebuffers: dict[int, moderngl.Framebuffer] = {}  # by texture glo: a copy's source or target

    def holds(self, name: str, signature: Any) -> bool:
        copy = self._copies.get(name)
        return copy is not None and copy.signature == signature

    def save(self, name: str, signature: Any, slots: tuple[Slot, ...], versions: dict[str, int], live: Any,
             layout: Layout) -> None:
        """Copy pass `name`'s outputs (`live`: the pipeline's resources) aside as of `signature`."""
        from renderer.core.pipeline import allocate_slot

        copy = self._copies.setdefault(name, _Copy())
        if copy.signature == signature:
            return  # already kept (it was restored from this copy)
        for slot in slots:
            if slot.name not in copy.items:
                copy.items[slot.name] = allocate_slot(self.ctx, slot, layout)
            self._copy(live[slot.name], copy.items[slot.name])
        copy.signature = signature
        copy.versions = {slot.name: versions[slot.name] for slot in slots}

    def restore(self, name: str, live: Any) -> dict[str, int]:
        """Copy pass `name`'s kept outputs back into `live`; returns the slots' versions they had."""
        copy = self._copies[name]
        for slot_name, item in copy.items.items():
            self._copy(item, live[slot_name])
        return dict(copy.versions)

    def _copy(self, source: Any, target: Any) -> None:
        if isinstance(source, moderngl.Buffer):
            self.ctx.copy_buffer(target, source)
            return
        assert not source.depth, "kept outputs are colour textures or buffers"
        self.ctx.copy_framebuffer(self._framebuffer(target), self._framebuffer(source))

    def _framebuffer(self, texture: moderngl.Texture) -> moderngl.Framebuffer:
        if texture.glo not in self._framebuffers:
            self._framebuffers[texture.glo] = self.ctx.framebuffer([texture])
        return self._framebuffers[texture.glo]

    def forget(self) -> None:
        """Nothing kept is valid any more (the pipeline was invalidated); the copies stay allocated."""
        for copy in self._copies.values():
            copy.signature = None

    def release(self) -> None:
        for framebuffer in self._framebuffers.values():
            framebuffer.release()
        for copy in self._copies.values():
            for item in copy.items.values():
                item.release()
        self._framebuffers.clear()
        self._copies.clear()
