"""Base classes for the two shapes most passes have, so each pass file holds only what is its own.

- :class:`FullscreenPass`: one full-screen triangle into the pass's colour outputs; the sampler of
  each input slot is named after the slot (``gbuffer.position`` -> ``gbufferPosition``).
- :class:`SceneRasterPass`: the scene's triangles from a camera or a light, with a depth test.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import moderngl
import numpy as np

from renderer.core.gl import bind_textures, set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources

if TYPE_CHECKING:
    from renderer.core.frame import Frame


def sampler_name(slot: str) -> str:
    """The GLSL sampler of a slot: ``gbuffer.position`` -> ``gbufferPosition``."""
    head, _, tail = slot.partition(".")
    return head + "".join(part.capitalize() for part in tail.split("_"))


class FullscreenPass(RenderPass):
    """Shades every pixel of its outputs with ``fragment`` (and ``vertex``, which makes its triangles
    from gl_VertexID: by default the one full-screen triangle)."""

    fragment: ClassVar[str]
    vertex: ClassVar[str] = "fullscreen.vert"

    def defines(self, layout: Layout) -> dict[str, object]:
        """Compile-time switches of the fragment shader for this layout."""
        return {}

    def textures(self, frame: Frame, resources: Resources) -> dict[str, moderngl.Texture]:
        """Samplers to bind: by default every texture input under its slot's sampler name."""
        return {sampler_name(s): resources[s] for s in self.inputs if isinstance(resources[s], moderngl.Texture)}

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        return {}

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        self.program = gpu.shaders.program(self.vertex, self.fragment, self.defines(layout))
        self.vao = gpu.ctx.vertex_array(self.program, [])  # no attributes: the vertex shader uses gl_VertexID
        self.framebuffer = gpu.ctx.framebuffer([resources.texture(slot.name) for slot in self.outputs])

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.ctx.disable(moderngl.DEPTH_TEST)
        bind_textures(self.program, self.textures(frame, resources))
        set_uniforms(self.program, **self.uniforms(frame))
        self.draw(frame, resources)

    def draw(self, frame: Frame, resources: Resources) -> None:
        self.vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        self.framebuffer.release()
        self.vao.release()


class SceneRasterPass(RenderPass):
    """Rasterises the scene with ``scene.vert`` and ``fragment`` into its outputs. A ``depth``-format
    output is the depth attachment; without one, a private depth buffer of ``size_class``."""

    inputs = ("scene.vertices",)
    fragment: ClassVar[str]
    size_class: ClassVar[str]
    polygon_offset: ClassVar[tuple[float, float]] = (0.0, 0.0)
    cull_one_sided: ClassVar[bool] = False  # cull one-sided materials' back faces (Material.double_sided)

    def uniforms(self, frame: Frame) -> dict[str, Any]:
        raise NotImplementedError

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        # CUTOUT 0 for opaque materials (no discard: early depth test), 1 for alpha-tested ones.
        self.program = gpu.shaders.program("scene.vert", self.fragment, {"CUTOUT": 0})
        self.cutout_program = gpu.shaders.program("scene.vert", self.fragment, {"CUTOUT": 1})
        colour = [resources.texture(s.name) for s in self.outputs if s.format != "depth"]
        depth_slots = [s.name for s in self.outputs if s.format == "depth"]
        self.own_depth = None if depth_slots else gpu.ctx.depth_renderbuffer(layout.size_of(self.size_class))
        depth = resources.texture(depth_slots[0]) if depth_slots else self.own_depth
        self.framebuffer = gpu.ctx.framebuffer(colour, depth)

    def execute(self, frame: Frame, resources: Resources) -> None:
        self.framebuffer.use()
        self.framebuffer.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.ctx.disable(moderngl.CULL_FACE)
        self.ctx.polygon_offset = self.polygon_offset
        self.draw(frame)
        self.ctx.polygon_offset = (0.0, 0.0)
        self.framebuffer.viewport = (0, 0, *self.framebuffer.size)

    def draw(self, frame: Frame) -> None:
        """One draw of the scene; light passes draw once per light view into their atlas tiles."""
        for program in (self.program, self.cutout_program):
            set_uniforms(program, **self.uniforms(frame))
        frame.scene_gpu.draw(self.program, self.cutout_program, self.view(frame), cull_one_sided=self.cull_one_sided)

    def view(self, frame: Frame) -> np.ndarray | None:
        """The view-projection this pass draws with, to cull and order the scene's chunks by
        (renderer/scenes/chunks.py); None draws every triangle in material order."""
        return None


class LightAtlasPass(SceneRasterPass):
    """A scene raster pass with one square tile per light view (renderer/lights/), row by row."""

    def tile(self) -> int:
        raise NotImplementedError

    def view_uniforms(self, frame: Frame, index: int, origin: tuple[int, int]) -> dict[str, Any]:
        raise NotImplementedError

    def draw(self, frame: Frame) -> None:
        tile, columns = self.tile(), self.layout.light_tiles_per_row
        programs = (self.program, self.cutout_program)
        for program in programs:
            set_uniforms(program, **frame.light_uniforms())
        for index in range(len(frame.light_views)):
            origin = (index % columns * tile, index // columns * tile)
            self.framebuffer.viewport = (*origin, tile, tile)
            for program in programs:
                set_uniforms(program, **self.view_uniforms(frame, index, origin))
            view_projection = frame.light_views[index].view_projection
            # Nearest first here too: in material order, with fewer (merged) draws, a spot's RSM of Sibenik /
            # Sponza took 24 / 29 ms against 15 / 19 (overdraw costs more than the draw calls).
            frame.scene_gpu.draw(*programs, view=view_projection)

    def release(self) -> None:
        self.framebuffer.release()
        if self.own_depth is not None:
            self.own_depth.release()
