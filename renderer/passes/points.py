"""The point cloud (method step "point cloud"), rebuilt on the GPU from the current triangles.

The cloud is sampled once per (scene, point_count, seed) by area on the CPU (renderer/scenes/points.py);
each point keeps its triangle id and barycentrics (``scene.points``). This pass turns them into
positions and normals from ``scene.vertices``, so when a request moves an object its points follow
without resampling, and only this pass and the ISM passes after it rerun. Writes
``points.position``, ``points.normal`` and ``points.albedo`` (vec4 per point).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from renderer.core.gl import set_uniforms
from renderer.core.pipeline import Gpu, Layout, RenderPass, Resources, Slot
from renderer.core.records import POINTS_LOCAL_SIZE
from renderer.passes.ism_splat import dispatch_grid

if TYPE_CHECKING:
    from renderer.core.frame import Frame


class PointsPass(RenderPass):
    name = "points"
    depends = ()
    inputs = ("scene.vertices", "scene.points")
    outputs = (
        Slot("points.position", "ssbo", "points", "point-cloud positions (m), vec4 with w = 1"),
        Slot("points.normal", "ssbo", "points", "point-cloud unit normals, vec4"),
        Slot("points.albedo", "ssbo", "points", "surface albedo at each point, vec4 (rgb)"),
    )

    def setup(self, gpu: Gpu, layout: Layout, resources: Resources) -> None:
        self.ctx = gpu.ctx
        self.layout = layout
        self.shader = gpu.shaders.compute("points_update.comp")

    def execute(self, frame: Frame, resources: Resources) -> None:
        scene_gpu = frame.scene_gpu
        assert scene_gpu.point_buffer is not None
        scene_gpu.vertex_buffer.bind_to_storage_buffer(0)
        scene_gpu.point_buffer.bind_to_storage_buffer(1)
        resources.buffer("points.position").bind_to_storage_buffer(2)
        resources.buffer("points.normal").bind_to_storage_buffer(3)
        resources.buffer("points.albedo").bind_to_storage_buffer(4)
        set_uniforms(self.shader, uPointCount=self.layout.point_count)
        self.shader.run(*dispatch_grid(self.layout.point_count, POINTS_LOCAL_SIZE))
        self.ctx.memory_barrier()
