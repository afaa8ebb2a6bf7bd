"""``python -m server``: serve the demo (settings from ISM_* environment variables, flags override)."""

from __future__ import annotations

import argparse
import logging

import uvicorn

from server.app import create_app
from server.settings import Settings


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m server", description="ISM global illumination demo server")
    parser.add_argument("--host", help="bind address (default 127.0.0.1, ISM_HOST)")
    parser.add_argument("--port", type=int, help="port (default 8000, ISM_PORT)")
    args = parser.parse_args()
    overrides = {k: v for k, v in (("host", args.host), ("port", args.port)) if v is not None}
    settings = Settings(**overrides)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    app = create_app(settings)
    shown_host = "localhost" if settings.host in ("127.0.0.1", "0.0.0.0") else settings.host
    print(f"ISM demo: open http://{shown_host}:{settings.port}/ (Cornell box by default; Ctrl-C stops)", flush=True)
    uvicorn.run(app, host=settings.host, port=settings.port, log_level="info", ws_max_size=64 * 1024)


if __name__ == "__main__":
    main()
