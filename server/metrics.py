"""``GET /metrics`` for operators, in the Prometheus text format (prometheus-client).

Counted as they happen (any thread): frames and renders by kind (``stream``, ``preview``, ``rest``;
a render process's other jobs by their command; ``reference`` for a path-traced reference, or
``reference_cached`` when the disk cache had it), render times per method, and refusals by the field
that was refused (``queue`` for a full queue, ``stream`` for a stream turned away). Read at each
scrape from the state: streams, each render process's queue, restarts and liveness, and the
reference process's. Each app has a registry of its own, so several apps in one process (the tests)
never share counters.
"""

from __future__ import annotations

import functools
import threading
from typing import TYPE_CHECKING, Any

from prometheus_client import CONTENT_TYPE_LATEST as CONTENT_TYPE  # noqa: N811
from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest

if TYPE_CHECKING:
    from server.state import AppState

__all__ = ["CONTENT_TYPE", "Metrics"]
# Render times from a small preview on a GPU (ms) to a big scene on llvmpipe (a minute).
BUCKETS_S = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0)
MAX_FIELD = 64  # a refused field's label is cut to this (labels stay few and short) ...
MAX_FIELDS = 64  # ... and past this many distinct fields the rest count as "other": a client's keys never
# grow the exposition without bound
# What a refusal may name besides the request's fields and the stream's controls; any other name (a
# client's unknown key, a JSON decode's character offset) counts as "unknown", so junk keys neither make
# series nor push the real names into "other".
# ("format" and "quality": the REST body's encoding; "query": a bad ?image= or ?error= of /api/compare.)
REFUSAL_NAMES = frozenset({"request", "camera", "light", "lights", "objects", "queue", "stream", "message", "body",
                           "format", "quality", "query"})


class Metrics:
    """The server's counters and the gauges read at scrape time."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self._fields: set[str] = set()
        self._lock = threading.Lock()
        r = self.registry
        self.renders = Counter("ism_renders", "Frames and renders done, by kind (stream, preview, rest, ...) and "
                               "method", ["kind", "method"], registry=r)
        self.render_seconds = Histogram("ism_render_seconds", "Time a render took in its render process, by "
                                        "method", ["method"], buckets=BUCKETS_S, registry=r)
        self.failures = Counter("ism_render_failures", "Renders that failed (a bad request, a deadline, a "
                                "render process that died), by kind", ["kind"], registry=r)
        self.refusals = Counter("ism_refusals", "Requests and controls refused, by the field refused", ["field"],
                                registry=r)
        self.streams = Gauge("ism_streams", "Open WebSocket streams", registry=r)
        self.draining = Gauge("ism_draining", "1 while the server drains after SIGTERM", registry=r)
        self.queue = Gauge("ism_queue_depth", "Jobs waiting, by render process (reference: the path tracer's)",
                           ["process"], registry=r)
        self.process_streams = Gauge("ism_process_streams", "Streams served, by render process", ["process"],
                                     registry=r)
        self.restarts = Gauge("ism_render_process_restarts", "Times a render process was started again, by "
                              "process", ["process"], registry=r)
        self.up = Gauge("ism_render_process_up", "1 while a render process runs, by process", ["process"],
                        registry=r)

    # -- events (any thread) ------------------------------------------------------------------------
    def rendered(self, kind: str, method: str, seconds: float) -> None:
        self.renders.labels(kind, method).inc()
        self.render_seconds.labels(method).observe(max(seconds, 0.0))

    def failed(self, kind: str) -> None:
        self.failures.labels(kind).inc()

    def refused(self, field: str | None) -> None:
        """One refusal of `field` (its top-level name: ``objects.tallblock.scale`` counts as ``objects``)."""
        name = (field or "request").split(".")[0][:MAX_FIELD] or "request"
        if name not in known_names():
            name = "unknown"
        with self._lock:
            if name not in self._fields and len(self._fields) >= MAX_FIELDS:
                name = "other"
            self._fields.add(name)
        self.refusals.labels(name).inc()

    # -- a scrape -----------------------------------------------------------------------------------
    def scrape(self, state: AppState) -> bytes:
        """The text exposition, the gauges read from `state` first."""
        self.streams.set(state.stream_count)
        self.draining.set(1 if state.is_draining else 0)
        if state.pool is not None:
            for row in state.pool.status():
                self._process(str(row["index"]), row["waiting"], row["restarts"], row["status"] == "ok")
                self.process_streams.labels(str(row["index"])).set(row["streams"])
        reference: dict[str, Any] | None = state.references.status() if state.references is not None else None
        if reference is not None:
            self._process("reference", reference["waiting"], reference["process"]["restarts"],
                          reference["status"] == "ok")
        return generate_latest(self.registry)

    def _process(self, name: str, waiting: int, restarts: int, up: bool) -> None:
        self.queue.labels(name).set(waiting)
        self.restarts.labels(name).set(restarts)
        self.up.labels(name).set(1 if up else 0)


@functools.cache
def known_names() -> frozenset[str]:
    """The names a refusal may count under (REFUSAL_NAMES, the request fields, the stream controls)."""
    from renderer.request import FIELDS
    from server.stream.controls import CONTROLS  # imported late: the stream imports the app's modules

    return REFUSAL_NAMES | frozenset(FIELDS) | frozenset(CONTROLS)
