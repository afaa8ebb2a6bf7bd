"""Per-pass throughput against a measured ceiling (``python -m renderer.tools.bench --passes``).

Each pass's work in its own unit, divided by its median time: VPL-pixel evaluations per second for
the gather, points per second for the ISM splat, texels per second for pull-push and the VPL pass,
triangles per second for the scene raster passes, pixels per second for the full-screen passes.
Beside it, the same shape of work with the work removed, timed on this device (shaders/ceiling_*):
the gather's loop with only its VPL loads (and with one texture fetch more), one atomic per splat
invocation, one image load and store per texel, the scene's triangles into a small target, and a
constant into a full-screen rgba32f target. "of ceiling" says how far from that limit a pass runs.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import moderngl

from renderer.core.gl import set_uniforms
from renderer.core.records import ISM_SPLAT_LOCAL_SIZE, PULLPUSH_LOCAL_SIZE
from renderer.passes.ism_splat import dispatch_grid

FULLSCREEN = ("direct", "blur", "compose", "present")
RASTER = ("gbuffer", "shadow", "rsm")


def pass_work(renderer: Any) -> dict[str, tuple[float, str]]:
    """The last frame's work per pass: (amount, unit)."""
    frame, layout = renderer.last_frame, renderer.pipeline.layout
    width, height = layout.indirect_size
    gather = width * height * layout.total_vpls / frame.interleave**2
    atlas = layout.atlas_size[0] * layout.atlas_size[1]
    triangles = frame.scene.triangle_count
    return {
        "indirect": (gather, "VPL-pixel evaluations"),
        "ism_splat": (float(layout.total_vpls * layout.points_per_ism), "points"),
        # Pull reads each level's 4 children once, push writes them once: 2 x 4/3 of the atlas.
        "pullpush": (atlas * 8.0 / 3.0, "texel visits"),
        "vpl": (float(layout.light_views * layout.rsm_size**2), "RSM texels"),
        "points": (float(layout.point_count), "points"),
        "gbuffer": (float(triangles), "triangles"),
        "shadow": (float(triangles * layout.light_views), "triangles"),
        "rsm": (float(triangles * layout.light_views), "triangles"),
        **{name: (float(layout.width * layout.height), "pixels") for name in FULLSCREEN},
    }


def _timed(ctx: moderngl.Context, work: Any, repeats: int = 5) -> float:
    """Median seconds of `work` between glFinish calls."""
    work()
    ctx.finish()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        work()
        ctx.finish()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def ceilings(renderer: Any) -> dict[str, float]:
    """Units per second of the work-removed microbenchmarks, shaped like the last frame's passes."""
    ctx, shaders = renderer.ctx, renderer.shaders
    frame, layout = renderer.last_frame, renderer.pipeline.layout
    work = pass_work(renderer)
    out: dict[str, float] = {}
    width, height = layout.indirect_size
    target = ctx.texture((width, height), 4, dtype="f4")
    framebuffer = ctx.framebuffer([target])
    vpls = renderer.pipeline.resources.texture("vpl.texels")
    atlas = ctx.texture((1024, 1024), 1, dtype="f4")
    loop = max(1, layout.total_vpls // frame.interleave**2)
    for fetch in (False, True):
        program = shaders.program("fullscreen.vert", "ceiling_gather.frag", {"FETCH": fetch})
        vao = ctx.vertex_array(program, [])
        atlas.use(0)
        vpls.use(1)
        set_uniforms(program, uLoop=loop, uStride=frame.interleave**2, atlas=0, vplTexels=1)

        def draw(vao: moderngl.VertexArray = vao) -> None:
            framebuffer.use()
            vao.render(moderngl.TRIANGLES, vertices=3)
        seconds = _timed(ctx, draw)
        out["indirect" + (" +1 fetch" if fetch else "")] = width * height * loop / seconds
        vao.release()
    # Splat: one atomic per invocation into a buffer the atlas's size.
    words = ctx.buffer(reserve=max(4 * layout.atlas_size[0] * layout.atlas_size[1], 16))
    splat = shaders.compute("ceiling_splat.comp")
    invocations = layout.total_vpls * layout.points_per_ism
    set_uniforms(splat, uWords=words.size // 4, uInvocations=invocations)
    words.bind_to_storage_buffer(2)
    out["ism_splat"] = invocations / _timed(ctx, lambda: splat.run(*dispatch_grid(invocations, ISM_SPLAT_LOCAL_SIZE)))
    words.release()
    # Pull-push: image load + store per texel over the atlas.
    size = layout.atlas_size
    source, copy_target = ctx.texture(size, 1, dtype="f4"), ctx.texture(size, 1, dtype="f4")
    copy = shaders.compute("ceiling_copy.comp")
    source.bind_to_image(0, read=True, write=False)
    copy_target.bind_to_image(1, read=False, write=True)
    groups = (-(-size[0] // PULLPUSH_LOCAL_SIZE), -(-size[1] // PULLPUSH_LOCAL_SIZE))
    out["pullpush"] = size[0] * size[1] / _timed(ctx, lambda: copy.run(*groups))
    # Full-screen passes: a constant into an rgba32f target of the screen's size.
    screen = ctx.texture((layout.width, layout.height), 4, dtype="f4")
    screen_framebuffer = ctx.framebuffer([screen])
    fill = shaders.program("fullscreen.vert", "ceiling_fill.frag")
    fill_vao = ctx.vertex_array(fill, [])

    def fill_screen() -> None:
        screen_framebuffer.use()
        fill_vao.render(moderngl.TRIANGLES, vertices=3)
    fill_rate = layout.width * layout.height / _timed(ctx, fill_screen)
    for name in FULLSCREEN:
        out[name] = fill_rate
    # Scene raster: the triangles into a 64 x 64 target, no fragment work to speak of.
    small = ctx.texture((64, 64), 4)
    small_framebuffer = ctx.framebuffer([small])
    triangles = shaders.program("ceiling_triangles.vert", "ceiling_fill.frag")
    scene_vao = ctx.vertex_array(triangles, [(frame.scene_gpu.vertex_buffer, "3f 20x", "inPosition")])
    set_uniforms(triangles, uViewProjection=frame.view_projection)

    def draw_triangles() -> None:
        small_framebuffer.use()
        scene_vao.render(moderngl.TRIANGLES)
    triangle_rate = work["gbuffer"][0] / _timed(ctx, draw_triangles)
    for name in RASTER:
        out[name] = triangle_rate
    for item in (target, framebuffer, atlas, source, copy_target, screen, screen_framebuffer, fill_vao, small,
                 small_framebuffer, scene_vao):
        item.release()
    return out


def throughput_rows(renderer: Any, passes_ms: dict[str, float]) -> list[dict[str, Any]]:
    """One row per pass that ran: its work, unit, ms, rate and the ceiling's rate."""
    work, limits = pass_work(renderer), ceilings(renderer)
    rows = []
    for name, ms in passes_ms.items():
        if name not in work or ms <= 0:
            continue
        amount, unit = work[name]
        rate = amount / (ms / 1e3)
        row = {"pass": name, "ms": round(ms, 2), "work": amount, "unit": unit, "per_s": rate}
        if name in limits:
            row["ceiling_per_s"] = limits[name]
            row["of_ceiling"] = rate / limits[name]
        rows.append(row)
        if name == "indirect":
            rows[-1]["ceiling_fetch_per_s"] = limits["indirect +1 fetch"]
    return rows


def throughput_table(rows: list[dict[str, Any]], device: str, settings: str) -> str:
    lines = [f"Device: {device}; {settings}", "",
             "| pass | ms | work | unit | per second | ceiling per second | of ceiling |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        ceiling = f"{r['ceiling_per_s']:.3g}" if "ceiling_per_s" in r else ""
        if "ceiling_fetch_per_s" in r:
            ceiling += f" (loads only); {r['ceiling_fetch_per_s']:.3g} (+1 fetch)"
        share = f"{100 * r['of_ceiling']:.0f}%" if "of_ceiling" in r else ""
        lines.append(f"| {r['pass']} | {r['ms']:.1f} | {r['work']:.3g} | {r['unit']} | {r['per_s']:.3g} | {ceiling} | "
                     f"{share} |")
    return "\n".join(lines)

