"""Scene loads as the web process sees them: each scene's defaults once loaded (camera, light,
exposure, objects), the loads in flight (one per scene, however many ask), and the scenes that failed.

A scene loads in the render process under its bounds (renderer/scenes/loaders.py: file size, declared
counts, textures; server/render_child.py: the load deadline). A file's failure is remembered with its
answer (422 naming the scene) until the file changes, so a bad file holds the renderer once, not on
every request. A render process that dies while loading a file is answered 503 with the reason, and
remembered the second time in a row (once may be anything: a kill, another job's fault); a built-in
scene is code, not a file, and is never remembered as failed. ``GET /api/scenes``
never waits on a load: it shows what is known and starts loading the rest in the background, one
scene at a time.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from renderer.errors import RequestError
from server.render_process import RenderProcessError, RenderStopped, RenderTimeout

if TYPE_CHECKING:
    from server.worker import RenderWorker

log = logging.getLogger(__name__)
LOAD_GRACE_S = 3.0  # past the render process's own load deadline, the worker stops the job


class SceneUnavailable(RequestError):
    """The scene could not be loaded for a reason that is not the request's (503)."""

    status = 503


@dataclass(frozen=True)
class Failure:
    signature: tuple[int, int] | None  # the file's size and mtime when it failed
    error: RequestError


def file_signature(source: str) -> tuple[int, int] | None:
    """What tells a changed scene file: its size and modification time (None: built in, or missing)."""
    try:
        stat = Path(source).stat()
    except OSError:
        return None
    return (stat.st_size, stat.st_mtime_ns)


class SceneLoads:
    """Defaults, loads in flight and failures by scene source (the catalogue's absolute paths)."""

    def __init__(self, load_deadline_s: float) -> None:
        self.load_deadline_s = load_deadline_s
        self.defaults: dict[str, dict[str, Any]] = {}
        self.failures: dict[str, Failure] = {}
        self.crashes: dict[str, int] = {}  # render processes that died loading the scene, in a row
        self.loading: dict[str, asyncio.Future] = {}
        self._scan: asyncio.Task | None = None
        self._to_scan: list[str] = []

    async def get(self, worker: RenderWorker, source: str) -> dict[str, Any]:
        """The scene's defaults: known, or loaded now (shared with whoever else is loading it); raises the
        remembered error of a scene that failed and has not changed since."""
        if source in self.defaults:
            return self.defaults[source]
        failure = self.failures.get(source)
        if failure is not None and failure.signature == file_signature(source):
            raise failure.error
        task = self.loading.get(source)
        if task is None:
            task = self.loading[source] = asyncio.ensure_future(self._load(worker, source))
            task.add_done_callback(lambda done: self._loaded(source, done))
        return await asyncio.shield(task)  # a caller that leaves does not stop the load: it is kept

    async def _load(self, worker: RenderWorker, source: str) -> dict[str, Any]:
        signature = file_signature(source)
        name = Path(source).name
        key = "defaults:" + hashlib.sha1(source.encode()).hexdigest()[:12]
        future = worker.call(key, "scene_defaults", source, deadline_s=self.load_deadline_s + LOAD_GRACE_S)
        try:
            defaults: dict[str, Any] = await asyncio.wrap_future(future)
        except RequestError as exc:
            self._remember(source, signature, exc)
            raise
        except RenderTimeout:
            raise self._remember(source, signature, RequestError(
                "scene", f"{name} takes longer than this server's {self.load_deadline_s:g} s to load "
                         "(ISM_SCENE_LOAD_DEADLINE_S)")) from None
        except RenderStopped:
            raise  # the server is stopping, or the load was cancelled: nothing learnt about the file
        except RenderProcessError:
            self.crashes[source] = self.crashes.get(source, 0) + 1
            error = SceneUnavailable("scene", f"the render process died while loading {name} (it may need more "
                                              "memory than this server has)")
            raise (self._remember(source, signature, error) if self.crashes[source] >= 2 else error) from None
        self.defaults[source] = defaults
        self.failures.pop(source, None)
        self.crashes.pop(source, None)
        return defaults

    def _loaded(self, source: str, task: asyncio.Future) -> None:
        self.loading.pop(source, None)
        if not task.cancelled():
            task.exception()  # seen here: every caller may have left meanwhile

    def _remember(self, source: str, signature: tuple[int, int] | None, error: RequestError) -> RequestError:
        log.info("scene %s failed to load: %s", Path(source).name, error.reason)
        if signature is not None:  # a file (a built-in scene has none)
            self.failures[source] = Failure(signature, error)
        return error

    def describe(self, source: str) -> dict[str, Any]:
        """What ``GET /api/scenes`` says of a scene: ``status`` (ready, loading, failed or unloaded), its
        ``objects`` once loaded, the ``error`` of a failed one."""
        if source in self.defaults:
            return {"status": "ready", "objects": self.defaults[source].get("objects", [])}
        failure = self.failures.get(source)
        if failure is not None and failure.signature == file_signature(source):
            return {"status": "failed", "objects": [], "error": failure.error.reason}
        return {"status": "loading" if source in self.loading else "unloaded", "objects": []}

    def load_in_background(self, worker: RenderWorker, sources: list[str]) -> None:
        """Load the scenes of `sources` not known yet, one after the other, without anyone waiting."""
        self._to_scan.extend(s for s in sources if s not in self._to_scan and self.describe(s)["status"] == "unloaded")
        if self._to_scan and (self._scan is None or self._scan.done()):
            self._scan = asyncio.ensure_future(self._load_queued(worker))

    async def _load_queued(self, worker: RenderWorker) -> None:
        while self._to_scan:
            source = self._to_scan.pop(0)
            with contextlib.suppress(Exception):  # remembered as failed, or the server is stopping
                await self.get(worker, source)
