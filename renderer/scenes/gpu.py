"""A scene's GPU state: its vertex buffer, material textures and point-cloud samples.

Versions say when what a pass reads from the scene changed (``scene.vertices``: the triangles, moved
by a request's ``objects``; ``scene.points``: the cloud's triangle ids and barycentrics), so the
pipeline reruns only the passes that see the change.
"""

from __future__ import annotations

import itertools

import moderngl
import numpy as np

from renderer.core.gl import set_uniforms
from renderer.scenes import Scene
from renderer.scenes.chunks import DrawChunks
from renderer.scenes.objects import ObjectTransform, moved_geometry, object_centres
from renderer.scenes.points import MORTON_CELLS, PointCloud, morton_codes

SRGB8_ALPHA8 = 0x8C43
# One point-cloud sample (points_update.comp's PointSample, std430): its triangle, barycentrics 1 and 2,
# and the surface's albedo there (the reflectance a later VPL generation reflects with).
POINT_SAMPLE_DTYPE = np.dtype([("triangle", "<u4"), ("b1", "<f4"), ("b2", "<f4"), ("unused", "<f4"),
                               ("albedo", "<f4", (4,))])
ALBEDO_TEXTURE_UNIT = 15  # left to the material texture by every pass that draws the scene
_uids = itertools.count(1)
# The exact paraboloid maps of method ir (renderer/passes/ir_shadow.py): a triangle with an edge over
# this fraction of the scene diagonal is drawn as a patch that the GPU splits as finely as each VPL
# sees it (shaders/ir_shadow.tesc), the rest as they are. Few triangles are long: 7,231 of Sibenik's
# 73,553 and 5,756 of Sponza's 66,445 (the box's 30 all are). On llvmpipe a patch costs several plain
# triangles (its tessellation stages, and its pieces near the VPL): PATCH_COST in the pricing.
PATCH_EDGE_FRACTION = 1 / 32
PATCH_COST = 12


def exact_split(triangles: np.ndarray, diagonal: float) -> np.ndarray:
    """Which of the (T, 3, 3) `triangles` method ir draws as patches (a bool per triangle)."""
    edges = np.linalg.norm(triangles - np.roll(triangles, 1, axis=1), axis=2).max(axis=1)
    return edges > PATCH_EDGE_FRACTION * diagonal


def _edge_keys(triangles: np.ndarray, edge: int) -> np.ndarray:
    """A key per triangle for its edge opposite corner `edge`, the same whichever way round it runs
    (its ends' positions to a micrometre, the smaller first): (T,) void."""
    a = np.round(triangles[:, (edge + 1) % 3].astype(np.float64), 6) + 0.0  # + 0.0: no -0.0 keys
    b = np.round(triangles[:, (edge + 2) % 3].astype(np.float64), 6) + 0.0
    smaller = (a[:, 0] < b[:, 0]) | ((a[:, 0] == b[:, 0]) & (
        (a[:, 1] < b[:, 1]) | ((a[:, 1] == b[:, 1]) & (a[:, 2] <= b[:, 2]))))
    first = np.where(smaller[:, None], a, b)
    second = np.where(smaller[:, None], b, a)
    keys = np.ascontiguousarray(np.concatenate([first, second], axis=1))
    return keys.view(np.dtype((np.void, keys.dtype.itemsize * 6))).ravel()


def kept_edges(triangles: np.ndarray, patches: np.ndarray) -> np.ndarray:
    """(T, 3) float32: for each patch's corner i, 1 where the edge opposite it is also an edge of a
    triangle drawn as it is: that edge must stay one chord, as the other triangle's, or a crack opens
    between them. 0 for the plain triangles themselves."""
    plain = np.concatenate([_edge_keys(triangles[~patches], i) for i in range(3)])
    kept = np.zeros((len(triangles), 3), dtype=np.float32)
    for i in range(3):
        kept[patches, i] = np.isin(_edge_keys(triangles[patches], i), plain)
    return kept


def exact_triangle_count(scene: Scene) -> int:
    """What method ir's exact shadow maps cost per VPL, in plain triangles (a patch counted as
    PATCH_COST), objects at rest: the server prices it (server/cost.py)."""
    patches = int(exact_split(scene.positions.astype(np.float64), scene.diagonal).sum())
    return len(scene.positions) - patches + PATCH_COST * patches


def srgb_to_linear(value: np.ndarray) -> np.ndarray:
    return np.where(value <= 0.04045, value / 12.92, ((value + 0.055) / 1.055) ** 2.4)


def point_albedo(scene: Scene, points: PointCloud) -> np.ndarray:
    """(M, 3) linear albedo at each point: the material's times its texture at the point's uv (nearest
    texel of the full-resolution texture, sRGB decoded), as material.glsl shades it."""
    albedo = np.array([m.albedo for m in scene.materials], dtype=np.float64)[scene.material_ids[points.triangle_ids]]
    uv = np.einsum("mk,mkc->mc", points.barycentrics.astype(np.float64), scene.uvs[points.triangle_ids])
    for index, material in enumerate(scene.materials):
        if material.texture is None:
            continue
        mine = scene.material_ids[points.triangle_ids] == index
        height, width = material.texture.shape[:2]
        u, v = uv[mine, 0] % 1.0, uv[mine, 1] % 1.0  # repeat, as GL_REPEAT samples
        x = np.minimum((u * width).astype(int), width - 1)
        y = np.minimum(((1.0 - v) * height).astype(int), height - 1)  # rows top first, v = 0 at the bottom
        albedo[mine] *= srgb_to_linear(material.texture[y, x, :3] / 255.0)
    return albedo.astype(np.float32)


class SceneGpu:
    """A scene's vertex buffer (position, normal, uv per vertex; triangles sorted by material),
    its material textures and its point cloud buffer (vec4 per point)."""

    def __init__(self, ctx: moderngl.Context, scene: Scene) -> None:
        self.ctx = ctx
        self.scene = scene
        self.uid = next(_uids)  # never reused, unlike id(): a new scene is never taken for an old one
        # The soup (T * 3 vertices: the points pass reads triangles from it), and the same vertices
        # indexed (Scene.shared_vertices), which the rasterising passes draw.
        rows = scene.vertex_rows()
        self._shared, indices = scene.shared_vertices
        self.vertex_buffer = ctx.buffer(rows.tobytes())
        self.draw_vertices = ctx.buffer(rows[self._shared].tobytes())
        self.draw_indices = ctx.buffer(indices.tobytes())
        self.vertices_version = 1
        self.positions = scene.positions  # as drawn: moved by the current object transforms
        self.bounds = scene.bounds
        self.object_transforms: dict[int, ObjectTransform] = {}
        self._object_centres: np.ndarray | None = None
        self.ranges = scene.material_ranges()
        # Anisotropic filtering is nearly free on a GPU but doubled the G-buffer and shadow passes of
        # the Sibenik cathedral on llvmpipe (138 -> 62 ms at 800x800).
        software = "llvmpipe" in str(ctx.info["GL_RENDERER"])
        self.anisotropy = 1.0 if software else 8.0
        # The same for blending two mip levels: on llvmpipe a bilinear fetch from the nearer level took
        # Sibenik's 512x512 G-buffer from 29 to 26 ms (a third of it was the albedo fetch),
        # for images within a percent (the sunlit Sibenik's indirect mean within the spread of its seeds).
        self.minification = moderngl.LINEAR_MIPMAP_NEAREST if software else moderngl.LINEAR_MIPMAP_LINEAR
        self.textures = [self._upload_texture(m.texture) for m in scene.materials]
        self.cutout = [m.texture is not None and int(m.texture[..., 3].min()) < 128 for m in scene.materials]
        self.one_sided = [not m.double_sided for m in scene.materials]
        self.chunks = DrawChunks(scene.positions, self.ranges, self.cutout)
        self._vaos: dict[int, moderngl.VertexArray] = {}
        self.points: PointCloud | None = None
        self.points_seed: int | None = None
        self.points_version = 0
        self.point_buffer: moderngl.Buffer | None = None
        # ir's triangles (exact_geometry): the short ones' positions, the long ones' with kept edges
        self._exact: tuple[moderngl.Buffer, moderngl.Buffer] | None = None
        self._exact_counts = (0, 0)  # vertices of each
        self._exact_vaos: dict[int, moderngl.VertexArray] = {}
        # (count, min_area) -> the large triangles' ids and their records (None: to be made from positions)
        self._large: dict[tuple[int, float], tuple[np.ndarray, moderngl.Texture | None]] = {}
        # (count, min_area) -> the cloud's points not on those triangles: indices and Morton order, count
        self._ism_points: dict[tuple[int, float], tuple[moderngl.Buffer | None, moderngl.Buffer | None, int]] = {}

    def set_objects(self, transforms: dict[int, ObjectTransform]) -> None:
        """Move objects (by index) to their transforms; a no-op when nothing changed. The vertex buffer
        is rewritten, so every pass that draws the scene reruns (its version changes)."""
        if transforms == self.object_transforms:
            return
        if self._object_centres is None:
            self._object_centres = object_centres(self.scene)
        positions, normals = moved_geometry(self.scene, transforms, self._object_centres)
        rows = self.scene.vertex_rows(positions, normals)
        self.vertex_buffer.write(rows.tobytes())
        self.draw_vertices.write(rows[self._shared].tobytes())
        self.positions = positions
        self.chunks.set_positions(positions)
        flat = positions.reshape(-1, 3).astype(np.float64)
        self.bounds = np.stack([flat.min(axis=0), flat.max(axis=0)])
        self.object_transforms = dict(transforms)
        self.vertices_version += 1
        self._release_large()  # re-made from the moved triangles on next use
        self._release_exact()  # re-made from the moved triangles on next use

    def ism_points(self, count: int, min_area: float) -> tuple[moderngl.Buffer | None, moderngl.Buffer | None, int]:
        """The cloud's points that do not lie on the large triangles (which the ISMs get exactly): their
        cloud indices in cloud order (a random order) and their Morton order (uvec2 code, cloud index),
        and how many; (None, None, 0) when every point is on one. The same area per point as the cloud."""
        assert self.points is not None
        key = (count, min_area)
        if key not in self._ism_points:
            self.large_triangles(count, min_area)
            ids = self._large[key][0]
            on_large = np.isin(self.points.triangle_ids, ids)
            kept = np.flatnonzero(~on_large).astype(np.uint32)
            morton = self.points.morton[~on_large[self.points.morton[:, 1]]]
            if len(kept) == 0:
                self._ism_points[key] = (None, None, 0)
            else:
                self._ism_points[key] = (self.ctx.buffer(kept.tobytes()),
                                         self.ctx.buffer(np.ascontiguousarray(morton, dtype=np.uint32).tobytes()),
                                         len(kept))
        return self._ism_points[key]

    def _release_ism_points(self) -> None:
        for index, morton, _ in self._ism_points.values():
            for buffer in (index, morton):
                if buffer is not None:
                    buffer.release()
        self._ism_points.clear()

    def _release_large(self) -> None:
        for key, (ids, texture) in self._large.items():
            if texture is not None:
                texture.release()
            self._large[key] = (ids, None)

    def _upload_texture(self, image: np.ndarray | None) -> moderngl.Texture:
        if image is None:
            image = np.full((1, 1, 4), 255, dtype=np.uint8)
        # Image rows come top first; OBJ/glTF (as trimesh gives them) put v = 0 at the bottom.
        data = np.ascontiguousarray(image[::-1])
        texture = self.ctx.texture((image.shape[1], image.shape[0]), 4, data.tobytes(), internal_format=SRGB8_ALPHA8)
        texture.build_mipmaps()
        texture.filter = (self.minification, moderngl.LINEAR)
        texture.anisotropy = self.anisotropy
        return texture

    def input_versions(self) -> dict[str, tuple[int, int]]:
        """Versions of the scene slots the passes read."""
        return {"scene.vertices": (self.uid, self.vertices_version), "scene.points": (self.uid, self.points_version)}

    def vertex_array(self, program: moderngl.Program) -> moderngl.VertexArray:
        key = program.glo
        if key not in self._vaos:
            self._vaos[key] = self.ctx.vertex_array(
                program, [(self.draw_vertices, "3f 3f 2f", "inPosition", "inNormal", "inUV")],
                index_buffer=self.draw_indices, index_element_size=4, skip_errors=True)
        return self._vaos[key]

    def draw(self, opaque: moderngl.Program, cutout: moderngl.Program,
             view: np.ndarray | None = None, nearest_first: bool = True, cull_one_sided: bool = False) -> None:
        """Draw every material range with its albedo and texture: the opaque materials first with
        `opaque`, then those with cut-outs with `cutout` (the variant that discards). A shader that can
        discard turns off llvmpipe's early depth test for its whole draw, so every fragment of the
        overdraw was shaded: Sibenik's 800x800 G-buffer took 83 ms, 17 ms of it geometry. With `view`
        (a view-projection matrix), only the chunks in view, nearest first or in material order
        (chunks.py). With `cull_one_sided`, the back faces of one-sided materials are culled (the
        camera's view: Sponza's are all one-sided, and its G-buffer went 29.5 -> 22.0 ms at 512x512);
        face culling is left off after the draw."""
        if view is None:
            draws = [(self.cutout[m], m, first, count) for want in (False, True) for m, first, count in self.ranges
                     if self.cutout[m] == want]
        else:
            chunks = self.chunks.ordered(view, nearest_first)
            draws = [(self.cutout[c.material], c.material, c.first, c.count) for c in chunks]
        bound: tuple[bool, int] | None = None
        culling = False
        for is_cutout, material_index, first, count in draws:
            if culling != (cull_one_sided and self.one_sided[material_index]):
                culling = not culling
                (self.ctx.enable if culling else self.ctx.disable)(moderngl.CULL_FACE)
            program = cutout if is_cutout else opaque
            if bound != (is_cutout, material_index):  # a material's uniforms and texture once per run
                set_uniforms(program, uAlbedo=tuple(self.scene.materials[material_index].albedo))
                sampler = program.get("uAlbedoTexture", None)
                if sampler is not None:
                    self.textures[material_index].use(ALBEDO_TEXTURE_UNIT)
                    sampler.value = ALBEDO_TEXTURE_UNIT
                bound = (is_cutout, material_index)
            self.vertex_array(program).render(moderngl.TRIANGLES, vertices=3 * count, first=3 * first)
        self.ctx.disable(moderngl.CULL_FACE)

    def exact_geometry(self, plain: moderngl.Program, patch: moderngl.Program
                       ) -> tuple[tuple[moderngl.VertexArray, int], tuple[moderngl.VertexArray, int]]:
        """Method ir's triangles as the scene stands, made on first use: (`plain`'s vertex array of the
        short triangles, vertices) and (`patch`'s of the long ones with their kept edges, vertices)."""
        if self._exact is None:
            triangles = self.positions.astype(np.float32)
            patches = exact_split(triangles.astype(np.float64), self.scene.diagonal)
            kept = kept_edges(triangles, patches)
            rows = np.concatenate([triangles[patches], kept[patches][..., None]], axis=2)  # (P, 3, 4)
            self._exact = (self.ctx.buffer(np.ascontiguousarray(triangles[~patches]).tobytes() or b"\0" * 12),
                           self.ctx.buffer(np.ascontiguousarray(rows, dtype=np.float32).tobytes() or b"\0" * 16))
            self._exact_counts = (3 * int((~patches).sum()), 3 * int(patches.sum()))
        arrays = []
        for program, buffer, layout in ((plain, self._exact[0], ("3f", "inPosition")),
                                        (patch, self._exact[1], ("3f 1f", "inPosition", "inEdgeKept"))):
            if program.glo not in self._exact_vaos:
                self._exact_vaos[program.glo] = self.ctx.vertex_array(program, [(buffer, *layout)])
            arrays.append(self._exact_vaos[program.glo])
        return (arrays[0], self._exact_counts[0]), (arrays[1], self._exact_counts[1])

    def _release_exact(self) -> None:
        for vao in self._exact_vaos.values():
            vao.release()
        self._exact_vaos.clear()
        if self._exact is not None:
            for buffer in self._exact:
                buffer.release()
            self._exact = None

    def large_triangles(self, count: int, min_area: float) -> tuple[moderngl.Texture | None, int]:
        """The scene's `count` largest triangles of at least `min_area` m^2 (rest areas: an object's move
        keeps them), as it stands now, for the ISM splat (shaders/ism_triangles.comp): an rgba32f texture,
        a row per triangle of a corner and both edges from it (a texel fetch, not a storage buffer's
        lane-by-lane load, on llvmpipe); in Morton order of their centres, so a work group's
        lanes hold neighbours, which one VPL sees alike. (None, 0) when there are none."""
        key = (count, min_area)
        if key not in self._large:
            areas = self.scene.triangle_areas
            ids = np.flatnonzero(areas >= min_area)
            if len(ids) > count:
                ids = ids[np.argsort(-areas[ids], kind="stable")[:count]]
            centres = self.scene.positions[ids].mean(axis=1)
            low = centres.min(axis=0) if len(ids) else np.zeros(3)
            span = float(np.ptp(centres, axis=0).max()) if len(ids) else 0.0
            order = np.argsort(morton_codes(centres, low, MORTON_CELLS / max(span, 1e-12)), kind="stable")
            self._large[key] = (ids[order], None)
        ids, texture = self._large[key]
        if len(ids) == 0:
            return None, 0
        if texture is None:
            corners = self.positions[ids].astype(np.float64)
            records = np.zeros((len(ids), 3, 4), dtype=np.float32)
            records[:, 0, :3] = corners[:, 0]
            records[:, 1, :3] = corners[:, 1] - corners[:, 0]
            records[:, 2, :3] = corners[:, 2] - corners[:, 0]
            texture = self.ctx.texture((3, len(ids)), 4, records.tobytes(), dtype="f4")
            texture.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._large[key] = (ids, texture)
        return texture, len(ids)

    def set_points(self, points: PointCloud, seed: int) -> None:
        """Upload the point cloud's samples (triangle id and barycentrics, one 16-byte record each);
        the points pass makes positions and normals from them and the current triangles; and the
        cloud's Morton order, which the ISM splat searches for each VPL's near points."""
        if self.point_buffer is not None:
            self.point_buffer.release()
        records = np.zeros(points.count, dtype=POINT_SAMPLE_DTYPE)
        records["triangle"] = points.triangle_ids
        records["b1"], records["b2"] = points.barycentrics[:, 1], points.barycentrics[:, 2]
        records["albedo"][:, :3] = point_albedo(self.scene, points)
        self._release_ism_points()
        self.point_buffer = self.ctx.buffer(records.tobytes())
        self.points = points
        self.points_seed = seed
        self.points_version += 1

    def release(self) -> None:
        for vao in self._vaos.values():
            vao.release()
        self._release_exact()
        self._release_large()
        self._release_ism_points()
        for texture in self.textures:
            texture.release()
        for buffer in (self.vertex_buffer, self.draw_vertices, self.draw_indices):
            buffer.release()
        if self.point_buffer is not None:
            self.point_buffer.release()
