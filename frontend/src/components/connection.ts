/** The page's word on whether it still hears the lab. Any request that cannot reach the server, a health
 * check that fails, or a live stream that drops marks the connection lost: a banner says so (what the page
 * shows may be stale). The first answer after that marks it back, and whoever listens re-syncs everything
 * (the dashboard re-renders the page: status, buttons, charts, from the server's state now). */
class Connection {
  readonly banner: HTMLElement;
  private lost: string | null = null;
  private readonly listeners: (() => void)[] = [];

  constructor() {
    this.banner = document.createElement("div");
    this.banner.id = "connection-banner";
    this.banner.setAttribute("role", "alert");
    this.banner.hidden = true;
  }

  get isLost(): boolean {
    return this.lost !== null;
  }

  /** The server or a stream is gone (``why`` for the banner). */
  lose(why: string): void {
    if (this.lost === null) this.lost = why;
    this.banner.textContent = `Lost the connection to the lab (${this.lost}); retrying — what this page shows may be out of date.`;
    this.banner.hidden = false;
    document.body.dataset.connection = "lost";
  }

  /** The server answered again: hide the banner and tell the listeners to re-sync, once per outage. */
  regain(): void {
    if (this.lost === null) return;
    this.lost = null;
    this.banner.hidden = true;
    document.body.dataset.connection = "ok";
    for (const listener of this.listeners) listener();
  }

  onRegained(listener: () => void): void {
    this.listeners.push(listener);
  }
}

export const connection = new Connection();
