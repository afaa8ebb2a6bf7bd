"""Sweeps and split references (renderer/tools/sweep.py, renderer/tools/cluster.py, renderer/reference.py).

The sweep's own test: a small grid (Cornell box 48x48, vpl_count x samples x method) rendered by the CLI
serially and on a local Dask cluster of 2 worker processes gives the same float32 images bit for bit and
the same table but for its timings. The split reference: one chunk is the one run; 4 chunks agree with
an independent run of the same total spp within its noise; chunks on 2 workers equal chunks here.
The wall times printed are of this 2-core machine shared with other work ("loaded").
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from renderer.errors import RequestError
from renderer.reference import mitsuba_installed
from renderer.request import parse_request
from renderer.tools.sweep import MAX_CASES, TIMING_COLUMNS, parse_sweep

ROOT = Path(__file__).resolve().parent.parent
GRID = {"vpl_count": [8, 32], "samples": [1, 2], "method": ["ism", "rsm"]}
needs_mitsuba = pytest.mark.skipif(not mitsuba_installed(), reason="Mitsuba 3 is not installed (extra 'reference')")


def run_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "renderer", *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def test_a_sweep_expands_every_combination_in_grid_order_with_stable_names():
    sweep = parse_sweep({"base": {"width": 48, "height": 48, "light": {"cutoff_deg": 40}},
                         "grid": {**GRID, "light.intensity": [[1, 1, 1], [2, 2, 2]]}})
    assert len(sweep.cases) == 16
    first, last = sweep.cases[0], sweep.cases[-1]
    assert first.name == "0000-vpl_count=8-samples=1-method=ism-light.intensity=1_1_1"
    assert last.name == "0015-vpl_count=32-samples=2-method=rsm-light.intensity=2_2_2"
    assert dict(last.request.light) == {"cutoff_deg": 40.0, "intensity": (2.0, 2.0, 2.0)}  # merged into base's
    assert (last.request.vpl_count, last.request.samples, last.request.method) == (32, 2, "rsm")
    assert sweep.reference is None
    # What travels to a worker parses back to the same request.
    assert all(parse_request(case.request.to_dict()) == case.request for case in sweep.cases)
    with_reference = parse_sweep({"grid": GRID}, reference={"spp": 64})
    assert (with_reference.reference.spp, with_reference.reference.chunks, with_reference.reference.seed) == (64, 4, 0)


@pytest.mark.parametrize(("sweep", "field"), [
    ({"grid": {"vpl_count": [8, 5000]}}, "grid.vpl_count[1]"),
    ({"grid": {"vpl_count": 8}}, "grid.vpl_count"),
    ({"grid": {"light.intensity": [[1, 1, 1], [1, 1]]}}, "grid.light.intensity[1]"),
    ({"grid": {"camera.fovy": [30]}}, "grid.camera.fovy[0]"),
    ({"grid": {"scene": ["cornell_box", "missing.obj"]}}, "grid.scene[1]"),
    ({"base": {"widht": 64}}, "base.widht"),
    ({"base": {"points_per_ism": 4000}, "grid": {"point_count": [1000, 10000]}}, "base.points_per_ism"),
    ({"grid": {"light": [{}], "light.intensity": [[1, 1, 1]]}}, "grid.light.intensity"),
    ({"grid": {"a": list(range(101)), "b": list(range(100))}}, "grid"),
    ({"reference": {"spp": 0}}, "reference.spp"),
    ({"grids": {}}, "grids"),
])
def test_a_bad_sweep_is_refused_naming_its_field(sweep, field):
    with pytest.raises(RequestError) as refused:
        parse_sweep(sweep)
    assert refused.value.field == field, str(refused.value)
    if field == "grid":
        assert str(MAX_CASES) in str(refused.value)


def test_the_cli_refuses_a_bad_sweep_file_with_exit_code_2_before_rendering(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text(json.dumps({"base": {"width": 48}, "grid": {"vpl_count": [8, 32], "samples": [1, 0]}}))
    result = run_cli("sweep", str(path), "-o", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "error: grid.samples[1]: must be >= 1, not 0 (case 1 of 4: vpl_count=8, samples=0)" in result.stderr
    assert not (tmp_path / "out").exists()


def wall_time(stderr: str) -> str:
    return next(line for line in stderr.splitlines() if " cases (" in line)


def test_a_dask_sweep_with_2_local_workers_equals_a_serial_run_bit_for_bit(tmp_path):
    sweep = {"base": {"width": 48, "height": 48, "point_count": 20_000}, "grid": GRID}
    if mitsuba_installed():  # the metrics against a split reference, made on the cluster too
        sweep["reference"] = {"spp": 16, "chunks": 2}
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(sweep))
    common = ("--npy", "--reference-cache", "none", "--no-progress")
    serial = run_cli("sweep", str(path), "-o", str(tmp_path / "serial"), *common)
    assert serial.returncode == 0, serial.stderr[-3000:]
    cluster = run_cli("sweep", str(path), "-o", str(tmp_path / "cluster"), "--workers", "2", *common)
    assert cluster.returncode == 0, cluster.stderr[-3000:]
    print(f"\nsweep of 8 cases at 48x48 (loaded 2-core machine):\n  {wall_time(serial.stderr)}\n  "
          f"{wall_time(cluster.stderr)}")

    results = {name: json.loads((tmp_path / name / "results.json").read_text()) for name in ("serial", "cluster")}
    rows = results["serial"]["rows"]
    assert len(rows) == 8 and all(not row["error"] for row in rows)
    assert len({row["run"]["worker"] for row in results["cluster"]["rows"]}) == 2  # both workers rendered
    for row in rows:
        images = [np.load(tmp_path / name / row["linear"]) for name in ("serial", "cluster")]
        assert images[0].dtype == np.float32 and images[0].shape == (48, 48, 3)
        np.testing.assert_array_equal(images[0], images[1], err_msg=row["name"])
        assert images[0].mean() > 0
    if "reference" in sweep:
        assert all(row["metrics"] and row["reference"] == "reference-000" for row in rows)
    without_run = [[{k: v for k, v in row.items() if k != "run"} for row in results[name]["rows"]]
                   for name in ("serial", "cluster")]
    assert without_run[0] == without_run[1]
    tables = []
    for name in ("serial", "cluster"):
        with (tmp_path / name / "results.csv").open() as handle:
            table = list(csv.DictReader(handle))
        tables.append([{k: v for k, v in r.items() if k not in TIMING_COLUMNS and not k.startswith("ms.")}
                       for r in table])
    assert tables[0] == tables[1]
    assert [r["vpl_count"] for r in tables[0]] == ["8", "8", "8", "8", "32", "32", "32", "32"]


# -- the split reference ------------------------------------------------------------------------------
@needs_mitsuba
def test_one_chunk_is_the_one_run_and_the_chunks_share_the_spp():
    from renderer.reference import render_components, split_components, split_plan

    assert split_plan(16, 0, 4) == [(4, 0), (4, 4), (4, 8), (4, 12)]
    assert split_plan(10, 5, 4) == [(3, 5), (3, 9), (2, 13), (2, 17)]
    assert split_plan(3, 0, 8) == [(1, 0), (1, 4), (1, 8)]
    request = parse_request({"width": 16, "height": 16, "reference_spp": 4})
    one, split = render_components(request), split_components(request, 1)
    for name in ("direct", "final", "indirect"):
        np.testing.assert_array_equal(one[name], split[name])


@needs_mitsuba
def test_the_mean_of_4_chunks_agrees_with_one_run_of_the_same_spp_within_its_noise():
    """32x32, 16 spp: 4 chunks of 4 spp (seeds 0, 4, 8, 12) against one run at another seed (independent).
    The noise comes from the chunks themselves: per pixel, the variance of a 16-spp mean is the chunks'
    sample variance / 4 (over the pixel's channel mean: its three channels ride one path, correlated
    0.93 here). The image means agree within 4 standard errors of their difference, and the relative
    RMSE between the two is within 0.7 to 1.4 times the one the noise predicts (measured over 40 seeds:
    the ratio 1.0 +- 0.07, the means' z-scores of standard deviation 1.05)."""
    from renderer.metrics import relative_rmse
    from renderer.reference import average_chunks, render_chunk, render_components, split_components, split_plan

    request = parse_request({"width": 32, "height": 32, "reference_spp": 16})
    plan = split_plan(16, request.seed, 4)
    parts = [render_chunk(request.to_dict(), None, spp, seed) for spp, seed in plan]
    split = split_components(request, 4)
    for name in split:
        np.testing.assert_array_equal(split[name], average_chunks(parts, [spp for spp, _ in plan])[name])
    one = render_components(request.with_overrides(seed=1000))
    stack = np.stack([part["final"].astype(np.float64) for part in parts])
    pixel_variance = stack.mean(axis=-1).var(axis=0, ddof=1) / 4
    standard_error = np.sqrt(pixel_variance.sum()) / pixel_variance.size
    difference = float(split["final"].mean(dtype=np.float64) - one["final"].mean(dtype=np.float64))
    channel_variance = stack.var(axis=0, ddof=1) / 4
    predicted = float(np.sqrt(2 * channel_variance.mean()) / one["final"].mean(dtype=np.float64))
    measured = relative_rmse(split["final"], one["final"])
    print(f"\nsplit vs one run (32x32, 16 spp): mean difference {difference / (np.sqrt(2) * standard_error):+.2f} "
          f"standard errors; rel RMSE {measured:.4f}, predicted by the noise {predicted:.4f}")
    assert abs(difference) < 4 * np.sqrt(2) * standard_error
    assert 0.7 * predicted < measured < 1.4 * predicted


@needs_mitsuba
def test_a_split_reference_on_2_workers_equals_the_split_made_here():
    from renderer.reference import split_components
    from renderer.tools.cluster import open_client

    request = parse_request({"width": 24, "height": 24, "reference_spp": 8})
    here = split_components(request, 4, final_only=True)
    with open_client(2) as client:
        there = split_components(request, 4, client, final_only=True)
    np.testing.assert_array_equal(here["final"], there["final"])
