"""One-sided materials: a glTF material without doubleSided is seen from its front only.

The camera's G-buffer culls such a material's back faces (glTF: "when this value is false, back-face
culling is enabled"); the lights' maps keep both sides, so the same wall still shadows what lies behind
it. A mirroring node must not turn the front faces around.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from renderer.reference import cached_components, mitsuba_installed
from renderer.request import parse_request
from renderer.scenes import load_scene_file

# A 2 m square in the plane z = 0 whose front (counter-clockwise) faces -z, away from a camera at +z,
# and behind it a 6 m square at z = -1 facing +z, toward the camera and the light.
WALL = np.array([[-1, -1, 0], [-1, 1, 0], [1, 1, 0], [1, -1, 0]], dtype=np.float64)
BACK = np.array([[-3, -3, -1], [3, -3, -1], [3, 3, -1], [-3, 3, -1]], dtype=np.float64)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3]])


def _mesh(corners: np.ndarray, double_sided: bool, name: str) -> trimesh.Trimesh:
    material = trimesh.visual.material.PBRMaterial(name=name, baseColorFactor=[200, 200, 200, 255],
                                                  doubleSided=double_sided)
    mesh = trimesh.Trimesh(corners, QUAD_FACES, process=False)
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.zeros((4, 2)), material=material)
    return mesh


def _write_scene(path, wall_double_sided: bool, mirrored: bool = False) -> None:
    scene = trimesh.Scene()
    wall = WALL * [-1, 1, 1] if mirrored else WALL  # mirrored in x, then mirrored back by its node
    wall = wall[[0, 3, 2, 1]] if mirrored else wall
    transform = np.diag([-1.0, 1.0, 1.0, 1.0]) if mirrored else np.eye(4)
    scene.add_geometry(_mesh(wall, wall_double_sided, "wall"), node_name="wall", transform=transform)
    scene.add_geometry(_mesh(BACK, True, "back"), node_name="back")
    scene.export(str(path))


def test_gltf_double_sided_is_read_and_a_mirroring_node_keeps_the_winding(tmp_path):
    for double_sided, mirrored in ((False, False), (True, False), (False, True)):
        path = tmp_path / f"s{int(double_sided)}{int(mirrored)}.glb"
        _write_scene(path, double_sided, mirrored)
        scene = load_scene_file(path)
        sides = {m.name: m.double_sided for m in scene.materials}
        assert sides == {"wall": double_sided, "back": True}
        wall = scene.material_ids == [m.name for m in scene.materials].index("wall")
        p = scene.positions[wall].astype(np.float64)
        facing = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        assert np.allclose(p[..., 2], 0.0) and (facing[:, 2] < 0).all()  # counter-clockwise seen from -z


def test_obj_and_built_in_materials_stay_double_sided():
    from renderer.scenes import build_cornell_box

    assert all(m.double_sided for m in build_cornell_box().materials)


@pytest.mark.parametrize("mirrored", [False, True])
def test_the_camera_culls_a_one_sided_back_face_which_still_casts_its_shadow(renderer, tmp_path, mirrored):
    request = {"width": 32, "height": 32, "vpl_count": 16,
               "camera": {"position": [0, 0, 3], "target": [0, 0, 0], "fov_y": 40},
               "light": {"type": "spot", "position": [0, 0, 2.5], "target": [0, 0, -1], "cutoff_deg": 80,
                         "beam_deg": 70, "intensity": [5, 5, 5]}}
    centre = (slice(13, 19), slice(13, 19))
    seen = {}
    for double_sided in (False, True):
        _write_scene(tmp_path / f"w{int(double_sided)}.glb", double_sided, mirrored)
        for view in ("gbuffer.depth", "direct"):
            result = renderer.render(parse_request({**request, "scene": f"w{int(double_sided)}.glb", "view": view},
                                                   base_dir=tmp_path))
            seen[(double_sided, view)] = result.linear[centre]
    # Double-sided, the camera sees the wall's back (3 m away) at the centre, lit by the light on the
    # same side. One-sided, it looks through the wall at the back square (4 m away), which the wall
    # still shadows: the light's map drew it.
    near, far = seen[(True, "gbuffer.depth")], seen[(False, "gbuffer.depth")]  # white near, black far
    assert far.min() > 0 and near.min() > far.max()
    assert seen[(False, "direct")].max() == 0.0
    assert seen[(True, "direct")].min() > 0.0


@pytest.mark.skipif(not mitsuba_installed(), reason="Mitsuba 3 is not installed (extra 'reference')")
def test_the_reference_sees_the_same_sides_as_the_rasteriser(renderer, tmp_path):
    """Mitsuba's diffuse is black from behind; a double-sided material is wrapped in twosided, so its
    back face is lit as the G-buffer shades it. A one-sided wall seen from behind is black in the
    reference and culled by the rasteriser, which then sees the shadowed square behind it: black too.
    Tolerance: the direct light's mean at the centre within 10% (16 spp, 16 samples)."""
    request = {"width": 32, "height": 32, "vpl_count": 16, "samples": 16, "reference_spp": 16, "view": "direct",
               "camera": {"position": [0, 0, 3], "target": [0, 0, 0], "fov_y": 40},
               "light": {"type": "spot", "position": [0, 0, 2.5], "target": [0, 0, -1], "cutoff_deg": 80,
                         "beam_deg": 70, "intensity": [5, 5, 5]}}
    centre = (slice(13, 19), slice(13, 19))
    for double_sided in (False, True):
        name = f"ref{int(double_sided)}.glb"
        _write_scene(tmp_path / name, double_sided)
        parsed = parse_request({**request, "scene": name}, base_dir=tmp_path)
        reference = cached_components(parsed, load_scene_file(tmp_path / name), cache_dir=None)["direct"][centre]
        ours = renderer.render(parsed).linear[centre]
        if double_sided:
            assert reference.mean() > 0.05 and ours.mean() == pytest.approx(reference.mean(), rel=0.1)
        else:
            assert reference.max() == 0.0 and ours.max() == 0.0
