"""Running a sweep (renderer/tools/sweep.py reads the file): its references once each, its cases here or on
Dask, each case's row written to ``rows.jsonl`` as it comes, and ``results.csv`` / ``results.json`` at the
end, or when the run stops.

What a cluster does to a run, and what the run does about it:

- A worker lost while it renders: Dask runs its case again on another one (its own retries).
- The references' images travel to the workers once (scattered to every worker, not with every case). A
  case whose copy was lost with its workers comes back cancelled: the reference is scattered again from
  this process's copy and the case sent again, RESUBMITS times at most.
- No worker at all for NO_WORKERS_S (the scheduler has lost them, and none came back): the run stops
  and says so. So does Ctrl-C. The tables then hold every case, those not rendered as rows whose
  ``error`` says why, and ``summary.complete`` is false.
- ``--resume`` renders only the cases that ``rows.jsonl`` (a run stopped, or killed) lacks: a case is
  done when the journal is of the same reference and its row of the same case (name, grid values,
  request), with no error and its files on disk (see _journal_rows).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from concurrent.futures import CancelledError
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from renderer.tools.sweep import Case, Sweep

RESUBMITS = 3  # times a case whose reference was lost is sent again
NO_WORKERS_S = 60.0  # a cluster without a worker this long stops the run
POLL_S = 2.0  # how often the run looks at the cluster while it waits
JOURNAL = "rows.jsonl"


class SweepStopped(Exception):
    """The run stopped before its last case (no workers, an interrupt): why, for the rows not rendered."""


class WorkerWatch:
    """A thread that stops a run whose cluster has had no worker for `grace_s`: it closes the client, so
    every wait on the cluster returns, and remembers why."""

    def __init__(self, client: Any) -> None:
        self.client, self.grace_s, self.poll_s = client, NO_WORKERS_S, POLL_S
        self.reason: str | None = None
        self.seen: set[str] = set()  # every worker address the run has had
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="sweep-worker-watch", daemon=True)

    def __enter__(self) -> WorkerWatch:
        if self.client is not None:
            self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._done.set()

    def _watch(self) -> None:
        alone_since: float | None = None
        while not self._done.wait(self.poll_s):
            try:  # a client that lost its scheduler keeps its last list: no scheduler, no workers
                workers = self.client.scheduler_info(n_workers=-1)["workers"] if self.client.status == "running" else {}
            except Exception:
                workers = {}
            self.seen.update(workers)
            now = time.monotonic()
            alone_since = None if workers else (alone_since or now)
            if alone_since is not None and now - alone_since >= self.grace_s:
                self.reason = (f"no Dask worker for {self.grace_s:.0f} s (the scheduler lost them all)"
                               if self.client.status == "running" else
                               f"the Dask scheduler unreachable for {self.grace_s:.0f} s")
                self.client.close()
                return


def _plain(value: Any) -> Any:
    """`value` as it reads back from the journal's JSON."""
    return json.loads(json.dumps(value, default=str))


def _journal_head(sweep: Sweep) -> dict[str, Any]:
    """The journal's first line: what its rows' metrics were measured against."""
    return {"journal": 1, "reference": _plain(sweep.source.get("reference"))}


def _journal_rows(out: Path, sweep: Sweep, npy: bool) -> dict[int, dict[str, Any]]:
    """The rows of cases a run into `out` finished that --resume need not render again: the journal is
    of the same reference, and the row of the same case (index, name, grid values, request) with no
    error and its files on disk."""
    rows: dict[int, dict[str, Any]] = {}
    path = out / JOURNAL
    lines = path.read_text().splitlines() if path.is_file() else []
    try:
        if not lines or json.loads(lines[0]) != _journal_head(sweep):
            return rows
    except json.JSONDecodeError:
        return rows
    for line in lines[1:]:
        try:
            row = json.loads(line)
        except json.JSONDecodeError:  # a line cut short by a kill
            continue
        index = row.get("case")
        if not isinstance(index, int) or not 0 <= index < len(sweep.cases) or row.get("error"):
            continue
        case = sweep.cases[index]
        files = [row.get("image") or "", *([row.get("linear") or ""] if npy else [])]
        if (row.get("name") == case.name and row.get("fields") == _plain(dict(case.values))
                and row.get("request") == _plain(case.request.to_dict())
                and all(name and (out / name).is_file() for name in files)):
            rows[index] = row
    return rows


def _references(sweep: Sweep, client: Any, cache_dir: Path | None, out: Path,
                progress: bool) -> tuple[dict[int, str], dict[str, Any]]:
    """The split reference of every case that has a reference view, once per distinct reference:
    (case index -> reference name, reference name -> its components)."""
    from tqdm import tqdm

    from renderer.display import radiance_display
    from renderer.reference import cache_key, cached_split
    from renderer.tools.cluster import COMPONENTS
    from renderer.tools.sweep import check_scene, reference_request

    if sweep.reference is None:
        return {}, {}
    names: dict[str, str] = {}
    of_case: dict[int, str] = {}
    first: dict[str, Case] = {}
    for case in sweep.cases:
        if case.request.view in COMPONENTS:
            key = cache_key(reference_request(case, sweep.reference))
            if key not in names:
                names[key] = f"reference-{len(names):03d}"
                first[names[key]] = case
            of_case[case.index] = names[key]
    images: dict[str, Any] = {}
    folder = out / "references"
    folder.mkdir(parents=True, exist_ok=True)
    for name, case in tqdm(first.items(), desc="references", unit="ref", file=sys.stderr, disable=not progress):
        request = reference_request(case, sweep.reference)
        images[name] = cached_split(request.with_overrides(scene=check_scene(request)), sweep.reference.chunks,
                                    client, cache_dir)
        _save_png(folder / f"{name}.png", radiance_display(images[name]["final"], request))
    return of_case, images


def _save_png(path: Path, image: Any) -> None:
    from PIL import Image

    Image.fromarray(image).save(path)


def _on_cluster(client: Any, cases: list[Case], payload: Any, references: dict[str, Any], of_case: dict[int, str],
                finish: Any) -> None:
    """Render `cases` on the cluster, finish(case, result) for each as it comes (see the module docstring)."""
    from distributed import wait
    from distributed.utils import TimeoutError as DaskTimeout

    from renderer.tools.cluster import render_case

    scattered: dict[str, Any] = {}

    def reference_of(case: Case, again: bool = False) -> Any:
        name = of_case.get(case.index)
        if name is None:
            return None
        # One future per reference (a dict would scatter each array), scattered again only when lost:
        # the other cases that needed the lost copy take the new one.
        if name not in scattered or (again and scattered[name].status != "finished"):
            try:  # a cluster with no worker: the scheduler waits for one, longer than the watch does
                scattered[name] = client.scatter([references[name]], hash=False, broadcast=True,
                                                 timeout=NO_WORKERS_S + 4 * POLL_S)[0]
            except TimeoutError as exc:
                raise SweepStopped(f"no Dask worker took the reference ({exc})") from None
        return scattered[name]

    def submit(case: Case, again: bool = False) -> Any:
        return client.submit(render_case, payload(case), reference_of(case, again), pure=False)

    pending = {submit(case): case for case in cases}
    sent = dict.fromkeys((case.index for case in cases), 1)
    while pending:
        try:
            done = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED").done
        except DaskTimeout:
            continue
        except CancelledError:  # wait raises for a cancelled future instead of returning it
            done = {future for future in pending if future.status == "cancelled"}
            if not done:
                raise
        for future in done:
            case = pending.pop(future)
            if future.status == "cancelled":  # its reference's copy went with its workers (or the client closed)
                if client.status != "running":
                    raise SweepStopped(f"the Dask scheduler is unreachable (the client is {client.status})")
                if sent[case.index] > RESUBMITS:
                    raise SweepStopped(f"the cluster lost case {case.index}'s reference {sent[case.index]} times")
                sent[case.index] += 1
                pending[submit(case, again=True)] = case
                continue
            error = future.exception()
            finish(case, {"error": f"{type(error).__name__}: {error}", "worker": ""} if error else future.result())
            future.release()


def run_sweep(sweep: Sweep, out: Path, client: Any = None, npy: bool = False, cache_dir: Path | None = None,
              warmup: int = 0, timing: str = "auto", progress: bool = True, resume: bool = False) -> dict[str, Any]:
    """Render every case (on `client`'s workers, else here), write the images and journal rows as they come
    and the tables in case order, also when the run stops. Returns the run's summary (wall time, failures,
    ``complete``, ``stopped``: why not)."""
    import numpy as np
    from tqdm import tqdm

    from renderer.tools.cluster import render_case
    from renderer.tools.sweep import payload_of

    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any] | None] = [None] * len(sweep.cases)
    kept = _journal_rows(out, sweep, npy) if resume else {}
    for index, row in kept.items():
        rows[index] = row
    # The kept rows to a new journal, which replaces the old one whole: a kill now loses none of them.
    fresh = out / f"{JOURNAL}.tmp"
    with fresh.open("w") as handle:
        for row in (_journal_head(sweep), *kept.values()):
            handle.write(json.dumps(row, default=str) + "\n")
    fresh.replace(out / JOURNAL)
    journal = (out / JOURNAL).open("a")
    todo = [case for case in sweep.cases if case.index not in kept]
    start = time.perf_counter()
    stopped, references, references_s = None, {}, 0.0
    with WorkerWatch(client) as watch:
        try:
            of_case, references = _references(sweep, client, cache_dir, out, progress)
            references_s = time.perf_counter() - start
            bar = tqdm(total=len(sweep.cases), initial=len(kept), desc="cases", unit="case", file=sys.stderr,
                       disable=not progress)

            def finish(case: Case, result: dict[str, Any]) -> None:
                if "error" not in result:
                    _save_png(out / f"{case.name}.png", result["display"])
                    if npy:
                        np.save(out / f"{case.name}.npy", result["linear"].astype(np.float32))
                rows[case.index] = row = _row(case, result, of_case.get(case.index), npy)
                journal.write(json.dumps(row, default=str) + "\n")
                journal.flush()
                bar.update()

            def payload(case: Case) -> dict[str, Any]:
                return payload_of(case, warmup, timing, cache_dir)

            if client is None:
                for case in todo:
                    finish(case, render_case(payload(case), references.get(of_case.get(case.index, ""))))
            else:
                _on_cluster(client, todo, payload, references, of_case, finish)
            bar.close()
        except KeyboardInterrupt:
            stopped = "interrupted"
        except SweepStopped as exc:
            stopped = watch.reason or str(exc)
        except Exception:  # the watch closed the client: whatever its waits ended in
            if watch.reason is None:
                raise
            stopped = watch.reason
        finally:
            journal.close()
    if stopped is None and watch.reason is not None:
        stopped = watch.reason
    for case in sweep.cases:
        if rows[case.index] is None:
            rows[case.index] = _row(case, {"error": f"not rendered: {stopped}"}, None, npy)
    done = [row for row in rows if row is not None]
    workers = {row["run"]["worker"] for row in done if row["run"]["worker"] and row["case"] not in kept}
    summary = {"cases": len(done), "failed": sum(1 for r in done if r["error"]), "resumed": len(kept),
               "complete": stopped is None, "stopped": stopped,
               "wall_s": round(time.perf_counter() - start, 3), "references": len(references),
               "references_s": round(references_s, 3), "run_on": _run_on(client, workers, watch.seen)}
    write_results(out, sweep, done, summary)
    return summary


def _run_on(client: Any, workers: set[str], seen: set[str]) -> str:
    """`2 workers of tcp://127.0.0.1:8786 rendered (3 seen, 1 left at the end)`, or `serial (this process)`."""
    if client is None:
        return "serial (this process)"
    try:
        left = len(client.scheduler_info(n_workers=-1)["workers"])
        address = client.scheduler.address
    except Exception:
        left, address = 0, "a closed client"
    seen_text = f"{len(seen)} seen, " if len(seen) > len(workers) else ""
    return (f"{len(workers)} worker process{'es' * (len(workers) != 1)} of {address} rendered "
            f"({seen_text}{left} worker{'s' * (left != 1)} left at the end)")


def _row(case: Case, result: dict[str, Any], reference: str | None, npy: bool) -> dict[str, Any]:
    from renderer.tools.sweep import TIMING_COLUMNS

    ok = "error" not in result
    return {"case": case.index, "name": case.name, "fields": dict(case.values), "request": case.request.to_dict(),
            "image": f"{case.name}.png" if ok else "", "linear": f"{case.name}.npy" if ok and npy else "",
            "reference": reference or "", "metrics": result.get("metrics") if ok else None,
            "error": result.get("error", ""),
            "run": {"worker": result.get("worker", ""), "device": result.get("device", ""),
                    **{c: round(result[c], 3) if c in result else None for c in TIMING_COLUMNS},
                    "passes": {k: round(v, 3) for k, v in result.get("passes", {}).items()}}}


def write_results(out: Path, sweep: Sweep, rows: list[dict[str, Any]], summary: dict[str, Any]) -> None:
    """``results.json`` (the sweep, the rows, the run) and ``results.csv`` (one flat row per case: the
    grid values, the files, the metrics, then the timings: frame_ms, total_ms, one ``ms.PASS`` per pass)."""
    import csv

    from renderer.tools.sweep import TIMING_COLUMNS

    (out / "results.json").write_text(json.dumps({"sweep": sweep.source, "summary": summary, "rows": rows},
                                                 indent=1, default=str) + "\n")
    metrics = list(dict.fromkeys(k for r in rows for k in (r["metrics"] or {})))
    passes = list(dict.fromkeys(k for r in rows for k in r["run"]["passes"]))
    head = ["case", "name", *sweep.grid_keys, "image", "linear", "reference", *metrics, "error",
            *TIMING_COLUMNS, *(f"ms.{p}" for p in passes)]
    with (out / "results.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(head)
        for r in rows:
            grid = [v if isinstance(v, str | int | float) else json.dumps(v) for v in r["fields"].values()]
            found = r["metrics"] or {}
            writer.writerow([r["case"], r["name"], *grid, r["image"], r["linear"], r["reference"],
                             *(repr(found[m]) if found.get(m) is not None else "" for m in metrics), r["error"],
                             *(r["run"][c] for c in TIMING_COLUMNS), *(r["run"]["passes"].get(p, "") for p in passes)])
