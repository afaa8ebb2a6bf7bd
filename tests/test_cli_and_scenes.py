"""The CLI end to end, scene loading (built-in and the shared real scenes), the point cloud, and the
pipeline's edge checks and shader error messages."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import requires_scene
from PIL import Image

from renderer.core.pipeline import PipelineError, RenderPass, Slot, check_edges
from renderer.core.shaders import ShaderError, ShaderLibrary
from renderer.methods import method
from renderer.request import parse_request
from renderer.scenes import build_cornell_box, load_scene_file
from renderer.scenes.points import sample_point_cloud


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "renderer", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=300)


def test_cli_renders_png_and_linear_npy(tmp_path):
    request = tmp_path / "request.json"
    request.write_text(json.dumps({"width": 64, "height": 48, "vpl_count": 32, "point_count": 5000}))
    png, npy = tmp_path / "out.png", tmp_path / "out.npy"
    done = run_cli("render", str(request), "-o", str(png))
    assert done.returncode == 0, done.stderr
    assert "indirect" in done.stderr and "ms" in done.stderr  # the per-pass breakdown
    image = Image.open(png)
    assert image.size == (64, 48) and image.mode == "RGB"
    done = run_cli("render", str(request), "-o", str(npy), "--view", "direct", "--size", "40")
    assert done.returncode == 0, done.stderr
    radiance = np.load(npy)
    assert radiance.shape == (40, 40, 3) and radiance.dtype == np.float32
    # Row 0 is the top: the spot points down, so the floor (bottom rows) is lit and the ceiling is not.
    assert radiance[-8:].mean() > 10 * radiance[:4].mean()


def test_cli_compares_an_image_with_a_reference_as_the_api_does(tmp_path):
    from renderer.metrics import compare

    rng = np.random.default_rng(0)
    reference = rng.uniform(0.1, 1.0, (24, 32, 3)).astype(np.float32)
    image = reference * np.float32(1.1)
    black = np.zeros_like(reference)
    for name, array in (("image", image), ("reference", reference), ("black", black), ("flat", reference[..., 0])):
        np.save(tmp_path / f"{name}.npy", array)
    done = run_cli("compare", str(tmp_path / "image.npy"), str(tmp_path / "reference.npy"))
    assert done.returncode == 0, done.stderr
    metrics = json.loads(done.stdout)
    expected = compare(image, reference, with_flip=True)
    assert metrics == pytest.approx(expected) and metrics["mean_ratio"] == pytest.approx(1.1)
    # Two black images are 0 / 0: null, as POST /api/compare says it, never Infinity (no JSON has it).
    done = run_cli("compare", str(tmp_path / "black.npy"), str(tmp_path / "black.npy"), "--no-flip")
    assert done.returncode == 0 and "Infinity" not in done.stdout and "NaN" not in done.stdout
    assert json.loads(done.stdout) == {"rel_rmse": None, "rel_rmse4": None, "mean_ratio": None}
    for bad, words in ((("flat", "reference"), "must be a finite (H, W, 3) image"), (("missing", "reference"),
                                                                                         "not a readable .npy")):
        done = run_cli("compare", *(str(tmp_path / f"{name}.npy") for name in bad))
        assert done.returncode == 2 and words in done.stderr, done.stderr
    np.save(tmp_path / "small.npy", reference[:8])
    done = run_cli("compare", str(tmp_path / "small.npy"), str(tmp_path / "reference.npy"))
    assert done.returncode == 2 and "render both at one size" in done.stderr


def test_cli_reports_bad_input_with_the_field_and_exit_code_2(tmp_path):
    done = run_cli("render", "-o", str(tmp_path / "x.png"), "--vpls", "5000")
    assert done.returncode == 2 and "vpl_count" in done.stderr
    bad = tmp_path / "bad.json"
    bad.write_text('{"width": 64, "colour": 1}')
    done = run_cli("render", str(bad), "-o", str(tmp_path / "x.png"))
    assert done.returncode == 2 and "colour: unknown field" in done.stderr
    for body, field in (('{"width": NaN}', "width"), ('{"seed": Infinity}', "seed"), ('{"width": 1e400}', "width")):
        bad.write_text(body)  # Python's json reads these; an integer field refuses them, naming itself
        done = run_cli("render", str(bad), "-o", str(tmp_path / "x.png"))
        assert done.returncode == 2 and f"{field}: must be an integer" in done.stderr, done.stderr
    done = run_cli("render", "-o", str(tmp_path / "x.jpg"))
    assert done.returncode == 2 and ".png or .npy" in done.stderr
    assert not (tmp_path / "x.png").exists()
    # An output that cannot be written is refused before the render, in one line, not as a traceback.
    (tmp_path / "folder.png").mkdir()
    for output, reason in ((tmp_path / "folder.png", "is a folder"), (Path("/proc/x.png"), "cannot be written")):
        done = run_cli("render", "-o", str(output), "--size", "16")
        assert done.returncode == 2 and reason in done.stderr and "Traceback" not in done.stderr, done.stderr
        assert " total " not in done.stderr  # no timings: nothing was rendered
    # The bench's short name, given to the renderer: the error names the project's file it means.
    done = run_cli("render", "-o", str(tmp_path / "x.png"), "--size", "16", "--scene", "sibenik")
    assert done.returncode == 2 and "the project's scenes/ has sibenik/sibenik.obj" in done.stderr, done.stderr


def test_cornell_box_geometry_is_the_measured_box():
    scene = build_cornell_box()
    np.testing.assert_allclose(scene.bounds, [[0, 0, 0], [0.556, 0.5488, 0.5592]], atol=1e-6)
    assert scene.triangle_count == 30
    # Walls face into the box: the floor's normals point up, the red wall's toward -x.
    floor = np.all(np.abs(scene.positions[..., 1]) < 1e-9, axis=1)
    assert floor.sum() == 2 and np.all(scene.normals[floor][..., 1] > 0.99)
    red = scene.material_ids == 1
    assert np.all(scene.normals[red][..., 0] < -0.99)


def test_point_cloud_is_area_weighted_with_triangle_ids_and_barycentrics():
    scene = build_cornell_box()
    points = sample_point_cloud(scene, 200_000, seed=3)
    corners = scene.positions[points.triangle_ids].astype(np.float64)
    rebuilt = np.einsum("mk,mkc->mc", points.barycentrics.astype(np.float64), corners)
    np.testing.assert_allclose(rebuilt, points.positions, atol=1e-5)
    assert np.all(points.barycentrics >= 0) and np.allclose(points.barycentrics.sum(axis=1), 1, atol=1e-6)
    share = np.bincount(points.triangle_ids, minlength=scene.triangle_count) / points.count
    expected = scene.triangle_areas / scene.triangle_areas.sum()
    np.testing.assert_allclose(share, expected, atol=4 * np.sqrt(expected.max() / points.count))
    assert points.area_per_point == pytest.approx(scene.triangle_areas.sum() / points.count)
    again = sample_point_cloud(scene, 200_000, seed=3)
    np.testing.assert_array_equal(again.positions, points.positions)


@pytest.mark.parametrize(("relative", "min_triangles", "textured"), [
    ("cornell/CornellBox-Original.obj", 30, False),
    ("sibenik/sibenik.obj", 70_000, True),
    ("sponza/sponza.glb", 60_000, True),
])
def test_shared_scenes_load_and_render(renderer, relative, min_triangles, textured):
    path = requires_scene(relative)
    scene = load_scene_file(path)
    assert scene.triangle_count >= min_triangles
    assert any(m.texture is not None for m in scene.materials) == textured
    assert scene.credits
    result = renderer.render(parse_request({"scene": str(path), "width": 64, "height": 64, "vpl_count": 64,
                                            "point_count": 20_000}))
    geometry = renderer.read_slot("gbuffer.position")[..., 3] > 0
    assert geometry.mean() > 0.9, "the default camera must look at the scene"
    direct = renderer.render(parse_request({"scene": str(path), "width": 64, "height": 64, "vpl_count": 64,
                                            "point_count": 20_000, "view": "direct"})).linear
    assert (direct.sum(axis=2) > 0).mean() > 0.05, "the default light must light part of the view"
    assert result.linear.mean() > direct.mean(), "indirect light adds to the direct light"


def test_exact_kd_is_read_from_the_mtl():
    path = requires_scene("cornell/CornellBox-Original.obj")
    albedos = {m.name: m.albedo for m in load_scene_file(path).materials}
    assert albedos["leftWall"] == (0.63, 0.065, 0.05)


def test_pipeline_edges_are_checked_and_both_ends_named():
    passes = method("ism").build_passes()
    check_edges(passes)

    class Early(RenderPass):
        name = "early"
        inputs = ("vpl.lights",)
        outputs = (Slot("early.out", "rgba8", "screen", ""),)

    with pytest.raises(PipelineError, match="'early' reads slot 'vpl.lights'.*written later, by vpl"):
        check_edges([Early(), *passes])

    class Twice(RenderPass):
        name = "twice"
        outputs = (Slot("gbuffer.albedo", "rgba8", "screen", ""),)

    with pytest.raises(PipelineError, match="'gbuffer.albedo' is written by both 'gbuffer' and 'twice'"):
        check_edges([*passes, Twice()])


def test_shader_errors_name_the_file_and_line(renderer, tmp_path):
    (tmp_path / "lib.glsl").write_text("float helper() {\n    return 1.0;\n}\n")
    (tmp_path / "broken.comp").write_text(
        'layout(local_size_x = 1) in;\n#include "lib.glsl"\nvoid main() {\n    float x = undefined_name;\n}\n'
    )
    library = ShaderLibrary(renderer.ctx, tmp_path)
    with pytest.raises(ShaderError, match=r"broken\.comp:4"):
        library.compute("broken.comp")
    with pytest.raises(ShaderError, match="shader file not found"):
        library.compute("missing.comp")


def test_bench_passes_prints_throughput_beside_ceilings(tmp_path):
    import subprocess
    import sys

    result = subprocess.run([sys.executable, "-m", "renderer.tools.bench", "--passes", "--scene", "cornell_box",
                             "--vpls", "64", "--points", "5000", "--width", "64", "--height", "64", "--frames", "1",
                             "--warmup", "0", "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    output = result.stdout + result.stderr
    for unit in ("VPL-pixel evaluations", "points", "texel visits", "pixels"):
        assert unit in output
    assert "of ceiling" in output and "%" in output



def test_shader_ab_reruns_one_pass_with_each_folders_programs(tmp_path):
    """`python -m renderer.tools.shader_ab` (in a process of its own: it makes its own GL context):
    each folder's programs are built from its own files (a broken variant fails naming its file), and
    it prints a median per folder."""
    import shutil

    from renderer.core.shaders import SHADER_DIR

    def shader_ab(*args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "renderer.tools.shader_ab", "--rounds", "2", "--request",
                               '{"width": 32, "height": 32, "vpl_count": 16, "point_count": 2000}', *args],
                              capture_output=True, text=True, timeout=300)

    variant = tmp_path / "variant"
    shutil.copytree(SHADER_DIR, variant)
    result = shader_ab("--pass", "present", str(SHADER_DIR), str(variant))
    assert result.returncode == 0, result.stderr[-2000:]
    lines = result.stdout.splitlines()
    assert len(lines) == 2 and lines[0].startswith(f"{SHADER_DIR}: present median") and "(1.00x the first)" in lines[0]
    assert lines[1].startswith(f"{variant}: present median")
    (variant / "present.frag").write_text((variant / "present.frag").read_text().replace("void main() {",
                                                                                        "void main() { broken;"))
    result = shader_ab("--pass", "present", str(SHADER_DIR), str(variant))
    assert result.returncode != 0 and "present.frag" in result.stderr
    result = shader_ab("--pass", "nonesuch", str(SHADER_DIR))
    assert result.returncode != 0 and "no pass 'nonesuch'" in result.stderr
    assert shader_ab("--pass", "present", str(tmp_path)).returncode == 2  # not a shader folder
    bad = subprocess.run([sys.executable, "-m", "renderer.tools.shader_ab", "--pass", "present", "--request",
                          "{\"width\": -5}", str(SHADER_DIR)], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "--request: width" in bad.stderr and "Traceback" not in bad.stderr


def test_bench_baseline_measures_each_row_on_another_commit_and_prints_the_ratio(tmp_path):
    """`--baseline REV` runs REV's own bench in a temporary worktree, row by row beside this tree's, and
    leaves no worktree behind; REV here is 6a9f17c, whose bench lived at renderer/bench.py and had no
    --motion (a shallow clone without it: HEAD, the same bench)."""
    import json
    import subprocess
    import sys

    from renderer.tools.baseline import REPO_ROOT

    if subprocess.run(["git", "-C", str(REPO_ROOT), "rev-parse", "HEAD"], capture_output=True).returncode != 0:
        pytest.skip("not a git checkout (the GPU check's copy of the tree): no commit to compare with")
    known = subprocess.run(["git", "-C", str(REPO_ROOT), "cat-file", "-e", "6a9f17c^{commit}"], capture_output=True)
    rev = "6a9f17c" if known.returncode == 0 else "HEAD"
    before = subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "list"], capture_output=True, text=True).stdout
    out = tmp_path / "rows.json"
    result = subprocess.run([sys.executable, "-m", "renderer.tools.bench", "--scene", "cornell_box", "--vpls", "16",
                             "--points", "2000", "--width", "48", "--height", "48", "--frames", "1", "--warmup", "0",
                             "--motion", "camera", "--baseline", rev, "--json", str(out), "--out", str(tmp_path)],
                            capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-2000:]
    assert f"This tree against {rev}" in result.stdout and "x |" in result.stdout
    found = json.loads(out.read_text())
    theirs = found["baseline"]["rows"]
    assert len(theirs) == len(found["rows"]) == 1 and theirs[0]["frame_ms"] > 0
    assert {"gbuffer", "indirect"} <= set(theirs[0]["passes"])
    after = subprocess.run(["git", "-C", str(REPO_ROOT), "worktree", "list"], capture_output=True, text=True).stdout
    assert after == before
    bad = subprocess.run([sys.executable, "-m", "renderer.tools.bench", "--scene", "cornell_box", "--vpls", "16",
                          "--baseline", "no-such-rev", "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=120)
    assert bad.returncode == 2 and "--baseline no-such-rev" in bad.stderr

def test_scene_defaults_load_a_scene_without_uploading_it(renderer, tmp_path):
    obj = tmp_path / "two_groups.obj"
    obj.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\ng first\nusemtl a\nf 1 2 3\ng second\nusemtl b\nf 1 2 4\n")
    gpu_scenes = len(renderer._scenes)
    defaults = renderer.scene_defaults(str(obj))
    assert defaults["objects"] == ["first", "second"] and defaults["triangles"] == 2
    assert len(renderer._scenes) == gpu_scenes  # listing a scene evicts nothing from the GPU cache
    renderer.render(parse_request({"scene": str(obj), "width": 16, "height": 16, "vpl_count": 1,
                                   "point_count": 1000, "objects": {"second": {"translate": [0.1, 0, 0]}}}))


def test_a_closed_pipe_ends_the_cli_quietly_and_a_bad_setting_is_named_in_one_line():
    # `python -m renderer fields | head -1` printed a BrokenPipeError traceback; a bad ISM_ variable
    # gave pydantic's page of traceback.
    root = Path(__file__).resolve().parent.parent
    piped = subprocess.run(f"{sys.executable} -m renderer fields | head -1", shell=True, cwd=root,
                           capture_output=True, text=True, timeout=120)
    assert piped.stdout.startswith("| field") and "Traceback" not in piped.stderr, piped.stderr
    # A default the stream cannot start from started a server whose every stream failed (1006, a
    # traceback each) while /api/ready said 200: now it is refused at start, naming the variable.
    for variable, value, words in (("ISM_SCENE_DIRS", "notjson", "ISM_SCENE_DIRS: not valid JSON"),
                                   ("ISM_MAX_PIXELS", "abc", "ISM_MAX_PIXELS: Input should be a valid integer"),
                                   ("ISM_DEFAULT_SCENE", "nope", "ISM_DEFAULT_SCENE: unknown scene 'nope'"),
                                   ("ISM_MAX_SPLATS", "1000", "the stream's default frame"),
                                   ("ISM_STREAM_WIDTH", "4096", "ISM_STREAM_WIDTH: width * height must be <="),
                                   ("ISM_ALLOWED_HOSTS", '["localhost:8000"]', "a host name without its port"),
                                   ("ISM_ALLOWED_ORIGINS", '["demo.example"]', "an origin is scheme://host"),
                                   ("ISM_RENDER_DEVICES", "0", "a list is written as JSON")):
        env = {**os.environ, variable: value, "ISM_STREAM_HEIGHT": "4096" if variable == "ISM_STREAM_WIDTH" else "512"}
        bad = subprocess.run([sys.executable, "-m", "server", "--port", "1"], cwd=root, capture_output=True,
                             text=True, timeout=120, env=env)
        assert bad.returncode == 2 and words in bad.stderr and "Traceback" not in bad.stderr, bad.stderr
    # A device that is not there: one line naming the variable the operator set, no traceback.
    bad = subprocess.run([sys.executable, "-m", "server", "--port", "8958"], cwd=root, capture_output=True, text=True,
                         timeout=120, env={**os.environ, "ISM_RENDER_DEVICES": "[63]"})
    assert bad.returncode != 0 and "ISM_RENDER_DEVICES names device 63, but EGL lists" in bad.stderr, bad.stderr
    assert "Traceback" not in bad.stderr, bad.stderr
