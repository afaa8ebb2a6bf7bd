"""VPL sampling (method step "virtual point lights"): VPLs from strata of the RSM.

The RSM's texels in Morton order form a curve; strata are runs of it. ``vpl_sampling``:

- ``flux`` (default): equal-flux strata. A running sum of the RSM's flux along the curve
  (``vpl.cdf``, one work group) is cut into ``vpl_count`` intervals of equal luminance flux; VPL i
  sits where the running sum passes (i + u_i) / N of the total and carries its interval's RGB flux.
  Every VPL carries the same luminance flux and none lands on a dark texel.
- ``stratified`` / ``importance``: ``vpl_count`` runs of equal length, each VPL with its run's total
  flux on a uniformly chosen lit texel (``stratified``) or one chosen in proportion to flux.
- ``view``: VPLs where they light what the camera sees (after Georgiev and Slusallek 2010, "Simple and
  robust iterative importance sampling of virtual point lights"): VIEW_CANDIDATES x vpl_count
  equal-flux candidates, each weighed by its unoccluded light on a grid of G-buffer probes
  (vpl_view_weight.comp), and vpl_count of them resampled in proportion to that weight mixed with a
  uniform share (VIEW_UNIFORM, so a candidate the probes miss can still be drawn), each carrying its
  flux over vpl_count times its probability. Unbiased: the flux sums to the RSM's in expectation, not
  in every frame. For light that enters through openings (a sun over a cathedral, whose equal-flux
  VPLs land mostly on the sunlit roof outside), at the cost of the VPLs and their ISMs following the
  camera too.

Except with ``view``, the VPL flux sums to the RSM flux exactly, and u_i is a fixed per-VPL random number (a
static pattern, stable while the light moves) that accumulated samples rotate. A frame with a
stream's persisting set (``frame.vpl_history``) updates that set against the RSM instead
(renderer/core/coherence.py: kept VPLs stay put, their flux from their RSM cells). Writes
``vpl.lights``: an SSBO of ``vpl_count`` records {position, normal, flux} (48 bytes each) per
generation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from renderer.core.coherence import RsmTiles
from renderer.core.gl import bind_textures, set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.core.records import VPL_STRIDE_BYTES
from renderer.core.sampling import VIEW_CANDIDATES, VIEW_PROBES, splat_seed, vpl_rotation

if TYPE_CHECKING:
    import moderngl

    from renderer.core.frame import Frame

EQUAL_FLUX_GROUP = 64  # local size of vpl_equal_flux.comp
VIEW_UNIFORM = 0.1  # vpl_sampling "view": the share of uniform probability (defensive: none is never drawn)
VIEW_INPUTS = ("gbuffer.position", "gbuffer.normal", "gbuffer.albedo")


def threads_per_vpl(texels_per_stratum: int) -> int:
    """Work-group size of the equal-count strata: about 32 texels a thread, 4 to 64 threads (measured
    best on llvmpipe)."""
    wanted = -(-texels_per_stratum // 32)
    return min(64, max(4, 1 << (wanted - 1).bit_length()))


class VplPass(RenderPass):
    name = "vpl"
    depends = ("seed", "vpl_history")
    kept = True  # a still view's first sample, kept for a camera move (renderer/core/kept.py)
    # The point cloud places the later generations of VPLs (bounces > 1).
    inputs = ("rsm.position", "rsm.normal", "rsm.flux", "points.position", "points.normal", *VIEW_INPUTS)
    outputs = (
        Slot("vpl.lights", "ssbo", "vpl", "VPL records: position, normal, flux (W)"),
        Slot("vpl.cdf", "ssbo", "rsm_texels", "running sums of the RSM's flux (RGB, luminance) along the "
             "Morton curve: the equal-flux strata's table"),
    )

    def reads(self, view: str) -> tuple[str, ...]:
        # The G-buffer only where the VPLs are drawn toward the view: else a camera move keeps them.
        view_mode = getattr(self, "layout", None) is not None and self.layout.vpl_sampling == "view"
        return self.inputs if view_mode else tuple(s for s in self.inputs if s not in VIEW_INPUTS)

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        self.view_mode = layout.vpl_sampling == "view"
        # Toward the view, the probes are the camera's G-buffer: the camera aspect (jitter included) states
        # it, so a still view restarted at the same camera finds its first sample kept (kept.py).
        self.depends = (*VplPass.depends, "camera") if self.view_mode else VplPass.depends
        self.unversioned = VIEW_INPUTS
        self.equal_flux = layout.vpl_sampling in ("flux", "view")
        if self.view_mode:
            candidates = VIEW_CANDIDATES * layout.vpl_count
            self.candidates = gpu.ctx.buffer(reserve=VPL_STRIDE_BYTES * candidates)
            self.weights = gpu.ctx.buffer(reserve=4 * candidates)
            self.weight_shader = gpu.shaders.compute("vpl_view_weight.comp")
        if self.equal_flux:
            self.cdf_shader = gpu.shaders.compute("rsm_flux_cdf.comp")
            self.shader = gpu.shaders.compute("vpl_equal_flux.comp")
        else:
            threads = threads_per_vpl(layout.light_views * layout.rsm_size**2 // layout.vpl_count)
            self.shader = gpu.shaders.compute(
                "vpl_sample.comp", {"VPL_IMPORTANCE": layout.vpl_sampling == "importance", "THREADS": threads}
            )
        self.bounce_shader = gpu.shaders.compute("vpl_bounce_positions.comp") if layout.bounces > 1 else None

    def atlas_uniforms(self) -> dict[str, int]:
        layout = self.layout
        return {"uRsmSize": layout.rsm_size, "uRsmTilesPerRow": layout.light_tiles_per_row,
                "uRsmViews": layout.light_views}

    def execute(self, frame: Frame, resources: Resources) -> None:
        if frame.vpl_history is not None:
            self.update_history(frame, resources)
        else:
            self.draw_fresh(frame, resources)
        if self.bounce_shader is not None:
            layout = self.layout
            resources.buffer("vpl.lights").bind_to_storage_buffer(0)
            resources.buffer("points.position").bind_to_storage_buffer(2)
            resources.buffer("points.normal").bind_to_storage_buffer(3)
            set_uniforms(self.bounce_shader, uVplCount=layout.vpl_count, uTotalVpls=layout.total_vpls,
                         uPointCount=layout.point_count, uSeed=splat_seed(frame.seed, frame.sample))
            self.bounce_shader.run(-(-(layout.total_vpls - layout.vpl_count) // EQUAL_FLUX_GROUP))
        self.ctx.memory_barrier()

    def update_history(self, frame: Frame, resources: Resources) -> None:
        """The stream's persisting set against this frame's RSM (read back: the set lives on the CPU).
        Its first frame, and a fresh start, are this pass's own fresh set (as a request without history
        gets); a frame whose lights did not move since the set's last one reuses that frame's VPLs."""
        history = frame.vpl_history
        assert history is not None
        lights = (frame.aspect("lights"), frame.scene_input_versions())
        toward = frame.aspect("camera") if self.view_mode else None
        moved, history.view_key = history.view_key != toward, toward  # drawn toward another view: afresh
        records = history.records if history.lights_key == lights and not moved else None
        if records is None:
            layout = self.layout
            atlases = [np.frombuffer(resources.texture(name).read(), dtype=np.float32).reshape(
                *layout.size_of("rsm")[::-1], 4) for name in ("rsm.position", "rsm.normal", "rsm.flux")]
            rsm = RsmTiles.from_atlas(*atlases, frame.light_views, layout.rsm_size, layout.light_tiles_per_row)
            records = None if moved else history.update(rsm, frame.scene.diagonal)
        history.lights_key = lights
        if records is None:
            self.draw_fresh(frame, resources)
            self.ctx.memory_barrier()
            fresh = resources.buffer("vpl.lights").read(size=VPL_STRIDE_BYTES * self.layout.vpl_count)
            history.adopt(np.frombuffer(fresh, dtype=np.float32).reshape(-1, 12), rsm, frame.scene.diagonal)
            return
        resources.buffer("vpl.lights").write(records.tobytes())

    def release(self) -> None:
        if getattr(self, "view_mode", False):
            self.candidates.release()
            self.weights.release()

    def draw_fresh(self, frame: Frame, resources: Resources) -> None:
        if self.view_mode:
            self.draw_toward_view(frame, resources)
            return
        self.draw_candidates(frame, resources, resources.buffer("vpl.lights"), self.layout.vpl_count)

    def draw_toward_view(self, frame: Frame, resources: Resources) -> None:
        """vpl_sampling "view" (see the module docstring): candidates, their weights, the resampling."""
        count = self.layout.vpl_count
        candidates = VIEW_CANDIDATES * count
        self.draw_candidates(frame, resources, self.candidates, candidates)
        self.ctx.memory_barrier()
        self.candidates.bind_to_storage_buffer(0)
        self.weights.bind_to_storage_buffer(1)
        bind_textures(self.weight_shader, {"gbufferPosition": resources.texture("gbuffer.position"),
                                           "gbufferNormal": resources.texture("gbuffer.normal"),
                                           "gbufferAlbedo": resources.texture("gbuffer.albedo")})
        set_uniforms(self.weight_shader, uCandidates=candidates, uProbes=VIEW_PROBES,
                     uScreen=self.layout.size_of("screen"), uRMin2=frame.r_min**2)
        self.weight_shader.run(-(-candidates // EQUAL_FLUX_GROUP))
        self.ctx.memory_barrier()
        records = np.frombuffer(self.candidates.read(), dtype=np.float32).reshape(candidates, 12)
        weights = np.frombuffer(self.weights.read(), dtype=np.float32).astype(np.float64)
        resampled = resample_toward_view(records, weights, count, frame.seed, frame.sample)
        resources.buffer("vpl.lights").write(resampled.tobytes())

    def draw_candidates(self, frame: Frame, resources: Resources, target: moderngl.Buffer, count: int) -> None:
        target.bind_to_storage_buffer(0)
        resources.buffer("vpl.cdf").bind_to_storage_buffer(1)
        if self.equal_flux:
            # The table depends only on the RSM; rebuilt with the VPLs because the pass reruns only when
            # the RSM or the seed changed, and it costs one pass over the RSM's texels.
            bind_textures(self.cdf_shader, {"rsmFlux": resources.texture("rsm.flux")})
            set_uniforms(self.cdf_shader, **self.atlas_uniforms())
            self.cdf_shader.run(1)
            self.ctx.memory_barrier()
        bind_textures(self.shader, {
            "rsmPosition": resources.texture("rsm.position"),
            "rsmNormal": resources.texture("rsm.normal"),
            "rsmFlux": resources.texture("rsm.flux"),
        })
        set_uniforms(
            self.shader, uVplCount=count, **self.atlas_uniforms(), uSeed=frame.seed,
            uRotation=vpl_rotation(frame.sample),
        )
        groups = -(-count // EQUAL_FLUX_GROUP) if self.equal_flux else count
        self.shader.run(groups)


def resample_toward_view(records: np.ndarray, weights: np.ndarray, count: int, seed: int, sample: int) -> np.ndarray:
    """`count` of the candidate records (M, 12), drawn by systematic resampling with probability q =
    (1 - VIEW_UNIFORM) w / sum(w) + VIEW_UNIFORM / M, each with its flux over count x q: the expected
    image is the candidates' (any q > 0 wherever a candidate lights something keeps it unbiased), and a
    candidate the probes weigh heavily is drawn several times (its light then comes from one place, in
    shares). Weights that are all 0 or not finite fall back to the uniform draw."""
    m = len(records)
    lit = (records[:, 3] > 0) & np.isfinite(records).all(axis=1)  # a candidate on geometry: drawable
    finite = np.isfinite(weights) & (weights >= 0)
    top = float(weights[lit & finite].max()) if np.any(lit & finite) else 0.0
    weights = np.where(lit & finite, weights, np.where(lit & (weights == np.inf), top, 0.0))  # inf: the largest
    total = float(weights.sum())
    q = np.where(lit, VIEW_UNIFORM / max(int(lit.sum()), 1), 0.0)
    q = q + (1.0 - VIEW_UNIFORM) * (weights / total if total > 0 and np.isfinite(total) else q / VIEW_UNIFORM)
    if not q.sum() > 0:
        return records[:count].copy()
    q = q / q.sum()
    u = np.random.default_rng([seed, sample, 0x71E3]).random()
    cdf = np.cumsum(q)
    cdf[np.flatnonzero(q)[-1]:] = 1.0  # no target past the last drawable candidate, whatever the rounding
    chosen = np.searchsorted(cdf, (np.arange(count) + u) / count, side="right").clip(0, m - 1)
    out = records[chosen].astype(np.float32)
    out[:, 8:11] = (records[chosen, 8:11].astype(np.float64) / (count * q[chosen, None])).astype(np.float32)
    return out
