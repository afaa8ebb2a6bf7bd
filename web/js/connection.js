// One client of /api/stream, used by the main stream and the compared one: it opens the socket,
// decodes the binary frames, parses the JSON messages and, when asked, reconnects after a close. It
// counts the control messages it sent and those the server's replies say they follow (`messages`), so
// the page knows whether what it asked for has been answered (a frame, a refusal, a cancel).
//
// Reconnecting: a replica that is killed, drained (1012), full or draining when asked (1013) or that
// drops the connection (1006) costs a reconnect, with exponential backoff and jitter so that the pages
// of a replica gone away do not all knock at once: the first retry within `firstMs`, then doubling up
// to `maxMs`, back to the first once a frame arrives. Behind the balancer the retry lands on another
// replica (the page's view comes back from its URL: main.js).

// server/stream/protocol.py's frame header, little-endian "<4sIHHBBHf": magic "ISMF", frame id u32, width
// u16, height u16, format u8 (1 = JPEG, 2 = PNG), flags u8 (bit 0: preview), reserved u16, render ms
// f32; the image bytes follow.
export const HEADER_BYTES = 20;
const MAGIC = "ISMF";
const FLAG_PREVIEW = 1;
const IMAGE_TYPES = { 1: "image/jpeg", 2: "image/png" };
const ANSWERS = new Set(["stats", "error", "cancelled", "resumed"]);  // the replies that answer the controls sent

// The header's fields and the image bytes of a binary frame message, or null if it is not a frame.
export function decodeFrame(buffer) {
  if (buffer.byteLength < HEADER_BYTES) return null;
  if (String.fromCharCode(...new Uint8Array(buffer, 0, 4)) !== MAGIC) return null;
  const view = new DataView(buffer);
  const format = view.getUint8(12);
  return {
    frameId: view.getUint32(4, true), width: view.getUint16(8, true), height: view.getUint16(10, true),
    format, preview: (view.getUint8(13) & FLAG_PREVIEW) !== 0, renderMs: view.getFloat32(16, true),
    image: new Blob([new Uint8Array(buffer, HEADER_BYTES)], { type: IMAGE_TYPES[format] || "image/jpeg" }),
  };
}

// Draw a decoded frame on a canvas, sized to the frame.
export async function drawFrame(target, frame) {
  const bitmap = await createImageBitmap(frame.image);
  if (target.width !== frame.width || target.height !== frame.height) {
    target.width = frame.width;
    target.height = frame.height;
  }
  // A still buffer view's contrast stretch reads the pixels back (stretch.js): say so when the
  // context is made (its first getContext), as Chromium asks.
  target.getContext("2d", { willReadFrequently: true }).drawImage(bitmap, 0, 0);
  bitmap.close();
}

// hold=1: the server renders nothing before the first controls (the page sends its view first).
export function streamUrl() {
  return `${location.protocol === "https:" ? "wss" : "ws"}://${location.host}/api/stream?hold=1`;
}

// The wait before reconnect attempt `failures` (0 first): half fixed, half random.
export function backoffMs(failures, { firstMs = 250, maxMs = 4000 } = {}) {
  const ceiling = Math.min(maxMs, firstMs * 2 ** failures);
  return ceiling / 2 + Math.random() * (ceiling / 2);
}

export class StreamClient {
  // handlers: onOpen(), onMessage(message) for each JSON message, onFrame(frame) for each decoded
  // frame, onClose(event, retryMs) when the server or the network closed it (retryMs: when it opens
  // again, null: never); reconnect: { firstMs, maxMs } (backoffMs), or null: no reconnect.
  constructor({ onOpen = () => {}, onMessage = () => {}, onFrame = () => {}, onClose = () => {},
    reconnect = null } = {}) {
    Object.assign(this, { onOpen, onMessage, onFrame, onClose, reconnect });
    this.socket = null;
    this.closed = false;
    this.retry = null;
    this.failures = 0;  // closes since the last frame
    this.resetCounts();
  }

  resetCounts() {
    this.greeted = false;  // the server's hello came on this connection
    this.sent = 0;  // control messages sent on this connection
    this.answered = 0;  // ... of which the server has answered (its replies' `messages`)
    this.waitingSince = null;  // performance.now() of the oldest message not answered yet
  }

  // Some control message has no answer yet.
  get waiting() {
    return this.answered < this.sent;
  }

  open() {
    const socket = new WebSocket(streamUrl());
    socket.binaryType = "arraybuffer";
    socket.onopen = () => { this.resetCounts(); this.onOpen(); };
    socket.onmessage = (event) => {
      if (typeof event.data === "string") {
        const message = JSON.parse(event.data);
        if (message.type === "hello") this.greeted = true;
        if (ANSWERS.has(message.type) && message.messages > this.answered) {
          this.answered = Math.min(message.messages, this.sent);
          this.waitingSince = this.waiting ? performance.now() : null;
        }
        this.onMessage(message);
      } else {
        const frame = decodeFrame(event.data);
        if (frame) {
          this.failures = 0;
          this.onFrame(frame);
        }
      }
    };
    socket.onclose = (event) => {
      if (this.closed || this.socket !== socket) return;
      this.resetCounts();  // what was sent on it gets no answer now: nothing is "rendering" while away
      const retryMs = this.reconnect ? backoffMs(this.failures, this.reconnect) : null;
      this.failures += 1;
      this.onClose(event, retryMs);
      if (retryMs !== null) this.retry = setTimeout(() => this.open(), retryMs);
    };
    this.socket = socket;
    return this;
  }

  get isOpen() {
    return this.socket !== null && this.socket.readyState === WebSocket.OPEN;
  }

  // Open and greeted: the page's first message (the view it starts from) goes once the hello is in,
  // so nothing the page sets before can overtake it (it is merged into that message instead).
  get ready() {
    return this.isOpen && this.greeted;
  }

  // Send controls (an object, sent as JSON, or its text) if the socket is open; says whether it was.
  send(controls) {
    if (!this.isOpen) return false;
    this.socket.send(typeof controls === "string" ? controls : JSON.stringify(controls));
    if (!this.waiting) this.waitingSince = performance.now();
    this.sent += 1;
    return true;
  }

  close() {
    this.closed = true;
    clearTimeout(this.retry);
    if (this.socket) this.socket.close();
  }
}
