"""A sweep's run when things go wrong (renderer/tools/sweep_run.py): a run stopped part way writes its
tables with every case and ``--resume`` renders only the rest, to the same images; a case whose
reference's copy the cluster lost is sent again with the reference scattered anew; a cluster without
workers stops the run and says so, instead of waiting for ever."""

from __future__ import annotations

import json

import numpy as np
import pytest

import renderer.tools.cluster as cluster
import renderer.tools.sweep_run as sweep_run
from renderer.reference import mitsuba_installed
from renderer.tools.sweep import parse_sweep, payload_of
from renderer.tools.sweep_run import run_sweep

SWEEP = {"base": {"width": 32, "height": 32, "point_count": 20_000}, "grid": {"vpl_count": [4, 8], "samples": [1, 2]}}


def rows_of(out):
    return json.loads((out / "results.json").read_text())


def test_a_stopped_run_writes_every_case_and_resume_renders_only_the_rest(tmp_path, monkeypatch):
    sweep = parse_sweep(SWEEP)
    real = cluster.render_case
    calls = []

    def interrupted(payload, reference=None):  # Ctrl-C while the third case renders
        calls.append(payload["request"]["vpl_count"])
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(payload, reference)

    monkeypatch.setattr(cluster, "render_case", interrupted)
    summary = run_sweep(sweep, tmp_path / "run", npy=True, progress=False)
    assert summary["stopped"] == "interrupted" and not summary["complete"]
    results = rows_of(tmp_path / "run")
    assert [bool(row["error"]) for row in results["rows"]] == [False, False, True, True]
    assert results["rows"][2]["error"] == "not rendered: interrupted" and results["summary"]["cases"] == 4
    assert len((tmp_path / "run" / "results.csv").read_text().splitlines()) == 5  # the head and every case

    calls.clear()
    monkeypatch.setattr(cluster, "render_case", lambda payload, reference=None: (calls.append(1), real(payload))[1])
    summary = run_sweep(sweep, tmp_path / "run", npy=True, progress=False, resume=True)
    assert summary["complete"] and summary["resumed"] == 2 and len(calls) == 2 and summary["failed"] == 0
    resumed = rows_of(tmp_path / "run")["rows"]
    fresh_summary = run_sweep(sweep, tmp_path / "fresh", npy=True, progress=False)
    assert fresh_summary["resumed"] == 0
    for row in resumed:
        np.testing.assert_array_equal(np.load(tmp_path / "run" / row["linear"]),
                                      np.load(tmp_path / "fresh" / row["linear"]), err_msg=row["name"])
    # What the journal's rows were made of must be what the sweep asks now: the same reference (their
    # metrics), the same case (name, grid values, request) and the files asked for.
    assert len(sweep_run._journal_rows(tmp_path / "run", sweep, npy=True)) == 4
    assert sweep_run._journal_rows(tmp_path / "run", parse_sweep(SWEEP, reference={"spp": 4}), npy=True) == {}
    regrid = parse_sweep({**SWEEP, "grid": {**SWEEP["grid"], "exposure": [0.0]}})  # the same requests
    assert [c.request for c in regrid.cases] == [c.request for c in sweep.cases]
    assert sweep_run._journal_rows(tmp_path / "run", regrid, npy=True) == {}
    changed = parse_sweep({**SWEEP, "base": {**SWEEP["base"], "exposure": 1.0}})
    assert sweep_run._journal_rows(tmp_path / "run", changed, npy=True) == {}

    # A resume stopped before its first new case keeps what it kept (the journal is replaced whole).
    (tmp_path / "run" / rows_of(tmp_path / "run")["rows"][3]["image"]).unlink()
    calls.clear()
    def stopped(payload, reference=None):
        raise KeyboardInterrupt

    monkeypatch.setattr(cluster, "render_case", stopped)
    assert run_sweep(sweep, tmp_path / "run", npy=True, progress=False, resume=True)["resumed"] == 3
    assert len(sweep_run._journal_rows(tmp_path / "run", sweep, npy=True)) == 3


def test_a_case_whose_reference_the_cluster_lost_is_sent_again(monkeypatch):
    from renderer.tools.cluster import open_client

    sweep = parse_sweep({"base": {"width": 32, "height": 32, "point_count": 20_000}, "grid": {"vpl_count": [4, 8, 16]}})
    reference = {view: np.full((32, 32, 3), 0.5, np.float32) for view in cluster.COMPONENTS}
    results = {}
    with open_client(1) as client:
        real = client.scatter
        scattered = []

        def scatter(*args, **kwargs):  # the first copy is lost, as with the only workers that held it
            futures = real(*args, **kwargs)
            scattered.append(futures[0])
            if len(scattered) == 1:
                client.cancel(futures)
            return futures

        monkeypatch.setattr(client, "scatter", scatter)
        sweep_run._on_cluster(client, list(sweep.cases), lambda c: payload_of(c), {"reference-000": reference},
                              dict.fromkeys(range(3), "reference-000"),
                              lambda c, result: results.__setitem__(c.index, result))
    assert len(scattered) == 2, "the lost copy is replaced once, for every case that needed it"
    assert sorted(results) == [0, 1, 2] and all("error" not in r for r in results.values()), results
    assert all(r["metrics"] and np.isfinite(r["metrics"]["rel_rmse"]) for r in results.values())


def test_a_cluster_without_workers_stops_the_run_and_says_so(tmp_path, monkeypatch):
    from distributed import Client, LocalCluster

    monkeypatch.setattr(sweep_run, "NO_WORKERS_S", 1.0)
    monkeypatch.setattr(sweep_run, "POLL_S", 0.2)
    sweep = parse_sweep(SWEEP)
    with LocalCluster(n_workers=0, processes=True, dashboard_address="127.0.0.1:0") as empty, Client(empty) as client:
        summary = run_sweep(sweep, tmp_path / "run", client, progress=False)
    assert not summary["complete"] and "no Dask worker for 1 s" in summary["stopped"], summary
    rows = rows_of(tmp_path / "run")["rows"]
    assert len(rows) == 4 and all(row["error"].startswith("not rendered: no Dask worker") for row in rows)
    assert "0 worker processes" in summary["run_on"]
    if mitsuba_installed():  # the references are path traced on the cluster: that wait ends the same way
        with LocalCluster(n_workers=0, processes=True, dashboard_address="127.0.0.1:0") as empty, \
                Client(empty) as client:
            summary = run_sweep(parse_sweep(SWEEP, reference={"spp": 4, "chunks": 2}), tmp_path / "ref", client,
                                progress=False, cache_dir=None)
        assert not summary["complete"] and "no Dask worker for 1 s" in summary["stopped"], summary


@pytest.fixture(autouse=True)
def _no_renderer_left():
    yield
    cluster.release_renderer()


@pytest.mark.skipif(not mitsuba_installed(), reason="Mitsuba 3 is not installed (extra 'reference')")
def test_a_black_case_has_null_metrics_in_strict_json(tmp_path):
    # 0 / 0 against a black reference: the tables say null and nothing, as POST /api/compare does.
    sweep = parse_sweep({"base": {"width": 24, "height": 24, "point_count": 5000, "light": {"intensity": [0, 0, 0]}},
                         "grid": {"method": ["rsm"]}, "reference": {"spp": 2, "chunks": 1}})
    run_sweep(sweep, tmp_path / "run", progress=False, cache_dir=None)

    def refuse(constant):
        raise ValueError(f"not JSON: {constant}")

    row = json.loads((tmp_path / "run" / "results.json").read_text(), parse_constant=refuse)["rows"][0]
    assert not row["error"] and row["metrics"]["rel_rmse"] is None and row["metrics"]["mean_ratio"] is None
    table = (tmp_path / "run" / "results.csv").read_text()
    assert "inf" not in table and "None" not in table
