"""The supervisor: the one owner of the server's child processes (render processes, the reference
process).

Every child starts in a process group of its own (``child_entry``) and watches its parent: a child
whose parent is gone exits, and anything it started itself (Mitsuba's variant probe) is in its group.
Stopping a child signals its whole group, then waits for it; :meth:`Supervisor.stop` does that for
every child left (SIGTERM, a grace, SIGKILL, reaped), so none outlives the server. Who restarts a dead
child is its worker's scheduling thread, the one thread that uses it (server/worker.py), at once and
then with :class:`Backoff` while it keeps dying.
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from typing import Any

log = logging.getLogger(__name__)

PARENT_POLL_S = 0.5


def child_entry(target: Callable[..., None], parent: int, *args: Any) -> None:
    """Run `target(*args)` in a process group of its own, exiting if the parent `parent` goes away."""
    with contextlib.suppress(OSError):
        os.setpgid(0, 0)

    def watch_parent() -> None:
        while os.getppid() == parent:
            time.sleep(PARENT_POLL_S)
        os._exit(1)  # the server is gone (killed): nobody reads what this process would make

    threading.Thread(target=watch_parent, name="parent-watch", daemon=True).start()
    target(*args)


class Supervisor:
    """Starts, stops and reaps the server's children (any thread)."""

    def __init__(self) -> None:
        self._mp = multiprocessing.get_context("spawn")  # a fresh interpreter: no inherited GL or locks
        self._children: set[Any] = set()
        self._lock = threading.Lock()

    def spawn(self, target: Callable[..., None], args: tuple[Any, ...], name: str) -> Any:
        """Start `target(*args)` in a child of its own process group; returns the process."""
        process = self._mp.Process(target=child_entry, args=(target, os.getpid(), *args), name=name, daemon=True)
        process.start()
        pid = process.pid
        assert pid is not None, "a started process has a pid"
        with contextlib.suppress(OSError):  # the child does it too; whichever is first
            os.setpgid(pid, pid)
        with self._lock:
            self._children.add(process)
        return process

    def kill(self, process: Any, timeout: float = 5.0) -> None:
        """SIGKILL `process` and its group, reap it."""
        self._signal(process, signal.SIGKILL)
        process.join(timeout)
        with self._lock:
            self._children.discard(process)

    def stop(self, grace_s: float = 2.0) -> None:
        """Every child left: SIGTERM to its group, `grace_s` to exit, then SIGKILL; all reaped."""
        with self._lock:
            children = list(self._children)
        for process in children:
            self._signal(process, signal.SIGTERM)
        deadline = time.monotonic() + grace_s
        for process in children:
            process.join(max(deadline - time.monotonic(), 0.0))
        for process in children:
            if process.is_alive():
                log.warning("child %s (pid %s) did not stop on SIGTERM: killed", process.name, process.pid)
            self.kill(process)

    @staticmethod
    def _signal(process: Any, signum: int) -> None:
        """`signum` to the child's process group (its own children too), or to the child alone."""
        if process.pid is None:
            return
        try:
            os.killpg(process.pid, signum)
        except OSError:  # not (yet) a group leader, or gone
            with contextlib.suppress(OSError):
                os.kill(process.pid, signum)


class Backoff:
    """How long to wait before restarting a child that died: at once, then doubling from `first_s` to
    `most_s` while it keeps dying within `stable_s` of its start."""

    def __init__(self, first_s: float = 0.5, most_s: float = 30.0, stable_s: float = 30.0) -> None:
        self.first_s, self.most_s, self.stable_s = first_s, most_s, stable_s
        self.delay_s = 0.0

    def after_death(self, lived_s: float) -> float:
        """The wait before the next start of a child that lived `lived_s`."""
        if lived_s >= self.stable_s:
            self.delay_s = 0.0
        delay = self.delay_s
        self.delay_s = min(max(self.delay_s * 2, self.first_s), self.most_s)
        return delay
