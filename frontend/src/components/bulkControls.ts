import { ApiError, type BulkAction, type BulkResult, type SelectionAction } from "../api";
import { el } from "./dom";

/** Buttons that act on every run of an experiment or a sweep (or a selection) in one request, and a line
 * that says what each did: how many runs it applied to, how many it skipped and why (the first reason). */
export class BulkControls<Action extends SelectionAction = BulkAction> {
  readonly element: HTMLElement;
  private readonly said = el("span", { class: "bulk-result", role: "status" });

  constructor(
    private readonly send: (action: Action) => Promise<BulkResult>,
    private readonly what: string,
    private readonly onDone: () => void = () => undefined,
    actions: readonly Action[] = ["start", "pause", "resume", "stop"] as Action[],
    /** What the buttons act on: "all" (an experiment's or a sweep's runs) or "selected". */
    private readonly which = "all",
  ) {
    this.element = el("div", { class: "controls bulk" });
    this.element.append(...actions.map((a) => this.button(a)), this.said);
  }

  /** Buttons on or off (a selection of no runs has nothing to act on). */
  enable(on: boolean): void {
    for (const b of this.element.querySelectorAll("button")) b.disabled = !on;
  }

  private button(action: Action): HTMLButtonElement {
    const button = el(
      "button",
      { "data-bulk": action, class: action === "stop" || action === "delete" ? "danger" : "" },
      `${action} ${this.which}`,
    );
    button.onclick = async () => {
      // stopping is for good (a stopped run is not resumed), deleting more so: asked once for the whole set
      if (action === "stop" && !confirm(`Stop every run of ${this.what} for good?`)) return;
      if (action === "delete" && !confirm(`Delete ${this.what} with all their data?`)) return;
      this.said.className = "bulk-result";
      try {
        const result = await this.send(action);
        const skipped = result.skipped.length;
        this.said.textContent =
          `${action}: ${result.changed.length} run${result.changed.length === 1 ? "" : "s"}` +
          (skipped ? `, ${skipped} skipped (${result.skipped[0].reason}${skipped > 1 ? ", …" : ""})` : "");
        this.onDone();
      } catch (error) {
        this.said.className = "bulk-result error";
        this.said.textContent = error instanceof ApiError ? error.message : String(error);
      }
    };
    return button;
  }
}
