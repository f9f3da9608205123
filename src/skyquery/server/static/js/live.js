// The live events of the server's WebSocket (/ws): drone positions and states, new dataframe
// rows, job progress. Reconnects with a growing pause when the server goes away, and says
// whether it is connected so the page can show it.

/** Pauses between reconnection attempts, in milliseconds (the last one repeats). */
const RETRY_MS = [500, 1000, 2000, 5000];

export class LiveEvents {
  /**
   * @param {(event: object) => void} onEvent called with each event object
   * @param {(state: "connecting" | "open" | "closed") => void} onState the connection state
   */
  constructor(onEvent, onState) {
    this.onEvent = onEvent;
    this.onState = onState;
    this.attempt = 0;
    this.socket = null;
    this.stopped = false;
  }

  /** The socket's address on this page's host. */
  static url(location = window.location) {
    const scheme = location.protocol === "https:" ? "wss:" : "ws:";
    return `${scheme}//${location.host}/ws`;
  }

  connect() {
    this.onState("connecting");
    const ws = new WebSocket(LiveEvents.url());
    this.socket = ws;
    ws.addEventListener("open", () => {
      this.attempt = 0;
      this.onState("open");
    });
    ws.addEventListener("message", (msg) => {
      let event;
      try {
        event = JSON.parse(msg.data);
      } catch {
        return; // not an event of the documented shape: nothing to show
      }
      if (event && typeof event.type === "string") this.onEvent(event);
    });
    ws.addEventListener("close", () => {
      this.onState("closed");
      if (this.stopped) return;
      const pause = RETRY_MS[Math.min(this.attempt, RETRY_MS.length - 1)];
      this.attempt += 1;
      setTimeout(() => this.connect(), pause);
    });
  }

  close() {
    this.stopped = true;
    if (this.socket) this.socket.close();
  }
}
