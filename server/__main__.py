"""``python -m server``: serve the demo (settings from ISM_* environment variables, flags override)."""

from __future__ import annotations

import argparse
import contextlib
import logging
import re
import signal
import socket
import threading
import time
from collections.abc import Iterator
from types import FrameType

import uvicorn
from pydantic import ValidationError
from pydantic_settings import SettingsError

from server.app import SettingsProblem, create_app
from server.settings import Settings
from server.state import AppState
from server.ws_protocol import stream_protocol

SHUTDOWN_GRACE_S = 3  # in-flight requests get this long once the server stops; renders are stopped at once
DRAIN_POLL_S = 0.1


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m server", description="ISM global illumination demo server")
    parser.add_argument("--host", help="bind address (default 127.0.0.1, ISM_HOST)")
    parser.add_argument("--port", type=int, help="port (default 8000, ISM_PORT)")
    args = parser.parse_args()
    overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    try:
        settings = Settings(**overrides)
    except (ValidationError, SettingsError) as exc:  # a bad ISM_* variable: say which, in one line each
        parser.exit(2, f"python -m server: {settings_error(exc)}\n")
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    try:
        app = create_app(settings)
    except SettingsProblem as exc:
        parser.exit(2, f"python -m server: {exc}\n")
    # Keepalive pings every half read timeout, unanswered for as long: a stream that does not read is
    # closed within ISM_STREAM_READ_TIMEOUT_S (server/ws_protocol.py).
    ping_s = settings.stream_read_timeout_s / 2
    config = uvicorn.Config(app, host=settings.host, port=settings.port, log_level="info",
                            ws=stream_protocol() or "auto", ws_max_size=settings.max_body_bytes,
                            ws_ping_interval=ping_s, ws_ping_timeout=ping_s, timeout_graceful_shutdown=SHUTDOWN_GRACE_S)
    # A render process that cannot start is logged in a line (server/app.py); the lifespan's traceback of
    # it, which uvicorn logs too, says nothing more.
    logging.getLogger("uvicorn.error").addFilter(lambda record: "StartupFailed" not in record.getMessage())
    logging.getLogger("uvicorn.access").addFilter(not_a_probe)
    state: AppState = app.state.ism
    try:
        StoppingServer(config, state).run()
    finally:
        if state.supervisor is not None:
            state.supervisor.stop()  # no child outlives the server, whatever happened to the lifespan


PROBES = ("/api/ready", "/api/health")


def not_a_probe(record: logging.LogRecord) -> bool:
    """False for a probe answered 200 (HAProxy asks /api/ready twice a second, Kubernetes both): the
    access log keeps the requests of people and scripts, and every failed probe."""
    args = record.args if isinstance(record.args, tuple) else ()
    return not (len(args) >= 5 and args[2] in PROBES and args[4] == 200)


def settings_error(exc: Exception) -> str:
    """A settings error in words: the ISM_ variable and what it must be (pydantic's own report is a
    page of traceback)."""
    if isinstance(exc, ValidationError):
        def name(loc: tuple) -> str:  # ISM_RENDER_DEVICES[0]: the list's item, not a variable of its own
            return f"ISM_{str(loc[0]).upper()}" + "".join(f"[{part}]" for part in loc[1:])

        def words(error: dict) -> str:
            listed = error["type"] == "list_type"
            hint = " (a list is written as JSON, e.g. '[\"localhost\"]' or '[0, 1]')" if listed else ""
            return str(error["msg"]).removeprefix("Value error, ") + hint
        return "; ".join(f"{name(e['loc'])}: {words(e)}" for e in exc.errors())
    field = re.search(r'field "([^"]+)"', str(exc))
    name = f"ISM_{field.group(1).upper()}" if field else "an ISM_ variable"
    return f"{name}: not valid JSON (a list or object setting is written as JSON, e.g. '[\"/data/scenes\"]')"


class StoppingServer(uvicorn.Server):
    """SIGTERM drains first (a balancer's or Kubernetes' stop): /api/ready answers 503, new streams are
    refused, each open stream is closed with 1012 after the frame it has in flight (its page reconnects,
    to another replica), REST renders are still served, and those in flight finish; once no stream and
    no REST render is left, or after ISM_DRAIN_S, the server stops (exit 0). Ctrl-C, a second signal, or
    a SIGTERM with nothing in flight stop at once: the renders first (waiting and running REST renders
    answer 503 with Retry-After, so the graceful shutdown does not wait for a long render), streams
    close with 1012."""

    def __init__(self, config: uvicorn.Config, state: AppState) -> None:
        super().__init__(config)
        self.ism_state = state
        self.drain_started = False

    async def startup(self, sockets: list[socket.socket] | None = None) -> None:
        """Say where the demo is once it listens (a URL printed before it was refused for a second or two)."""
        await super().startup(sockets)
        if self.started:
            settings = self.ism_state.settings
            shown_host = "localhost" if settings.host in ("127.0.0.1", "0.0.0.0") else settings.host
            print(f"ISM demo: open http://{shown_host}:{settings.port}/ (Cornell box by default; Ctrl-C stops)",
                  flush=True)

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        state = self.ism_state
        if sig == signal.SIGTERM and not self.drain_started and state.settings.drain_s > 0 and self._in_flight():
            self.drain_started = True
            logging.getLogger(__name__).info("SIGTERM: draining %d stream(s) and %d REST render(s), at most %g s",
                                             state.stream_count, state.rest_renders, state.settings.drain_s)
            state.drain()
            threading.Thread(target=self._stop_when_drained, args=(sig, frame), name="drain", daemon=True).start()
            return
        self._stop(sig, frame)

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        """uvicorn's, without raising the signal again once the server has stopped: a drained or stopped
        server exits 0 after main()'s cleanup, instead of dying by SIGTERM before it."""
        with super().capture_signals():
            yield
            self._captured_signals.clear()

    def _in_flight(self) -> int:
        return self.ism_state.stream_count + self.ism_state.rest_renders

    def _stop_when_drained(self, sig: int, frame: FrameType | None) -> None:
        deadline = time.monotonic() + self.ism_state.settings.drain_s
        while self._in_flight() and time.monotonic() < deadline and not self.should_exit:
            time.sleep(DRAIN_POLL_S)
        self._stop(sig, frame)

    def _stop(self, sig: int, frame: FrameType | None) -> None:
        self.ism_state.drain()
        if self.ism_state.pool is not None:
            self.ism_state.pool.abort()
        if self.ism_state.references is not None:
            self.ism_state.references.abort()
        super().handle_exit(sig, frame)


if __name__ == "__main__":
    main()
