import type { StreamMessage } from "../api";

/** A WebSocket that reconnects after a server restart and resumes from the last evaluation it saw. */
export class LiveStream {
  private socket: WebSocket | null = null;
  private closed = false;
  private retry = 500;

  constructor(
    private readonly path: string,
    private readonly onMessage: (msg: StreamMessage) => void,
    private readonly onState: (state: "open" | "reconnecting") => void = () => undefined,
    private since = -1,
  ) {
    this.connect();
  }

  private connect(): void {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    const query = this.path.includes("/sessions/") ? `?since=${this.since}` : "";
    const socket = new WebSocket(`${proto}://${location.host}${this.path}${query}`);
    this.socket = socket;
    socket.onopen = () => {
      this.retry = 500;
      this.onState("open");
    };
    socket.onmessage = (event) => {
      const msg = JSON.parse(String(event.data)) as StreamMessage;
      if (msg.type === "evaluation") this.since = Math.max(this.since, msg.l);
      this.onMessage(msg);
    };
    socket.onclose = () => {
      if (this.closed) return;
      this.onState("reconnecting");
      setTimeout(() => this.connect(), this.retry);
      this.retry = Math.min(this.retry * 2, 5000);
    };
  }

  close(): void {
    this.closed = true;
    this.socket?.close();
  }
}
