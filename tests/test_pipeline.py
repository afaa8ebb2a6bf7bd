"""The pipeline's structure and reuse: declared graphs per method, culling per view, views equal the
slots, and frames that rerun only what changed giving the image of a full rerender."""

from __future__ import annotations

import numpy as np
import pytest

from renderer.core.pipeline import SCENE_INPUTS, PipelineError, cull, view_slots
from renderer.core.records import VPL_STRIDE_BYTES, glsl_header, pack_vpls, unpack_vpls
from renderer.methods import METHODS, method
from renderer.request import VIEWS, parse_request

LIGHT_PASSES = {"shadow", "rsm", "vpl", "ism_splat", "pullpush"}
RASTER_METHODS = [m.name for m in METHODS.values() if not m.path_traced]
SMALL = {"width": 48, "height": 40, "vpl_count": 64, "point_count": 5000, "ism_size": 32}


@pytest.mark.parametrize("name", RASTER_METHODS)
def test_every_view_of_every_method_has_its_inputs_written_upstream(name):
    passes = build_passes(name)
    for view in method(name).views:
        needed = cull(passes, view, ("present.linear", "present.display"))
        written = set(SCENE_INPUTS)
        for render_pass in needed:
            missing = set(render_pass.reads(view)) - written
            assert not missing, f"{name}/{view}: {render_pass.name} reads {missing} that no earlier pass wrote"
            written.update(slot.name for slot in render_pass.outputs)
        assert needed[-1].name == "present"


def test_the_rsm_method_declares_no_ism_slot():
    passes = build_passes("rsm")
    declared = {s for p in passes for s in p.inputs} | {slot.name for p in passes for slot in p.outputs}
    assert not [s for s in declared if s.startswith("ism.")]
    assert not [v for v in method("rsm").views if v.startswith("ism.")]
    assert {"ism.raw", "ism.filled"} <= set(method("ism").views)


@pytest.mark.parametrize("name", RASTER_METHODS)
def test_views_are_the_slots_that_declare_a_view(name):
    """The catalogue states a method's views without GL; they are exactly its passes' view slots,
    radiance from the last pass back (final leads), then the buffers in pipeline order."""
    passes = build_passes(name)
    slots = {slot.view_name: slot for p in passes for slot in p.outputs if slot.view is not None}
    radiance = [s.view_name for p in reversed(passes) for s in p.outputs if s.view == "radiance"]
    buffers = [s.view_name for p in passes for s in p.outputs if s.view not in (None, "radiance")]
    assert method(name).views == (*radiance, *buffers)
    assert set(method(name).views) == set(slots) == set(view_slots(passes))
    assert method(name).views[0] == "final"
    present = passes[-1]
    # Every view's slot, and what the compose pass reads: the final view composes in the present pass.
    compose_inputs = {s for p in passes if p.name == "compose" for s in p.inputs}
    assert set(present.inputs) == {slot.name for slot in slots.values()} | compose_inputs
    assert set(present.reads("final")) == compose_inputs
    assert set(VIEWS) >= set(method(name).views)


def build_passes(name):
    return method(name).build_passes()


def test_a_buffer_view_culls_the_gi_chain():
    passes = build_passes("ism")
    needed = [p.name for p in cull(passes, "gbuffer.albedo", ("present.display",))]
    assert needed == ["gbuffer", "present"]
    assert [p.name for p in cull(passes, "shadow.depth", ("present.display",))] == ["shadow", "present"]
    assert "vpl_overlay" not in [p.name for p in cull(passes, "final", ("present.display",))]


def test_a_view_of_another_method_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="view: ism.filled is not a view of method 'rsm'"):
        parse_request({"method": "rsm", "view": "ism.filled"})
    assert parse_request({"visibility": "none"}).method == "rsm"
    with pytest.raises(ValueError, match="visibility"):
        parse_request({"visibility": "none", "method": "ism"})
    assert parse_request({"method": "rsm"}).with_overrides(visibility="ism").method == "ism"


def test_a_cycle_free_graph_is_still_checked_when_built():
    from renderer.core.pipeline import Pipeline, RenderPass, Slot

    class Reader(RenderPass):
        name = "reader"
        inputs = ("nowhere.slot",)
        outputs = (Slot("reader.out", "rgba8", "screen", ""),)

    with pytest.raises(PipelineError, match="'reader' reads slot 'nowhere.slot' \\(no pass writes it\\)"):
        Pipeline(None, [Reader()], None, ())  # type: ignore[arg-type]


def test_vpl_records_round_trip_and_match_the_glsl_header():
    rng = np.random.default_rng(1)
    position, normal, flux = rng.random((5, 3)), rng.random((5, 3)), rng.random((5, 3))
    data = pack_vpls(position, normal, flux, np.array([1, 0, 1, 1, 0]))
    assert len(data) == 5 * VPL_STRIDE_BYTES
    back = unpack_vpls(data)
    np.testing.assert_allclose(back["flux"], flux.astype(np.float32))
    assert back["valid"].tolist() == [True, False, True, True, False]
    assert f"#define VPL_STRIDE_BYTES {VPL_STRIDE_BYTES}" in glsl_header()
    assert glsl_header().count("vec4 ") * 16 == VPL_STRIDE_BYTES


# -- reuse -------------------------------------------------------------------------------------------
def render_fresh(renderer, request):
    renderer.invalidate()
    return renderer.render(request)


def test_a_camera_only_frame_skips_the_light_passes_and_equals_a_full_rerender(renderer):
    base = parse_request(SMALL)
    first = renderer.render(base)
    assert set(first.ran) >= LIGHT_PASSES or set(first.ran) == {"present"}  # first frame, or a cached one
    moved = base.with_overrides(camera={"position": [0.35, 0.30, -0.75]})
    incremental = renderer.render(moved)
    assert not LIGHT_PASSES & set(incremental.ran), incremental.ran
    assert {"gbuffer", "indirect", "present"} <= set(incremental.ran)
    assert "compose" not in incremental.ran, "the final view composes in the present pass"
    assert not LIGHT_PASSES & set(incremental.timings.passes), "skipped passes have no timing"
    full = render_fresh(renderer, moved)
    assert set(full.ran) >= LIGHT_PASSES
    np.testing.assert_allclose(incremental.linear, full.linear, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(incremental.display, full.display)


@pytest.mark.parametrize(("method_name", "kept"), [
    ("ism", {"vpl", "ism_splat", "pullpush", "bounce"}), ("ir", {"vpl", "ir_shadow", "bounce"})])
def test_a_camera_move_after_accumulating_restores_the_first_samples_light_side(renderer, method_name, kept):
    """Later samples draw other VPLs and splat other ISMs; a camera move goes back to sample 0, whose
    light side was kept (renderer/core/kept.py): copied back, not redrawn, and bit-equal to a fresh frame.
    An accumulation afterwards still gives the same mean as from scratch."""
    base = parse_request({**SMALL, "method": method_name, "bounces": 2})
    render_fresh(renderer, base)
    for samples in (2, 4):
        renderer.render(base.with_overrides(samples=samples), accumulation="still")
    moved = base.with_overrides(camera={"position": [0.35, 0.30, -0.75]})
    incremental = renderer.render(moved)
    assert {f"kept:{name}" for name in kept} <= set(incremental.ran), incremental.ran
    assert not kept & set(incremental.ran), incremental.ran
    full = render_fresh(renderer, moved)
    assert kept <= set(full.ran)
    np.testing.assert_allclose(incremental.linear, full.linear, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(incremental.display, full.display)
    renderer.render(base.with_overrides(samples=4), accumulation="again")  # keeps sample 0 of `base`
    again = renderer.render(moved.with_overrides(samples=4), accumulation="moved")
    fresh = render_fresh(renderer, moved.with_overrides(samples=4))
    np.testing.assert_allclose(again.linear, fresh.linear, rtol=0, atol=1e-6)


@pytest.mark.parametrize(("change", "must_run", "must_skip"), [
    ({"light": {"position": [0.27, 0.52, 0.29]}}, {"shadow", "rsm", "vpl", "ism_splat", "indirect"}, {"gbuffer"}),
    ({"exposure": 1.5}, {"present"}, {"gbuffer", "direct", "indirect", "shadow"}),
    ({"r_min": 0.05}, {"indirect", "blur", "present"}, {"gbuffer", "vpl", "ism_splat"}),
    ({"seed": 3}, {"vpl", "ism_splat", "pullpush", "indirect"}, {"gbuffer", "shadow", "rsm"}),
    ({"view": "indirect"}, {"compose", "present"}, {"gbuffer", "indirect"}),  # final fuses compose
    ({"method": "rsm"}, {"gbuffer", "indirect"}, {"ism_splat", "pullpush"}),
])
def test_each_change_reruns_what_depends_on_it_and_equals_a_full_rerender(renderer, change, must_run, must_skip):
    base = parse_request(SMALL)
    render_fresh(renderer, base)
    changed = base.with_overrides(**change)
    incremental = renderer.render(changed)
    assert must_run <= set(incremental.ran), incremental.ran
    assert not must_skip & set(incremental.ran), incremental.ran
    full = render_fresh(renderer, changed)
    np.testing.assert_allclose(incremental.linear, full.linear, rtol=0, atol=1e-6)


@pytest.mark.parametrize("scale", [1, 2])
def test_the_fused_final_view_equals_direct_plus_the_compose_pass_indirect(renderer, scale):
    """The final view composes in the present pass; the indirect view comes from the compose pass:
    the two paths of the one shared composition (compose.glsl) agree to float rounding."""
    request = parse_request({**SMALL, "indirect_scale": scale})
    views = {view: renderer.render(request.with_overrides(view=view)) for view in ("final", "direct", "indirect")}
    assert "compose" not in views["final"].ran and "compose" in views["indirect"].ran
    np.testing.assert_allclose(views["final"].linear, views["direct"].linear + views["indirect"].linear,
                               rtol=1e-5, atol=1e-6)


def test_a_still_frame_runs_no_pass_and_a_buffer_view_no_gi_pass(renderer):
    request = parse_request(SMALL)
    renderer.render(request)
    again = renderer.render(request)
    assert again.ran == []
    albedo = parse_request({**SMALL, "view": "gbuffer.albedo", "camera": {"position": [0.2, 0.3, -0.7]}})
    result = renderer.render(albedo)
    assert result.ran == ["gbuffer", "present"]


def test_timing_auto_finishes_on_software_rasterisers_and_queries_on_gpus():
    from renderer.renderer import resolve_timing

    assert resolve_timing("auto", "llvmpipe (LLVM 15.0.6, 256 bits)") == "finish"
    assert resolve_timing("auto", "NVIDIA H100 80GB HBM3/PCIe/SSE2") == "query"
    assert resolve_timing("query", "llvmpipe (LLVM 15.0.6, 256 bits)") == "query"


@pytest.mark.parametrize("name", sorted(name for name in METHODS if not method(name).path_traced))
def test_every_slot_is_priced_by_a_request_field(name):
    """The cost bounds (renderer/layout.py: estimate) attribute each slot's memory to the field that sizes
    it: a slot of a new size class without a field would make every request of the method an error."""
    from renderer.layout import SIZE_CLASS_FIELDS, estimate, method_slots

    assert {slot.size for slot in method_slots(name)} <= set(SIZE_CLASS_FIELDS)
    assert estimate(parse_request({"method": name})).memory_bytes >= 0


def test_the_rgb_readback_is_the_slots_first_three_channels_top_row_first(renderer):
    result = renderer.render(parse_request({"width": 48, "height": 32, "vpl_count": 16}))
    for name, image in (("present.linear", result.linear), ("present.display", result.display)):
        rgb = renderer.pipeline.read_rgb(name)
        assert rgb.shape == (32, 48, 3) and rgb.flags.c_contiguous
        np.testing.assert_array_equal(rgb, renderer.read_slot(name)[..., :3])
        np.testing.assert_array_equal(rgb, image)
    assert not np.array_equal(result.linear, result.linear[::-1])  # so the row order is tested


def test_long_passes_stop_between_their_batches_and_the_batches_change_no_pixel(renderer, monkeypatch):
    # The gather in bands of rows, the ISM splats and ir's exact maps in batches of VPLs: a stop request
    # is honoured between them (a client that leaves no longer waits out a 15 s draw), and the image is
    # the same. The sphere's box has cloud points to splat; the built-in box only large triangles.
    from renderer.errors import RenderCancelled
    from renderer.passes import indirect, ir_shadow, ism_splat

    cases = ({"interleave": 1}, {"method": "ir"}, {}, {"scene": "cornell/CornellBox-Sphere.obj"})
    for fields in cases:
        request = parse_request({"width": 64, "height": 64, "vpl_count": 64, "seed": 3, **fields})
        whole = renderer.render(request).linear
        monkeypatch.setattr(indirect, "BAND_EVALUATIONS", 64 * 64)  # a band of one row
        monkeypatch.setattr(ir_shadow, "BATCH_TRIANGLES", 1)  # one VPL a batch
        monkeypatch.setattr(ism_splat, "SPLAT_BATCH", 30)  # one VPL a dispatch (the box: 30 triangles)
        renderer.render(request.with_overrides(seed=4))  # the next render reruns every pass
        assert np.array_equal(renderer.render(request).linear, whole), fields
        asked = iter(range(10**6))
        stop = lambda asked=asked: next(asked) >= 30  # noqa: E731  (past the pipeline's own checks)
        with pytest.raises(RenderCancelled, match="stopped in the (indirect|ir_shadow|ism_splat) pass"):
            renderer.render(request.with_overrides(seed=5), should_stop=stop)
        monkeypatch.undo()
