"""The render processes of one server: one :class:`~server.worker.RenderWorker` (and its render
process) per entry of ``ISM_RENDER_DEVICES``, each on its EGL device.

A stream is assigned once, when it opens, to the worker with the fewest streams (then the fewest
waiting jobs) and stays there: its accumulation, its persisting VPLs and its scene live in that
process. A REST render goes to whichever worker is free now (no running job, fewest waiting). The
same index may appear twice (two processes sharing one GPU, or llvmpipe's one device here).
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

from server.worker import RenderWorker


class RenderPool:
    """The workers, and which streams each serves (any thread)."""

    def __init__(self, workers: list[RenderWorker], devices: list[int | None]) -> None:
        assert workers and len(workers) == len(devices), "one device entry per worker"
        self.workers = workers
        self.devices = devices
        self._streams = [0] * len(workers)
        self._rest = [0] * len(workers)  # REST requests given each worker and not yet answered
        self._lock = threading.Lock()

    def __iter__(self) -> Iterator[RenderWorker]:
        return iter(self.workers)

    @property
    def primary(self) -> RenderWorker:
        """The first worker: scene defaults and the device the hello names when nothing else decides."""
        return self.workers[0]

    # -- assignment ---------------------------------------------------------------------------------
    def assign_stream(self) -> RenderWorker:
        """The worker a new stream stays on: the fewest streams, then the fewest waiting jobs, among the
        live ones (all, if none is live: its worker restarts its process)."""
        with self._lock:
            live = [i for i, w in enumerate(self.workers) if w.alive and w.process.alive] or range(len(self.workers))
            index = min(live, key=lambda i: (self._streams[i], self.workers[i].waiting(), i))
            self._streams[index] += 1
            return self.workers[index]

    def release_stream(self, worker: RenderWorker) -> None:
        self._release(self._streams, worker)

    def for_rest(self) -> RenderWorker:
        """The worker a REST render goes to: an idle one if any, else the one with the fewest waiting.
        It counts as the worker's until release_rest: requests that arrive together are all given a
        worker before any has queued its job (the handler awaits the body and the scene first), and
        they all found the first worker idle (four concurrent renders on one process, none on the other)."""
        def load(i: int) -> tuple[bool, bool, int, int]:
            worker = self.workers[i]
            return (not (worker.alive and worker.process.alive), worker.busy or self._rest[i] > 0,
                    worker.waiting() + self._rest[i], self._streams[i])
        with self._lock:
            index = min(range(len(self.workers)), key=load)
            self._rest[index] += 1
            return self.workers[index]

    def release_rest(self, worker: RenderWorker) -> None:
        """A REST request given `worker` by for_rest was answered."""
        self._release(self._rest, worker)

    def _release(self, counts: list[int], worker: RenderWorker) -> None:
        """One fewer of `counts` (streams or REST requests) on `worker`."""
        with self._lock:
            index = self.workers.index(worker)
            counts[index] = max(counts[index] - 1, 0)

    # -- lifecycle ----------------------------------------------------------------------------------
    def start(self) -> None:
        """Start every render process, in parallel (each takes seconds); the first failure is raised."""
        errors: list[BaseException] = []

        def start(worker: RenderWorker) -> None:
            try:
                worker.start()
            except BaseException as exc:  # noqa: B036 - re-raised below, in the caller's thread
                errors.append(exc)

        threads = [threading.Thread(target=start, args=(w,), name="render-start") for w in self.workers]
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
        if errors:
            raise errors[0]

    def abort(self, reason: str = "the server is stopping") -> None:
        for worker in self.workers:
            worker.abort(reason)

    def stop(self) -> None:
        for worker in self.workers:
            worker.stop()

    # -- reporting ----------------------------------------------------------------------------------
    @property
    def streams(self) -> list[int]:
        with self._lock:
            return list(self._streams)

    def status(self) -> list[dict[str, Any]]:
        """Each render process as /api/health lists it (``render_processes``)."""
        rows = []
        for index, (worker, streams) in enumerate(zip(self.workers, self.streams, strict=True)):
            status = worker.status()
            rows.append({"index": index, "device_index": self.devices[index], "device": status["device"],
                         "status": status["status"], "pid": status["render_process"]["pid"],
                         "streams": streams, "waiting": status["waiting"], "running": status["running"],
                         "restarts": status["render_process"]["restarts"],
                         "frames_rendered": status["frames_rendered"]})
        return rows

    @property
    def alive(self) -> bool:
        return any(w.alive and w.process.alive for w in self.workers)
