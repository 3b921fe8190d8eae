import { type StreamMessage, toLogin } from "../api";
import { connection } from "./connection";

/** A WebSocket that reconnects after a server restart and resumes from the last evaluation it saw. */
export class LiveStream<Message extends { type: string } = StreamMessage> {
  private socket: WebSocket | null = null;
  private closed = false;
  private retry = 500;
  private dropped = false;

  constructor(
    private readonly path: string,
    private readonly onMessage: (msg: Message) => void,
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
      // a stream that was cut is back: the page re-syncs (it missed what happened meanwhile)
      if (this.dropped) connection.regain();
      this.dropped = false;
    };
    socket.onmessage = (event) => {
      const msg = JSON.parse(String(event.data)) as Message;
      if (msg.type === "evaluation") this.since = Math.max(this.since, (msg as { l?: number }).l ?? -1);
      this.onMessage(msg);
    };
    socket.onclose = (event) => {
      if (this.closed) return;
      if (event.code === 4401) return toLogin(); // the token is no longer the lab's
      if (event.code === 4403 || event.code === 4404) return; // refused for good: retrying cannot help
      this.dropped = true;
      connection.lose("the live stream dropped");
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
