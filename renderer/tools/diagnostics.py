"""Diagnostics that read a rendered frame's state: ISM visibility queries for the cross-check
against exact ray casts. Not part of any method's pipeline."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from renderer.core.gl import set_uniforms
from renderer.core.records import ISM_QUERY_LOCAL_SIZE
from renderer.methods import method

if TYPE_CHECKING:
    from renderer.renderer import Renderer


def query_ism_visibility(renderer: Renderer, vpl_ids: np.ndarray, points: np.ndarray,
                         normals: np.ndarray) -> np.ndarray:
    """Visibility of receiver points (with their normals) from VPLs of the last frame, with the lookup
    the indirect pass uses (ism.glsl, same biases) in its depth maps: the ISMs (method ism) or the
    exact shadow maps (method ir). vpl_ids (K,) int, points and normals (K, 3) -> (K,) bool."""
    frame, pipeline = renderer.last_frame, renderer.pipeline
    assert frame is not None and pipeline is not None, "render a frame first"
    described = method(frame.layout.method)
    slot = described.visibility
    assert slot is not None, f"method {described.name} has no visibility maps"
    ctx = renderer.ctx
    count = len(vpl_ids)
    shader = renderer.shaders.compute("ism_query.comp", described.depth_test_defines())
    queries = np.zeros((count, 2, 4), dtype=np.float32)
    queries[:, 0, :3] = points
    queries[:, 0, 3] = np.asarray(vpl_ids, dtype=np.float32)  # ids as floats (ism_query.comp)
    queries[:, 1, :3] = normals
    query_buffer = ctx.buffer(queries.tobytes())
    result_buffer = ctx.buffer(reserve=4 * count)
    query_buffer.bind_to_storage_buffer(0)
    pipeline.resources.buffer("vpl.lights").bind_to_storage_buffer(1)
    result_buffer.bind_to_storage_buffer(2)
    pipeline.resources.texture(slot).use(0)
    shader["ismFilled"].value = 0
    set_uniforms(shader, **frame.ism_uniforms(), uQueryCount=count)
    shader.run(-(-count // ISM_QUERY_LOCAL_SIZE))
    ctx.memory_barrier()
    visible = np.frombuffer(result_buffer.read(), dtype=np.uint32) > 0
    query_buffer.release()
    result_buffer.release()
    return visible
