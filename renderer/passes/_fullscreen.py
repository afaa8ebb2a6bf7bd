"""Helpers for passes that shade every pixel of a target with one full-screen triangle."""

from __future__ import annotations

import moderngl

from renderer.pipeline import Resources, Slot


def fullscreen_vao(ctx: moderngl.Context, program: moderngl.Program) -> moderngl.VertexArray:
    """A vertex array without buffers: fullscreen.vert makes its triangle from gl_VertexID."""
    return ctx.vertex_array(program, [])


def draw_fullscreen(vao: moderngl.VertexArray) -> None:
    vao.render(moderngl.TRIANGLES, vertices=3)


def output_framebuffer(
    ctx: moderngl.Context, resources: Resources, outputs: tuple[Slot, ...], depth: object = None
) -> moderngl.Framebuffer:
    """A framebuffer whose colour attachments are the pass's declared outputs, in order."""
    return ctx.framebuffer([resources.texture(slot.name) for slot in outputs], depth)
