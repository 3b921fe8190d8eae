import { api, type SessionEvent } from "../../api";
import { el } from "../../components/dom";

function when(at: number): string {
  return new Date(at * 1000).toLocaleTimeString([], { hour12: false });
}

/** A session's lifecycle as the lab recorded it: every status with its reason, each run's epoch and where
 * it went, interruptions and who resumed it. Open on demand; it fetches only the lines after the last one
 * it has, at each status change. */
export class EventLog {
  readonly element = el("details", { id: "session-events" });
  private readonly summary = el("summary", {}, "Lifecycle");
  private readonly body = el("tbody", {});
  private last = 0;
  private count = 0;
  private interruptions = 0;
  private busy = false;

  constructor(private readonly id: number) {
    this.element.append(
      this.summary,
      el(
        "table",
        { class: "events" },
        el("thead", {}, el("tr", {}, el("th", {}, "time"), el("th", {}, "what"), el("th", {}, ""))),
        this.body,
      ),
    );
  }

  /** Fetch the lines after the last one shown (called at the page's start and on each status message). */
  async refresh(): Promise<void> {
    if (this.busy) return;
    this.busy = true;
    try {
      const lines = await api.events(this.id, this.last);
      this.add(lines);
    } catch {
      this.summary.textContent = "Lifecycle: could not be read";
    } finally {
      this.busy = false;
    }
  }

  private add(lines: SessionEvent[]): void {
    for (const line of lines) {
      this.last = Math.max(this.last, line.id);
      this.count += 1;
      if (line.kind === "status" && line.message.startsWith("interrupted")) this.interruptions += 1;
      this.body.append(
        el(
          "tr",
          { class: `event ${line.level}`, "data-kind": line.kind },
          el("td", {}, when(line.at)),
          el("td", {}, line.kind),
          el("td", {}, line.message),
        ),
      );
    }
    this.summary.textContent =
      `Lifecycle: ${this.count} events` + (this.interruptions > 0 ? `, ${this.interruptions} interruption(s)` : "");
  }
}
