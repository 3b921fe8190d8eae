import { api } from "../../api";
import { el } from "../../components/dom";
import { drawPolicy } from "../../components/heatmap";

/** The greedy policy and max-Q maps of the latest snapshot (paper Fig. 13), redrawn at most twice a second. */
export class PolicyMaps {
  readonly element: HTMLElement;
  private readonly action = el("canvas", { id: "policy-map", width: "300", height: "300" });
  private readonly q = el("canvas", { id: "q-map", width: "300", height: "300" });
  private readonly label = el("p", { class: "caption" }, "");
  private timer: number | undefined;
  private dirty = false;

  constructor(private readonly sessionId: number) {
    this.element = el(
      "div",
      {},
      el(
        "div",
        { class: "maps" },
        el("div", {}, el("h3", {}, "Greedy policy"), this.action),
        el("div", {}, el("h3", {}, "max Q"), this.q),
      ),
      this.label,
    );
  }

  async refresh(): Promise<void> {
    try {
      const [map, samples] = await Promise.all([
        api.policy(this.sessionId, 60),
        api.samples(this.sessionId, 0, 100_000),
      ]);
      // the paper shows 10% of the samples
      const visited = samples.samples.x.filter((_, i) => i % 10 === 0);
      drawPolicy(this.action, map, "action", visited);
      drawPolicy(this.q, map, "q");
      this.label.textContent = `after trajectory ${map.l}: ${map.names[0]} → , ${map.names[1]} ↑; black = most negative action, white = most positive`;
    } catch {
      this.label.textContent = "no policy yet";
    }
  }

  /** A new snapshot was stored: redraw soon, once for any number of snapshots in half a second. */
  schedule(): void {
    this.dirty = true;
    if (this.timer !== undefined) return;
    this.timer = window.setTimeout(() => {
      this.timer = undefined;
      if (!this.dirty) return;
      this.dirty = false;
      void this.refresh();
    }, 500);
  }

  close(): void {
    window.clearTimeout(this.timer);
  }
}
