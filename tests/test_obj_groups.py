"""An OBJ's objects are its o (else g) groups, whatever materials they share (issue 19, part 4): the
hand-written seven-group Cornell box (tests/data/cornell_seven_groups.obj) lists its seven groups, a
request moves one of them and nothing else; the rules for files without groups, faces before the first
group, groups that do not partition the faces, and names that are not safe; the project's scenes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from renderer.request import RequestError, parse_request
from renderer.scenes import load_scene_file
from renderer.scenes.obj_groups import safe_names
from renderer.scenes.objects import moved_geometry, object_centres, resolve_objects
from tests.conftest import requires_scene

SEVEN = Path(__file__).parent / "data" / "cornell_seven_groups.obj"
SEVEN_OBJECTS = ["floor", "ceiling", "backwall", "leftwall", "rightwall", "shortblock", "tallblock"]
TALL_BOX = np.array([[0.29, 0.0, 0.28], [0.46, 0.33, 0.46]])  # the file's tallblock corners
MOVE = {"tallblock": {"translate": [-0.1, 0.0, 0.05]}}


def triangles_of(scene, name: str) -> np.ndarray:
    return scene.positions[scene.object_ids == scene.object_names.index(name)]


def test_the_seven_groups_are_the_objects_each_with_its_material():
    scene = load_scene_file(SEVEN)
    assert scene.object_names == SEVEN_OBJECTS
    assert sorted(m.name for m in scene.materials) == ["green", "red", "white"]  # shared, not one per group
    counts = {name: len(triangles_of(scene, name)) for name in SEVEN_OBJECTS}
    assert counts == {**dict.fromkeys(SEVEN_OBJECTS[:5], 2), "shortblock": 10, "tallblock": 10}
    material_of = {name: {scene.materials[i].name for i in scene.material_ids[scene.object_ids == k]}
                   for k, name in enumerate(scene.object_names)}
    assert material_of == {"floor": {"white"}, "ceiling": {"white"}, "backwall": {"white"}, "leftwall": {"red"},
                           "rightwall": {"green"}, "shortblock": {"white"}, "tallblock": {"white"}}
    tall = triangles_of(scene, "tallblock").reshape(-1, 3)
    np.testing.assert_allclose([tall.min(axis=0), tall.max(axis=0)], TALL_BOX, atol=1e-6)
    assert [m.albedo for m in scene.materials if m.name == "red"] == [(0.63, 0.065, 0.05)]  # the MTL's Kd


def test_moving_tallblock_moves_only_its_faces():
    scene = load_scene_file(SEVEN)
    transforms = resolve_objects(scene, parse_request({"scene": str(SEVEN), "objects": MOVE}).object_transforms())
    positions, _ = moved_geometry(scene, transforms, object_centres(scene))
    mine = scene.object_ids == scene.object_names.index("tallblock")
    np.testing.assert_allclose(positions[mine] - scene.positions[mine], np.broadcast_to([-0.1, 0, 0.05], (10, 3, 3)),
                               atol=1e-6)
    np.testing.assert_array_equal(positions[~mine], scene.positions[~mine])
    with pytest.raises(RequestError, match="objects.white"):  # the materials are no longer the objects
        resolve_objects(scene, parse_request({"objects": {"white": {"scale": 2}}}).object_transforms())


def test_a_request_moving_tallblock_changes_the_image_only_where_the_block_was_or_is(renderer):
    defaults = renderer.scene_defaults(str(SEVEN))  # what GET /api/scenes lists
    assert defaults["objects"] == SEVEN_OBJECTS
    base = {"scene": str(SEVEN), "width": 48, "height": 48, "vpl_count": 4, "point_count": 1000,
            "view": "gbuffer.position"}
    still = renderer.render(parse_request(base)).linear.astype(np.float64)
    moved = renderer.render(parse_request({**base, "objects": MOVE})).linear.astype(np.float64)
    low, high = load_scene_file(SEVEN).bounds  # the view maps x, y, z across the scene's box
    world_still, world_moved = low + still * (high - low), low + moved * (high - low)
    changed = np.abs(moved - still).max(axis=-1) > 1e-4
    assert changed.sum() > 50  # the block is in view and moved

    def inside(world: np.ndarray, box: np.ndarray) -> np.ndarray:
        return ((world >= box[0] - 0.01) & (world <= box[1] + 0.01)).all(axis=-1)

    on_block = inside(world_still, TALL_BOX) | inside(world_moved, TALL_BOX + [-0.1, 0.0, 0.05])
    assert not (changed & ~on_block).any(), f"{int((changed & ~on_block).sum())} pixels changed off the block"


def write(folder: Path, name: str, body: str) -> Path:
    (folder / "m.mtl").write_text("newmtl a\nKd 1 0 0\nnewmtl b\nKd 0 1 0\n")
    path = folder / name
    path.write_text("mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 1 1\n" + body)
    return path


@pytest.mark.parametrize(("body", "objects"), [
    ("usemtl b\nf 1 2 3\nusemtl a\nf 1 2 4\n", ["b", "a"]),  # no groups: its materials, in file order
    ("usemtl a\nf 1 2 3\nf 1 2 4\n", ["plain"]),  # no groups, one material: the file
    ("usemtl a\nf 1 2 3\no first\nf 1 2 4\no second\nusemtl b\nf 2 3 4\n", ["plain", "first", "second"]),
    ("o first\nusemtl a\nf 1 2 3\no second\nf 1 2 4\no first\nusemtl b\nf 2 3 4\n", ["first", "second"]),
    ("o both\ng one\nusemtl a\nf 1 2 3\ng two\nf 1 2 4\n", ["one", "two"]),  # one o: its g groups
    ("o one\ng x\nusemtl a\nf 1 2 3\no two\ng x\nf 1 2 4\n", ["one", "two"]),  # o first
    ("o whole\nusemtl a\nf 1 2 3\nusemtl b\nf 1 2 4\n", ["whole"]),  # one group: one object
    ("g wall left\nusemtl a\nf 1 2 3\ng wall right\nusemtl b\nf 1 2 4\n", ["a", "b"]),  # not a partition
    # group lines after the faces they mean (as CornellBox-Original.obj): its materials
    ("g a\nusemtl a\nf 1 2 3\nusemtl b\nf 1 2 4\ng b\nusemtl b\nf 2 3 4\n", ["a", "b"]),
    ("g Cube.001\nusemtl a\nf 1 2 3\ng Cube_001\nf 1 2 4\ng a&b=c\nf 2 3 4\ng\nf 2 3 5\n",
     ["Cube_001", "Cube_001_2", "a_b_c", "default"]),
])
def test_objects_of_an_obj(tmp_path, body, objects):
    scene = load_scene_file(write(tmp_path, "plain.obj", body))
    assert scene.object_names == objects
    assert len(set(scene.object_ids.tolist())) == len(objects)  # each holds faces


def test_group_lines_are_read_as_trimesh_reads_the_file(tmp_path):
    """CRLF lines, a group name that is not ASCII, and a `usemtl` inside a group line of the kind not
    used (trimesh would take it for a material switch: such lines are blanked before it reads them)."""
    body = "o first\r\nusemtl a\r\nf 1 2 3\r\no sécond\r\ng usemtl b\r\nf 1 2 4\r\n"
    scene = load_scene_file(write(tmp_path, "crlf.obj", body))
    assert scene.object_names == ["first", "s_cond"]
    assert [m.name for m in scene.materials] == ["a"]


def test_names_are_safe_and_unique():
    assert safe_names(["__proto__", "", "a.b", "a_b", "a.b", "x" * 80, "x" * 80 + "y"]) == [
        "proto", "object", "a_b", "a_b_2", "a_b", "x" * 64, "x" * 62 + "_2"]


def test_the_project_scenes_objects():
    # Groups: one per sphere and wall.
    sphere = load_scene_file(requires_scene("cornell/CornellBox-Sphere.obj"))
    assert sphere.object_names == ["leftSphere", "rightSphere", "floor", "ceiling", "backWall", "rightWall",
                                   "leftWall", "light"]
    # Its `g shortBox` / `g tallBox` lines follow the boxes' faces (by the OBJ rules the short box is in
    # `leftWall`): its materials, which carry the intended names, are its objects.
    original = load_scene_file(requires_scene("cornell/CornellBox-Original.obj"))
    assert original.object_names == ["floor", "ceiling", "backWall", "rightWall", "leftWall", "shortBox", "tallBox",
                                     "light"]  # in the order the file first uses them
    assert len(triangles_of(original, "shortBox")) == 12 and len(triangles_of(original, "leftWall")) == 2
    assert load_scene_file(requires_scene("sibenik/sibenik.obj")).object_names == ["sibenik"]  # one `o` group
