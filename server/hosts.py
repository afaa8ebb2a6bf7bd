"""Which ``Host`` names the server answers to (DNS rebinding: a page of another site must not reach it
through a name that resolves here), and the answer to one it does not: 400 in words naming the names
and ISM_ALLOWED_HOSTS, where Starlette says only "Invalid host header" (an operator who bound the demo
to 0.0.0.0 for a class saw that, and nothing pointed at the setting)."""

from __future__ import annotations

import json
import logging
import socket
from collections.abc import Awaitable, Callable
from typing import Any

from starlette.middleware.trustedhost import TrustedHostMiddleware

log = logging.getLogger(__name__)
LOOPBACK_HOSTS = ("localhost", "127.0.0.1")
ALL_INTERFACES = ("0.0.0.0", "::")


def default_hosts(bind: str) -> list[str]:
    """The bind address and loopback; bound to every interface, also this machine's own names and its
    outward address, the names other machines on the network reach it by."""
    hosts = [bind, *LOOPBACK_HOSTS]
    if bind in ALL_INTERFACES:
        hosts += [socket.gethostname(), socket.getfqdn()]
        try:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
                probe.connect(("192.0.2.1", 9))  # no packet is sent: it only picks the outward interface
                hosts.append(probe.getsockname()[0])
        except OSError:
            pass  # no route: only the names
    return list(dict.fromkeys(host.lower() for host in hosts if host))


class HostCheck(TrustedHostMiddleware):
    """Starlette's check, with a refusal that says what to do (HTTP; a stream's handshake as before)."""

    warned: set[str]

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.warned = set()

    async def __call__(self, scope: dict[str, Any], receive: Callable[[], Awaitable[dict[str, Any]]],
                       send: Callable[[dict[str, Any]], Awaitable[None]]) -> None:
        if scope["type"] != "http" or self.allow_any:
            await super().__call__(scope, receive, send)
            return
        host = dict(scope.get("headers") or []).get(b"host", b"").decode("latin-1").lower()
        name = host.rsplit(":", 1)[0] if host.count(":") == 1 else host.split("]")[0].lstrip("[")
        if any(name == p or (p.startswith("*.") and name.endswith(p[1:])) for p in self.allowed_hosts):
            await self.app(scope, receive, send)
            return
        if name not in self.warned and len(self.warned) < 64:  # once a name: a balancer's checks repeat it
            self.warned.add(name)
            log.warning("refused a request for host %r: not in ISM_ALLOWED_HOSTS %s", name[:80], self.allowed_hosts)
        detail = (f"this server answers to the host names {', '.join(self.allowed_hosts)}, not {name[:80]!r}: "
                  "its operator lists the names it is reached by in ISM_ALLOWED_HOSTS (JSON, e.g. "
                  "'[\"gi.example.org\"]')")
        body = json.dumps({"detail": detail}).encode()
        await send({"type": "http.response.start", "status": 400,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]})
        await send({"type": "http.response.body", "body": body})
