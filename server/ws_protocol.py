"""The WebSocket protocol the server runs under uvicorn: uvicorn's own (websockets' sans-I/O), with two
answers the stream owes its clients that happen below the application:

- a message over the size limit (``ws_max_size``: ISM_MAX_BODY_BYTES) gets an ``error`` message before
  the 1009 close (smaller messages over the stream's own 16 KiB reach the session, which answers them
  and goes on);
- a client that stops reading (keepalive pings every ISM_STREAM_READ_TIMEOUT_S / 2, unanswered for as
  long) is closed with 1008, and its connection is dropped after a short grace if its buffers are full,
  so its stream slot frees either way.
"""

from __future__ import annotations

from typing import Any

from websockets.exceptions import PayloadTooBig
from websockets.frames import Frame, Opcode

from server.stream.protocol import error_message

ABORT_GRACE_S = 2.0  # after the 1008 close, how long a client with full buffers gets before the drop


def stream_protocol() -> Any:
    """The protocol class for uvicorn.Config(ws=...); None with a uvicorn too old to have websockets'
    sans-I/O protocol (its default protocol then, without these two answers)."""
    try:
        from uvicorn.protocols.websockets.websockets_sansio_impl import WebSocketsSansIOProtocol
    except ImportError:
        return None

    class StreamProtocol(WebSocketsSansIOProtocol):
        def handle_parser_exception(self) -> None:
            if isinstance(self.conn.parser_exc, PayloadTooBig) and self.handshake_complete and not self.close_sent:
                text = error_message("message", f"longer than this server's {self.config.ws_max_size} bytes: the "
                                                "stream closes (1009)")
                self.transport.write(Frame(Opcode.TEXT, text.encode()).serialize(mask=False))  # before the close
            super().handle_parser_exception()

        def keepalive_timeout(self) -> None:
            self.pong_timer = None
            self.pending_ping_payload = None
            if self.close_sent or self.transport.is_closing():
                return
            self.logger.info("WebSocket client %s does not read: closed (1008)", self.client)
            self.conn.fail(1008, "not reading")
            self.transport.write(b"".join(self.conn.data_to_send()))
            self.close_sent = True
            self.transport.close()  # once what is buffered is sent; if the client never reads, dropped:
            self.loop.call_later(ABORT_GRACE_S, self.transport.abort)

    return StreamProtocol
