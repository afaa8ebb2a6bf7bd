"""The renderer: the public entry point that the CLI, the server and the tests drive.

:class:`Renderer` owns one GL context (use it from one thread), the shader library and the pipeline.
``render(request)`` returns the image of the requested view and the per-pass timings. Work is done
only where a request changes it: a scene loads once, a point cloud is sampled once per
(scene, point_count, seed), resources are reallocated only when the :class:`Layout` changes, and
everything else is a uniform.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from dataclasses import dataclass, field

import moderngl
import numpy as np

from renderer.frame import Frame, SceneGpu, build_frame, set_uniforms
from renderer.gl import check_gl_error, create_context, describe_context
from renderer.passes import build_passes
from renderer.pipeline import Gpu, Layout, PassTimer, PassTimings, RenderPass, Resources, allocate_slot, check_edges
from renderer.points import sample_point_cloud
from renderer.request import RenderRequest, RequestError
from renderer.scene import Scene, load_scene
from renderer.shaders import ShaderLibrary

log = logging.getLogger(__name__)
SCENE_CACHE_SIZE = 3


@dataclass
class RenderResult:
    """One rendered view.

    ``linear`` (H, W, 3) float32: radiance for final/direct/indirect (W / (sr m^2), no exposure, no tone
    map), the buffer's [0, 1] mapping for buffer views. ``display`` (H, W, 3) uint8 sRGB. Row 0 is the
    top of the image. ``timings`` has per-pass milliseconds; ``frame_ms`` is the wall time of the call.
    """

    display: np.ndarray
    linear: np.ndarray | None
    timings: PassTimings
    frame_ms: float
    info: dict[str, object] = field(default_factory=dict)


def layout_of(request: RenderRequest) -> Layout:
    return Layout(
        width=request.width, height=request.height, vpl_count=request.vpl_count, ism_size=request.ism_size,
        points_per_ism=request.resolved_points_per_ism, point_count=request.point_count,
        rsm_size=request.rsm_size, shadow_map_size=request.shadow_map_size, visibility=request.visibility,
        vpl_sampling=request.vpl_sampling, indirect_scale=request.indirect_scale,
    )


class Renderer:
    """Headless ISM renderer on one EGL context. Not thread-safe: one thread owns it."""

    def __init__(self, ctx: moderngl.Context | None = None, timing: str = "query") -> None:
        self.ctx = ctx if ctx is not None else create_context()
        self.shaders = ShaderLibrary(self.ctx)
        self.gpu = Gpu(self.ctx, self.shaders)
        self.passes: list[RenderPass] = build_passes()
        check_edges(self.passes)
        # Bound while passes are rebuilt: moderngl rebinds the current framebuffer after creating one,
        # which must not be a framebuffer that was just released.
        self._idle_target = self.ctx.texture((1, 1), 4)
        self._idle_framebuffer = self.ctx.framebuffer([self._idle_target])
        self.resources = Resources()
        self.layout: Layout | None = None
        self.active: list[RenderPass] = []
        # One query per pass for the renderer's lifetime (moderngl queries cannot be released).
        self.timer = PassTimer(self.ctx, [p.name for p in self.passes] + ["readback"], timing)
        self._scenes: OrderedDict[tuple[str, str | None], SceneGpu] = OrderedDict()
        self._custom_scenes: dict[str, Scene] = {}
        self.last_frame: Frame | None = None

    @property
    def device(self) -> dict[str, str]:
        return describe_context(self.ctx)

    # -- scenes -------------------------------------------------------------------------------------
    def add_scene(self, name: str, scene: Scene) -> None:
        """Make an in-memory scene available to requests under `name` (tests, generated scenes)."""
        self._custom_scenes[name] = scene
        stale = self._scenes.pop((name, None), None)
        if stale is not None:
            stale.release()

    def scene_gpu(self, request: RenderRequest) -> SceneGpu:
        """The request's scene on the GPU with its point cloud, loading and sampling only when new."""
        key = (request.scene, None if request.scene in self._custom_scenes else request.base_dir)
        scene_gpu = self._scenes.get(key)
        if scene_gpu is None and request.scene in self._custom_scenes:
            scene_gpu = SceneGpu(self.ctx, self._custom_scenes[request.scene])
            self._scenes[key] = scene_gpu
        if scene_gpu is None:
            scene_gpu = SceneGpu(self.ctx, load_scene(request.scene, request.base_dir))
            self._scenes[key] = scene_gpu
            while len(self._scenes) > SCENE_CACHE_SIZE:
                _, evicted = self._scenes.popitem(last=False)
                evicted.release()
        self._scenes.move_to_end(key)
        points = scene_gpu.points
        if points is None or points.count != request.point_count or scene_gpu.points_seed != request.seed:
            scene_gpu.set_points(sample_point_cloud(scene_gpu.scene, request.point_count, request.seed))
            scene_gpu.points_seed = request.seed
        return scene_gpu

    # -- resources ----------------------------------------------------------------------------------
    def _configure(self, layout: Layout) -> None:
        """(Re)allocate every slot and set up every pass for a new layout."""
        if layout == self.layout:
            return
        self._release_passes()
        width, height = layout.atlas_size
        max_size = self.ctx.info["GL_MAX_TEXTURE_SIZE"]
        if layout.visibility == "ism" and max(width, height) > max_size:
            raise RequestError("ism_size", f"the ISM atlas would be {width}x{height}, over this GPU's {max_size}")
        self.active = [p for p in self.passes if p.enabled(layout)]
        for render_pass in self.active:
            for slot in render_pass.outputs:
                self.resources[slot.name] = allocate_slot(self.ctx, slot, layout)
        for render_pass in self.active:
            render_pass.setup(self.gpu, layout, self.resources)
        self.layout = layout
        check_gl_error(self.ctx, "allocating the pipeline")

    def _release_passes(self) -> None:
        self._idle_framebuffer.use()
        for render_pass in self.active:
            render_pass.release()
            self.resources.release([slot.name for slot in render_pass.outputs])
        self.active = []
        self.layout = None

    # -- rendering ----------------------------------------------------------------------------------
    def render(self, request: RenderRequest, read_linear: bool = True) -> RenderResult:
        """Render the request's view; see :class:`RenderResult` for what comes back."""
        start = time.perf_counter()
        if request.view.startswith("ism.") and request.visibility != "ism":
            raise RequestError("view", f"{request.view} needs visibility 'ism'")
        scene_gpu = self.scene_gpu(request)
        frame = build_frame(request, scene_gpu)
        self._configure(layout_of(request))
        ran = []
        for render_pass in self.active:
            if render_pass.wanted(frame):
                self.timer.run(render_pass.name, lambda p=render_pass: p.execute(frame, self.resources))
                ran.append(render_pass.name)
        images: dict[str, np.ndarray] = {}
        self.timer.run("readback", lambda: images.update(self._read_outputs(read_linear)))
        ran.append("readback")
        check_gl_error(self.ctx, f"rendering {request.view}")
        timings = self.timer.collect(ran)
        self.last_frame = frame
        info = {"scene": scene_gpu.scene.name, "credits": scene_gpu.scene.credits, "interleave": frame.interleave,
                "r_min": frame.r_min, "ism_bias": frame.ism_bias}
        return RenderResult(images["display"], images.get("linear"), timings,
                            (time.perf_counter() - start) * 1e3, info)

    def _read_outputs(self, read_linear: bool) -> dict[str, np.ndarray]:
        out = {"display": self.read_slot("present.display")[..., :3]}
        if read_linear:
            out["linear"] = np.ascontiguousarray(self.read_slot("present.linear")[..., :3])
        return out

    def read_slot(self, name: str, flip: bool = True) -> np.ndarray:
        """Read a texture slot back as (H, W, C) (top row first unless flip=False) or a buffer as bytes
        viewed as float32."""
        item = self.resources[name]
        if isinstance(item, moderngl.Buffer):
            return np.frombuffer(item.read(), dtype=np.float32)
        texture: moderngl.Texture = item
        dtype = {"f1": np.uint8, "f2": np.float16, "f4": np.float32}[texture.dtype] if not texture.depth else np.float32
        components = 1 if texture.depth else texture.components
        data = np.frombuffer(texture.read(), dtype=dtype).reshape(texture.height, texture.width, components)
        return data[::-1] if flip else data

    def read_vpls(self) -> dict[str, np.ndarray]:
        """The last frame's VPLs: ``position`` (N, 3), ``normal`` (N, 3), ``flux`` (N, 3), ``valid`` (N,)."""
        records = self.read_slot("vpl.lights").reshape(-1, 12)
        return {"position": records[:, 0:3], "valid": records[:, 3] > 0, "normal": records[:, 4:7],
                "flux": records[:, 8:11]}

    def query_ism_visibility(self, vpl_ids: np.ndarray, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """ISM visibility of receiver points (with their normals) from VPLs of the last frame, with the
        lookup the indirect pass uses (ism.glsl, same biases). vpl_ids (K,) int, points and normals
        (K, 3) -> (K,) bool."""
        frame, layout = self.last_frame, self.layout
        assert frame is not None and layout is not None and layout.visibility == "ism"
        count = len(vpl_ids)
        shader = self.shaders.compute("ism_query.comp")
        queries = np.zeros((count, 2, 4), dtype=np.float32)
        queries[:, 0, :3] = points
        queries[:, 0, 3] = np.asarray(vpl_ids, dtype=np.int32).view(np.float32)  # bit-cast, read as int
        queries[:, 1, :3] = normals
        query_buffer = self.ctx.buffer(queries.tobytes())
        result_buffer = self.ctx.buffer(reserve=4 * count)
        query_buffer.bind_to_storage_buffer(0)
        self.resources.buffer("vpl.lights").bind_to_storage_buffer(1)
        result_buffer.bind_to_storage_buffer(2)
        self.resources.texture("ism.filled").use(0)
        shader["ismFilled"].value = 0
        set_uniforms(shader, uQueryCount=count, uTileSize=layout.ism_size, uTilesPerRow=layout.tiles_per_row,
                     uDepthScale=frame.depth_scale, uDepthBias=frame.ism_bias * frame.depth_scale)
        shader.run(-(-count // 64))
        self.ctx.memory_barrier()
        visible = np.frombuffer(result_buffer.read(), dtype=np.uint32) > 0
        query_buffer.release()
        result_buffer.release()
        return visible

    def release(self) -> None:
        self._release_passes()
        for scene_gpu in self._scenes.values():
            scene_gpu.release()
        self._scenes.clear()
        self.shaders.release()
        self.ctx.release()
