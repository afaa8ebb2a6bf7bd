"""The server's edges against `python -m server`: trusted hosts and origins (scheme, host and port),
bodies over the limit (chunked or not), oversize stream messages answered before any close, stream
slots that free themselves (a client that stops reading, clients per address), strict request types."""

from __future__ import annotations

import base64
import contextlib
import json
import os
import socket
import struct
import time

import httpx
import pytest
from conftest import LiveServer
from live_helpers import wait_for
from websockets.sync.client import connect

from server.settings import Settings

SMALL = {"width": 32, "height": 32, "vpl_count": 16, "point_count": 5000}
READ_TIMEOUT_S = 2.0
PER_ADDRESS = 3


@pytest.fixture(scope="module")
def server():
    live = LiveServer(stream_width="48", stream_height="48", stream_vpl_count="16", max_samples="4",
                      stream_read_timeout_s=str(READ_TIMEOUT_S), max_clients="4",
                      max_clients_per_address=str(PER_ADDRESS),
                      allowed_origins=json.dumps(["http://page.example:8080"]))
    yield live
    live.stop()


# -- a raw WebSocket client: headers exactly as given, reading when the test says -------------------------
class Raw:
    """A raw connection: its socket and what came after the handshake's headers."""

    def __init__(self, sock: socket.socket, pending: bytes) -> None:
        self.sock, self.pending = sock, pending

    def sendall(self, data: bytes) -> None:
        self.sock.sendall(data)

    def close(self) -> None:
        self.sock.close()


def handshake(server, host: str | None = None, origin: str | None = None) -> tuple[Raw, bytes]:
    """Open the stream with this Host and Origin; the connection and the HTTP status line."""
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=30)
    headers = [f"Host: {host or f'127.0.0.1:{server.port}'}", "Upgrade: websocket", "Connection: Upgrade",
               f"Sec-WebSocket-Key: {base64.b64encode(os.urandom(16)).decode()}", "Sec-WebSocket-Version: 13"]
    if origin is not None:
        headers.append(f"Origin: {origin}")
    sock.sendall(("GET /api/stream HTTP/1.1\r\n" + "\r\n".join(headers) + "\r\n\r\n").encode())
    response = b""
    while b"\r\n\r\n" not in response:
        chunk = sock.recv(4096)
        if not chunk:
            break
        response += chunk
    head, _, rest = response.partition(b"\r\n\r\n")
    return Raw(sock, rest), head.split(b"\r\n")[0]


def status(server, host=None, origin=None) -> int:
    sock, line = handshake(server, host, origin)
    sock.close()
    return int(line.split()[1])


def send_frame(sock: Raw, payload: bytes, declared: int | None = None) -> None:
    """A masked text frame; `declared` claims another payload length (only `payload` is sent)."""
    length = len(payload) if declared is None else declared
    if length < 126:
        size = bytes([0x80 | length])
    else:
        size = bytes([0x80 | 126]) + struct.pack("!H", length) if length < 65536 else \
            bytes([0x80 | 127]) + struct.pack("!Q", length)
    header = bytes([0x81]) + size
    mask = os.urandom(4)
    sock.sendall(header + mask + bytes(b ^ mask[i % 4] for i, b in enumerate(payload)))


def read_frames(raw: Raw, timeout: float = 30.0) -> list[tuple[int, bytes]]:
    """Every server frame (opcode, payload) until the connection closes."""
    data, frames = raw.pending, []
    raw.sock.settimeout(timeout)
    with contextlib.suppress(OSError):  # a reset after the close frame is a close as well
        while chunk := raw.sock.recv(1 << 16):
            data += chunk
    while len(data) >= 2:
        length, start = data[1] & 0x7F, 2
        if length == 126:
            length, start = struct.unpack_from("!H", data, 2)[0], 4
        elif length == 127:
            length, start = struct.unpack_from("!Q", data, 2)[0], 10
        if len(data) < start + length:
            break
        frames.append((data[0] & 0x0F, data[start:start + length]))
        data = data[start + length:]
    return frames


def close_code(frames: list[tuple[int, bytes]]) -> int | None:
    closes = [payload for opcode, payload in frames if opcode == 8]
    return struct.unpack("!H", closes[0][:2])[0] if closes and len(closes[0]) >= 2 else None


def texts(frames: list[tuple[int, bytes]]) -> list[dict]:
    return [json.loads(payload) for opcode, payload in frames if opcode == 1]


def receive_until(ws, predicate) -> dict:
    """The first JSON message that satisfies `predicate` (frames and other messages skipped)."""
    while True:
        message = ws.recv(timeout=60)
        if isinstance(message, str) and predicate(found := json.loads(message)):
            return found


# -- hosts and origins --------------------------------------------------------------------------------
def test_only_trusted_hosts_are_answered_http_and_stream(server):
    port = server.port
    for host, expected in ((f"127.0.0.1:{port}", 200), (f"localhost:{port}", 200), (f"evil.example:{port}", 400),
                           ("evil.example", 400)):
        assert httpx.get(f"{server.url}/api/health", headers={"Host": host}).status_code == expected, host
    # The refusal says which names are answered and where they are set (Starlette said "Invalid host header").
    refused = httpx.get(f"{server.url}/api/health", headers={"Host": "evil.example"}).json()["detail"]
    assert "127.0.0.1" in refused and "ISM_ALLOWED_HOSTS" in refused and "'evil.example'" in refused, refused
    # DNS rebinding: a page of evil.example that resolves to this server sends both as its own.
    assert status(server, f"evil.example:{port}", f"http://evil.example:{port}") == 400
    # Bound to every interface, the machine's own names are answered too (a class reaching it by name).
    everywhere = Settings(host="0.0.0.0").trusted_hosts
    assert everywhere[:3] == ["0.0.0.0", "localhost", "127.0.0.1"] and socket.gethostname().lower() in everywhere
    assert Settings(host="127.0.0.1").trusted_hosts == ["127.0.0.1", "localhost"]
    assert Settings(allowed_hosts=["gi.example"]).trusted_hosts == ["gi.example"]


def test_the_stream_origin_must_match_scheme_host_and_port(server):
    port = server.port
    refused = [f"https://127.0.0.1:{port}", f"http://127.0.0.1:{port + 1}", f"http://localhost:{port}",
               "http://page.example", "https://page.example:8080", "null", "http://evil.example"]
    for origin in refused:
        assert status(server, origin=origin) == 403, origin
    for origin in (f"http://127.0.0.1:{port}", f"HTTP://127.0.0.1:{port}/", "http://page.example:8080", None):
        assert status(server, origin=origin) == 101, origin
    assert status(server, host=f"localhost:{port}", origin=f"http://localhost:{port}") == 101


# -- bodies and messages ------------------------------------------------------------------------------
def test_a_body_over_the_limit_gets_413_chunked_or_not(server):
    def chunks(count: int, size: int = 1 << 16):
        yield b'{"width": 32, '
        for _ in range(count):
            yield b" " * size
        yield b'"height": 32, "vpl_count": 16, "point_count": 5000}'

    for content in (chunks(40), b"{" + b" " * (2 << 20) + b"}"):
        reply = httpx.post(f"{server.url}/api/render", content=content, headers={"content-type": "application/json"},
                           timeout=60)
        assert reply.status_code == 413 and "over" in reply.json()["detail"]
    small = httpx.post(f"{server.url}/api/render", content=chunks(4), headers={"content-type": "application/json"},
                       timeout=60)
    assert small.status_code == 200 and small.content.startswith(b"\x89PNG")  # chunked, under the limit


def test_an_oversize_stream_message_gets_an_error_and_only_then_a_close(server):
    with connect(server.ws_url, max_size=None) as ws:
        assert json.loads(ws.recv(timeout=60))["type"] == "hello"
        ws.send(json.dumps({"x": "y" * 100_000}))  # over the stream's 16 KiB: an error, the stream goes on
        assert receive_until(ws, lambda m: m["type"] == "error")["field"] == "message"
        ws.send(json.dumps({"vpl_count": 8}))
        receive_until(ws, lambda m: m["type"] == "stats" and m["settings"]["vpl_count"] == 8)
    sock, line = handshake(server)
    assert b"101" in line
    send_frame(sock, b'{"x": "', declared=2 << 20)  # over ISM_MAX_BODY_BYTES: the connection closes
    frames = read_frames(sock)
    sock.close()
    errors = [m for m in texts(frames) if m.get("type") == "error"]
    assert errors and errors[-1]["field"] == "message" and "1009" in errors[-1]["message"]
    assert close_code(frames) == 1009 and frames[-1][0] == 8  # the error came before the close


# -- stream slots -------------------------------------------------------------------------------------
def streams(server) -> int:
    return httpx.get(f"{server.url}/api/health").json()["streams"]


def test_streams_that_do_not_read_are_closed_and_free_their_slots(server, capsys):
    assert wait_for(lambda: streams(server) == 0, 30)
    idle = [handshake(server)[0] for _ in range(PER_ADDRESS)]  # never read from
    assert wait_for(lambda: streams(server) == PER_ADDRESS, 30)
    with pytest.raises(Exception) as refused, connect(server.ws_url) as ws:
        ws.recv(timeout=30)
        ws.recv(timeout=30)
    assert getattr(refused.value, "rcvd", None) is not None and refused.value.rcvd.code == 1013
    assert "address" in refused.value.rcvd.reason
    started = time.monotonic()
    assert wait_for(lambda: streams(server) == 0, 4 * READ_TIMEOUT_S + 10), "the idle streams still hold slots"
    freed = time.monotonic() - started
    for sock in idle:
        assert close_code(read_frames(sock, timeout=10)) == 1008  # what they would read: closed, not reading
        sock.close()
    with connect(server.ws_url) as ws:
        assert json.loads(ws.recv(timeout=60))["type"] == "hello"
    with capsys.disabled():
        print(f"\n{PER_ADDRESS} streams that never read: slots free {freed:.1f} s after the cap was hit "
              f"(read timeout {READ_TIMEOUT_S:g} s)")


def test_a_reading_client_is_not_closed(server):
    with connect(server.ws_url) as ws:
        assert json.loads(ws.recv(timeout=60))["type"] == "hello"
        deadline = time.monotonic() + 3 * READ_TIMEOUT_S
        while time.monotonic() < deadline:  # a still view: nothing to read for a while, pings answered
            with contextlib.suppress(TimeoutError):
                ws.recv(timeout=0.5)
        ws.send(json.dumps({"vpl_count": 9}))
        receive_until(ws, lambda m: m["type"] == "stats" and m["settings"]["vpl_count"] == 9)


# -- strict request types -----------------------------------------------------------------------------
@pytest.mark.parametrize(("body", "location"), [
    ({"width": True}, ["width"]), ({"width": "64"}, ["width"]), ({"width": None}, ["width"]),
    ({"width": 64.5}, ["width"]),
    ({"visibility_jitter": False}, ["visibility_jitter"]), ({"exposure": "1"}, ["exposure"]),
    ({"exposure": None}, ["exposure"]),
    ({"points_per_ism": True}, ["points_per_ism"]), ({"points_per_ism": "32"}, ["points_per_ism"]),
    ({"quality": True}, ["quality"]),
    ({"scene": 5}, ["scene"]), ({"scene": None}, ["scene"]), ({"view": 1}, ["view"]),
    ({"camera": {"position": [True, 0, 0]}}, ["camera", "position", "0"]),
    ({"camera": {"fov_y": "45"}}, ["camera", "fov_y"]),
    ({"light": {"intensity": ["1", 1, 1]}}, ["light", "intensity", "0"]),
    ({"lights": [{"cutoff_deg": False}]}, ["lights", "0", "cutoff_deg"]),
    ({"objects": {"tall_block": {"scale": "2"}}}, ["objects", "tall_block", "scale"]),
])
def test_request_types_are_strict(server, body, location):
    reply = httpx.post(f"{server.url}/api/render", json={**SMALL, **body}, timeout=60)
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == location


def test_the_scene_field_lists_the_catalogue(server):
    schema = httpx.get(f"{server.url}/openapi.json").json()["components"]["schemas"]["RenderRequest"]
    scenes = httpx.get(f"{server.url}/api/scenes").json()["scenes"]
    assert schema["properties"]["scene"]["enum"] == [s["name"] for s in scenes]


def test_numbers_are_still_numbers(server):
    body = {**SMALL, "exposure": 1, "width": 32.0, "points_per_ism": None, "camera": {"fov_y": 45}}
    assert httpx.post(f"{server.url}/api/render", json=body, timeout=60).status_code == 200
