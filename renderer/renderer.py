"""The renderer: the public entry point that the CLI, the server and the tests drive.

:class:`Renderer` owns one GL context (use it from one thread), the shader library, the scene cache
and one :class:`~renderer.core.pipeline.Pipeline` per method. ``render(request)`` returns the image of the
requested view, the per-pass timings and the passes that ran. Work is done only where a request
changes it: a scene loads once, a point cloud is sampled once per (scene, point_count, seed),
resources are reallocated only when the layout changes, and a pass reruns only when its inputs did.
"""

from __future__ import annotations

import logging
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import moderngl
import numpy as np

from renderer.core.coherence import CoherentVpls, history_identity
from renderer.core.frame import Frame, build_frame
from renderer.core.gl import check_gl_error, create_context, describe_context
from renderer.core.pipeline import Gpu, Layout, PassTimer, PassTimings, Pipeline
from renderer.core.records import unpack_vpls
from renderer.core.shaders import ShaderLibrary
from renderer.errors import NonFiniteImage
from renderer.methods import accumulates, method
from renderer.passes.present import OUTPUT_SLOTS, MeanPresenter
from renderer.request import DISPLAY_FIELDS, FIELDS, RenderRequest, RequestError
from renderer.scenes import Scene, load_scene
from renderer.scenes.gpu import SceneGpu, exact_triangle_count
from renderer.scenes.objects import pick_object, resolve_objects
from renderer.scenes.points import sample_point_cloud
from renderer.scenes.presets import scene_presets

log = logging.getLogger(__name__)
SCENE_CACHE_SIZE = 3
LOADED_SCENE_CACHE_SIZE = 8  # scenes kept in memory (CPU) for their defaults and the next upload
# Configured pipelines kept, by (method, layout): the stream alternates preview and full-quality
# layouts, and each keeps its reusable passes (shadow map, RSM, VPLs, ISMs) instead of reallocating.
PIPELINE_CACHE_SIZE = 4
PIPELINE_CACHE_BYTES = 1 << 30  # older pipelines are dropped while the kept ones take more than this
ACCUMULATION_CACHE_SIZE = 8  # running means kept, one per stream


@dataclass
class RenderResult:
    """One rendered view.

    ``linear`` (H, W, 3) float32: radiance for final/direct/indirect (W / (sr m^2), no exposure, no tone
    map), the buffer's [0, 1] mapping for buffer views. ``display`` (H, W, 3) uint8 sRGB. Row 0 is the
    top of the image. ``timings`` has the milliseconds of the passes that ran (``ran``, in order);
    ``frame_ms`` is the wall time of the call.
    """

    display: np.ndarray
    linear: np.ndarray | None
    timings: PassTimings
    frame_ms: float
    ran: list[str] = field(default_factory=list)
    info: dict[str, object] = field(default_factory=dict)


@dataclass
class _FrameRun:
    frame: Frame
    ran: list[str]


@dataclass
class Accumulation:
    """A running sum of linear samples of one request (``samples`` aside), float32 like the mean."""

    request: RenderRequest
    total: np.ndarray | None = None
    count: int = 0
    first_display: np.ndarray | None = None  # sample 0's GPU display image, for a 1-sample result
    refused: int = 0  # samples left out for non-finite values (each sample index is used once)

    @property
    def next_sample(self) -> int:
        return self.count + self.refused

    def add(self, linear: np.ndarray, display: np.ndarray) -> None:
        if self.total is None:
            self.total = linear.astype(np.float32).copy()
            self.first_display = display
        else:
            self.total += linear
        self.count += 1

    def mean(self) -> np.ndarray:
        assert self.total is not None
        return self.total / np.float32(self.count)


def non_finite_fraction(image: np.ndarray) -> float:
    """The fraction of an image's pixels with a NaN or infinite channel (0.0 for a clean image)."""
    finite = np.isfinite(image)
    return 0.0 if finite.all() else float(1.0 - finite.all(axis=-1).mean())


SOFTWARE_RASTERISERS = ("llvmpipe", "softpipe", "swrast")


def resolve_timing(timing: str, gl_renderer: str) -> str:
    """``auto``: CPU time around glFinish on a software rasteriser, GL timer queries elsewhere.

    llvmpipe runs compute dispatches outside its timer queries' bracket: a query-timed frame put the
    ISM splat's and pull-push's time under the VPL pass (133 ms "vpl" against 2 ms when finished
    around each pass, 256x256, 1024 VPLs). Finishing costs nothing there, where nothing overlaps."""
    if timing != "auto":
        return timing
    return "finish" if any(name in gl_renderer.lower() for name in SOFTWARE_RASTERISERS) else "query"


class Renderer:
    """Headless GI renderer on one EGL context. Not thread-safe: one thread owns it."""

    def __init__(self, ctx: moderngl.Context | None = None, timing: str = "auto") -> None:
        self.ctx = ctx if ctx is not None else create_context()
        timing = resolve_timing(timing, str(self.ctx.info["GL_RENDERER"]))
        self.shaders = ShaderLibrary(self.ctx)
        idle_target = self.ctx.texture((1, 1), 4)
        self.gpu = Gpu(self.ctx, self.shaders, self.ctx.framebuffer([idle_target]))
        self.timer = PassTimer(self.ctx, timing)
        self.pipelines: OrderedDict[tuple[str, Layout], Pipeline] = OrderedDict()
        self.pipeline: Pipeline | None = None  # the last frame's
        self._scenes: OrderedDict[tuple[str, str | None], SceneGpu] = OrderedDict()
        self._custom_scenes: dict[str, Scene] = {}
        self._loaded: OrderedDict[tuple[str, str | None], Scene] = OrderedDict()
        self._accumulations: OrderedDict[str, Accumulation] = OrderedDict()
        self._presenter: MeanPresenter | None = None  # made at the first accumulated mean shown
        self._histories: OrderedDict[str, tuple[tuple[object, ...], CoherentVpls]] = OrderedDict()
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

    def scene(self, name: str, base_dir: str | None = None) -> SceneGpu:
        """A scene on the GPU, loaded once and kept in a small LRU cache."""
        key = (name, None if name in self._custom_scenes else base_dir)
        scene_gpu = self._scenes.get(key)
        if scene_gpu is None:
            scene_gpu = self._scenes[key] = SceneGpu(self.ctx, self.scene_data(name, base_dir))
            while len(self._scenes) > SCENE_CACHE_SIZE:
                _, evicted = self._scenes.popitem(last=False)
                evicted.release()
        self._scenes.move_to_end(key)
        return scene_gpu

    def scene_data(self, name: str, base_dir: str | None = None) -> Scene:
        """A scene's triangles and materials (CPU), loaded once: a scene on the GPU has them, and a
        small LRU of loaded scenes serves the rest (listing a folder's scenes uploads nothing)."""
        if name in self._custom_scenes:
            return self._custom_scenes[name]
        key = (name, base_dir)
        on_gpu = self._scenes.get(key)
        if on_gpu is not None:
            return on_gpu.scene
        scene = self._loaded.get(key)
        if scene is None:
            scene = self._loaded[key] = load_scene(name, base_dir)
            while len(self._loaded) > LOADED_SCENE_CACHE_SIZE:
                self._loaded.popitem(last=False)
        self._loaded.move_to_end(key)
        return scene

    def scene_defaults(self, name: str, base_dir: str | None = None) -> dict[str, Any]:
        """A scene's default camera and light as plain dicts, its exposure, credits, size, objects and light
        presets (loaded once, not uploaded: GET /api/scenes lists every scene without evicting the
        streamed ones)."""
        scene = self.scene_data(name, base_dir)
        return {"camera": asdict(scene.default_camera), "light": asdict(scene.default_light),
                "exposure": scene.default_exposure, "credits": scene.credits, "triangles": scene.triangle_count,
                "exact_triangles": exact_triangle_count(scene), "notes": list(scene.notes),
                "objects": list(scene.object_names), **scene_presets(scene.name, scene.default_light)}

    def pick(self, request: RenderRequest, x: float, y: float) -> str | None:
        """The object under image point (x, y) (fractions, from the top left) of the request's camera,
        with the request's objects moved; None for the background."""
        scene_gpu = self.scene_gpu(request)
        frame = build_frame(request, scene_gpu)
        return pick_object(scene_gpu.scene, scene_gpu.positions, frame.view_projection, x, y)

    def scene_gpu(self, request: RenderRequest) -> SceneGpu:
        """The request's scene with its objects where the request puts them and its point cloud, sampled
        only when the cloud is new."""
        scene_gpu = self.scene(request.scene, request.base_dir)
        scene_gpu.set_objects(resolve_objects(scene_gpu.scene, request.object_transforms()))
        points = scene_gpu.points
        if points is None or points.count != request.point_count or scene_gpu.points_seed != request.seed:
            scene_gpu.set_points(sample_point_cloud(scene_gpu.scene, request.point_count, request.seed),
                                 request.seed)
        return scene_gpu

    # -- rendering ----------------------------------------------------------------------------------
    def pipeline_for(self, layout: Layout) -> Pipeline:
        """The configured pipeline of a layout (its method's passes), from a small LRU cache."""
        key = (layout.method, layout)
        pipeline = self.pipelines.get(key)
        if pipeline is None:
            pipeline = Pipeline(self.gpu, method(layout.method).build_passes(), self.timer, OUTPUT_SLOTS)
            while self.pipelines and (len(self.pipelines) >= PIPELINE_CACHE_SIZE or self._kept_bytes()
                                      + pipeline.slot_bytes(layout) > PIPELINE_CACHE_BYTES):
                _, evicted = self.pipelines.popitem(last=False)
                evicted.release()
            self.pipelines[key] = pipeline
            pipeline.configure(layout)
        self.pipelines.move_to_end(key)
        return pipeline

    def _kept_bytes(self) -> int:
        return sum(p.slot_bytes(p.layout) for p in self.pipelines.values() if p.layout is not None)

    def render(self, request: RenderRequest, read_linear: bool = True,
               should_stop: Callable[[], bool] | None = None, accumulation: str | None = None,
               history: str | None = None) -> RenderResult:
        """Render the request's view; see :class:`RenderResult` for what comes back.

        ``request.samples`` frames are averaged in linear float32, each with its pixel jitter and VPL
        rotation (renderer/core/sampling.py). With an `accumulation` key, the running mean of that key is
        continued when the request is the same but for ``samples`` (a still view in the stream gets
        1, 2, 4, ... samples without redoing the earlier ones). `should_stop` is asked between passes;
        a True stops the frame with :class:`RenderCancelled` (the samples done so far are kept).
        """
        start = time.perf_counter()
        if method(request.method).path_traced:
            raise RequestError("method", "the reference is path-traced by Mitsuba 3 in a reference "
                                         "process (server/render_child.py), not on the GL context")
        if request.samples > 1 and not accumulates(request.view):  # a visibility map is one sample's
            request = request.with_overrides(samples=1)
        scene_gpu = self.scene_gpu(request)
        vpls = self.coherent_vpls(history, request)
        if request.samples == 1 and accumulation is None:
            frame = self._run_frame(build_frame(request, scene_gpu, vpl_history=vpls), should_stop)
            images = self._timed_readback(True)  # the linear image too: nothing non-finite is shown
            timings = self.timer.collect([*frame.ran, "readback"])
            fraction = non_finite_fraction(images["linear"])
            if fraction:
                log.error("refused a frame with non-finite values (%.1f%% of pixels): %s", 100 * fraction, request)
                raise NonFiniteImage(request.view, fraction)
            if not read_linear:
                images.pop("linear")
            return self._result(frame.frame, images["display"], images.get("linear"), timings, frame.ran, 1, start)
        state = self._accumulation(accumulation, request)
        fresh_first = state.count == 0
        passes: dict[str, float] = {}
        ran: list[str] = []
        last: Frame | None = None
        while state.count < request.samples:
            # Sample 0 may update a stream's persisting VPLs; later samples draw fresh, rotated sets.
            sample = state.next_sample
            step = self._run_frame(build_frame(request, scene_gpu, sample,
                                               vpl_history=vpls if sample == 0 else None), should_stop)
            last = step.frame
            images = self._timed_readback(True)
            for name, ms in self.timer.collect([*step.ran, "readback"]).passes.items():
                passes[name] = passes.get(name, 0.0) + ms
            ran += [name for name in step.ran if name not in ran]
            fraction = non_finite_fraction(images["linear"])
            if not fraction:
                state.add(images["linear"], images["display"])
                continue
            # One bad sample must not poison a still view: it is left out (and said once per view).
            if state.refused == 0:
                log.error("left out sample %d with non-finite values (%.1f%% of pixels): %s", sample,
                          100 * fraction, request)
            state.refused += 1
            if state.refused > request.samples:
                raise NonFiniteImage(request.view, fraction)
        mean = state.mean()
        if last is None:  # nothing new: the kept mean of this key already has the samples asked for
            last = build_frame(request, scene_gpu, state.next_sample - 1)
        radiance = self.pipeline_for(last.layout).views[request.view].view == "radiance"
        # A 1-sample mean just rendered keeps the GPU's own display image (bit-equal to a plain render).
        display = state.first_display if state.count == 1 and fresh_first else self._mean_display(
            mean, radiance, request.exposure, request.tone_map)
        result = self._result(last, display, mean if read_linear else None, PassTimings(passes), ran, state.count,
                              start)
        result.info["refused_samples"] = state.refused
        return result

    def coherent_vpls(self, key: str | None, request: RenderRequest) -> CoherentVpls | None:
        """The persisting VPL set of history `key` (renderer/core/coherence.py), new when the request's
        VPL count, seed, scene, RSM size, light views or VPL sampling differ (None without a key)."""
        if key is None:
            return None
        identity = history_identity(request)
        kept = self._histories.get(key)
        if kept is None or kept[0] != identity:
            kept = (identity, CoherentVpls(request.vpl_count, request.seed))
        self._histories[key] = kept
        self._histories.move_to_end(key)
        while len(self._histories) > ACCUMULATION_CACHE_SIZE:
            self._histories.popitem(last=False)
        return kept[1]

    def _run_frame(self, frame: Frame, should_stop: Callable[[], bool] | None) -> _FrameRun:
        layout = frame.layout
        if method(layout.method).visibility is not None:  # its visibility maps share one atlas
            width, height = layout.atlas_size
            max_size = self.ctx.info["GL_MAX_TEXTURE_SIZE"]
            if max(width, height) > max_size:
                raise RequestError("ism_size", f"the ISM atlas would be {width}x{height}, over this GPU's {max_size}")
        pipeline = self.pipeline_for(layout)
        check_gl_error(self.ctx, "allocating the pipeline")
        self.pipeline, self.last_frame = pipeline, frame
        ran = pipeline.execute(frame, should_stop)
        check_gl_error(self.ctx, f"rendering {frame.view}")
        return _FrameRun(frame, ran)

    def _result(self, frame: Frame, display: np.ndarray, linear: np.ndarray | None, timings: PassTimings,
                ran: list[str], samples: int, start: float) -> RenderResult:
        info = {"scene": frame.scene.name, "credits": frame.scene.credits, "objects": list(frame.scene.object_names),
                **scene_presets(frame.scene.name, frame.scene.default_light),
                "interleave": frame.interleave, "r_min": frame.r_min, "ism_bias": frame.ism_bias,
                "method": frame.layout.method, "notes": list(frame.scene.notes),
                "samples": samples, "bounds": frame.scene.bounds.round(4).tolist()}
        return RenderResult(display, linear, timings, (time.perf_counter() - start) * 1e3, ran, info)

    def _accumulation(self, key: str | None, request: RenderRequest) -> Accumulation:
        """The running mean of `key` if it is of this request (samples and display settings aside: the
        mean is linear). A kept mean with more samples than asked is returned as it is (a stream
        showing its mean again after a display change)."""
        base = replace(request, samples=1, **{name: FIELDS[name].default for name in DISPLAY_FIELDS})
        state = self._accumulations.get(key) if key is not None else None
        if state is None or state.request != base:
            state = Accumulation(base)
            if key is not None:
                self._accumulations[key] = state
                while len(self._accumulations) > ACCUMULATION_CACHE_SIZE:
                    self._accumulations.popitem(last=False)
        if key is not None:
            self._accumulations.move_to_end(key)
        return state

    def invalidate(self) -> None:
        """Make the next frame rerun every pass it needs (a full rerender, for comparisons)."""
        for pipeline in self.pipelines.values():
            pipeline.invalidate()

    def _timed_readback(self, read_linear: bool) -> dict[str, np.ndarray]:
        images: dict[str, np.ndarray] = {}
        self.timer.run("readback", lambda: images.update(self._read_outputs(read_linear)))
        return images

    def _read_outputs(self, read_linear: bool) -> dict[str, np.ndarray]:
        assert self.pipeline is not None
        out = {"display": self.pipeline.read_rgb("present.display")}
        if read_linear:
            out["linear"] = self.pipeline.read_rgb("present.linear")
        return out

    # -- reading slots back (tests, diagnostics) ----------------------------------------------------
    def read_slot(self, name: str, flip: bool = True) -> np.ndarray:
        """A slot of the last frame's pipeline: a texture as (H, W, C), top row first unless flip=False;
        a buffer as float32 values."""
        assert self.pipeline is not None, "render a frame first"
        return self.pipeline.read_slot(name, flip)

    def read_vpls(self, every_generation: bool = False) -> dict[str, np.ndarray]:
        """The last frame's VPLs: ``position``, ``normal``, ``flux`` (N, 3) and ``valid`` (N,); the first
        generation (from the RSM), or with `every_generation` all of them with their bounce flux."""
        assert self.pipeline is not None, "render a frame first"
        vpls = unpack_vpls(self.pipeline.resources.buffer("vpl.all" if every_generation else "vpl.lights").read())
        if not every_generation:
            count = self.pipeline.layout.vpl_count  # type: ignore[union-attr]
            vpls = {name: values[:count] for name, values in vpls.items()}
        return vpls

    def _mean_display(self, mean: np.ndarray, radiance: bool, exposure: float, tone_map: str) -> np.ndarray:
        """An accumulated mean's display image, by the present shader on the GPU (MeanPresenter)."""
        if self._presenter is None:
            self._presenter = MeanPresenter(self.ctx, self.shaders, self.gpu.idle_framebuffer)
        return self._presenter.display(mean, radiance, exposure, tone_map)

    def release(self) -> None:
        if self._presenter is not None:
            self._presenter.release()
            self._presenter = None
        for pipeline in self.pipelines.values():
            pipeline.release()
        self.pipelines.clear()
        for scene_gpu in self._scenes.values():
            scene_gpu.release()
        self._scenes.clear()
        self.shaders.release()
        self.ctx.release()
