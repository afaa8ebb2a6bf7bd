"""The camera's draws in chunks (renderer/scenes/chunks.py): culled to the view and drawn nearest first,
the G-buffer is the one of every triangle drawn in material order, up to ties of equal depth."""

from __future__ import annotations

import numpy as np

from renderer.passes.gbuffer import GBufferPass
from renderer.request import parse_request
from renderer.scenes.chunks import DrawChunks

SIBENIK = "scenes/sibenik/sibenik.obj"


def test_culled_and_ordered_draws_give_the_same_gbuffer(renderer, monkeypatch):
    near = {"camera": {"position": [-17.5, -11.0, 0.0], "target": [0.0, -9.0, 0.0], "fov_y": 40.0}}
    other = {"camera": {"position": [-16.0, -11.0, 0.5], "target": [0.0, -9.0, 0.0], "fov_y": 40.0}}
    base = {"scene": SIBENIK, "width": 128, "height": 128, "vpl_count": 16, "view": "gbuffer.position"}
    chunked = renderer.render(parse_request({**base, **near}), read_linear=True).linear
    scene_gpu = renderer.scene(SIBENIK, None)
    frame = renderer.last_frame
    drawn = scene_gpu.chunks.ordered(frame.view_projection)
    assert 0 < len(drawn) < len(scene_gpu.chunks.chunks), "a view that leaves some of the cathedral out"
    renderer.render(parse_request({**base, **other}))  # the G-buffer reruns for the next camera
    monkeypatch.setattr(GBufferPass, "view", lambda self, frame: None)  # every triangle, material order
    everything = renderer.render(parse_request({**base, **near}), read_linear=True).linear
    # The same up to ties of equal depth (coplanar triangles: measured 1 pixel of 16384, 7 micrometres).
    differs = np.abs(chunked - everything).max(axis=2) > 0
    assert differs.mean() < 1e-3 and float(np.abs(chunked - everything).max()) < 1e-3


def test_chunks_behind_the_eye_are_culled_and_the_rest_come_nearest_first():
    # Three unit triangles along -z at z = -2, -5, -9, one behind the eye at z = +3, one material each.
    zs = [-5.0, 3.0, -9.0, -2.0]
    positions = np.array([[[-0.5, -0.5, z], [0.5, -0.5, z], [0.0, 0.5, z]] for z in zs], dtype=np.float32)
    chunks = DrawChunks(positions, [(i, i, 1) for i in range(4)], [False, False, True, False])
    f, near, far = 1.0 / np.tan(np.radians(30.0)), 0.1, 100.0  # a camera at the origin looking down -z
    depth = ((far + near) / (near - far), 2 * far * near / (near - far))
    projection = np.array([[f, 0, 0, 0], [0, f, 0, 0], [0, 0, *depth], [0, 0, -1, 0]])
    order = [c.material for c in chunks.ordered(projection)]
    assert order == [3, 0, 2]  # the opaque ones nearest first, then the cut-out one; the one behind culled


def test_a_chunk_that_reaches_far_comes_after_one_that_ends_near():
    # A long floor strip from z = -0.5 to -40 and a small triangle at z = -3 above it: the floor's box is
    # nearer at its near end, but the small one hides part of it, so it is drawn first; in an
    # orthographic view down -z as in a perspective one.
    floor = [[-1.0, -1.0, -0.5], [1.0, -1.0, -0.5], [0.0, -1.0, -40.0]]
    small = [[-0.2, 0.0, -3.0], [0.2, 0.0, -3.0], [0.0, 0.3, -3.0]]
    positions = np.array([floor, small], dtype=np.float32)
    chunks = DrawChunks(positions, [(0, 0, 1), (1, 1, 1)], [False, False])
    f, near, far = 1.0 / np.tan(np.radians(45.0)), 0.1, 100.0
    depth = ((far + near) / (near - far), 2 * far * near / (near - far))
    perspective = np.array([[f, 0, 0, 0], [0, f, 0, 0], [0, 0, *depth], [0, 0, -1, 0]])
    orthographic = np.array([[0.2, 0, 0, 0], [0, 0.2, 0, 0], [0, 0, -2 / (far - near), -(far + near) / (far - near)],
                             [0, 0, 0, 1]])
    for view in (perspective, orthographic):
        assert [c.material for c in chunks.ordered(view)] == [1, 0]


def test_the_light_views_culled_and_ordered_are_the_same_maps(renderer, monkeypatch):
    base = {"scene": SIBENIK, "width": 64, "height": 64, "vpl_count": 16, "rsm_size": 128, "shadow_map_size": 256}
    spot = {"type": "spot", "position": [8.0, -6.0, 0.0], "target": [8.0, -13.5, 0.0], "cutoff_deg": 40.0,
            "beam_deg": 30.0}
    moved = {**spot, "position": [7.0, -6.0, 0.5]}
    views = ("rsm.flux", "rsm.position", "shadow.depth")

    def maps() -> list[np.ndarray]:  # each view after the same frames before it: the light moved, then back
        shown = []
        for view in views:
            renderer.render(parse_request({**base, "lights": [moved], "view": view}))
            shown.append(renderer.render(parse_request({**base, "lights": [spot], "view": view}),
                                         read_linear=True).linear)
        return shown

    chunked = maps()
    monkeypatch.setattr(DrawChunks, "ordered", lambda self, *view: list(self.chunks))  # all, in material order
    everything = maps()
    for view, a, b in zip(views, chunked, everything, strict=True):
        # Ties of equal depth only: measured 0.5% of the position view's pixels differ, by 6e-8 (rounding).
        d = np.abs(a - b).max(axis=2)
        assert (d > 1e-5).mean() < 1e-3 and float(d.max()) < 1e-3, view
