import { api, ApiError, type Session } from "../../api";
import { el } from "../../components/dom";

/** The user's words on a run: its name, tags and notes, edited in place and saved with one click (any
 * status: they are not the run's data). Errors are said beside the field they are about. */
export class RunNotes {
  readonly element: HTMLElement;
  private readonly name = el("input", { id: "run-name", size: "30", maxlength: "200", placeholder: "a name" });
  private readonly tags = el("input", { id: "run-tags", size: "30", placeholder: "tags, comma-separated" });
  private readonly notes = el("textarea", { id: "run-notes", rows: "2", cols: "60", maxlength: "10000" });
  private readonly said = el("span", { id: "run-notes-said", role: "status" });

  constructor(
    private readonly sessionId: number,
    session: Session,
  ) {
    this.name.value = session.name ?? "";
    this.tags.value = session.tags.join(", ");
    this.notes.value = session.notes;
    const save = el("button", { type: "submit", id: "run-notes-save" }, "save");
    const form = el(
      "form",
      { class: "run-notes", id: "run-notes-form" },
      el("label", {}, "Name ", this.name),
      el("label", {}, "Tags ", this.tags),
      el("label", { class: "notes" }, "Notes ", this.notes),
      save,
      this.said,
    );
    form.onsubmit = (event) => {
      event.preventDefault();
      void this.save();
    };
    this.element = el("details", { id: "run-notes-panel" }, el("summary", {}, "name, tags, notes"), form);
    if (session.name || session.tags.length || session.notes) this.element.setAttribute("open", "");
  }

  private async save(): Promise<void> {
    const tags = this.tags.value
      .split(",")
      .map((t) => t.trim())
      .filter(Boolean);
    this.said.className = "";
    try {
      const saved = await api.annotate(this.sessionId, { name: this.name.value, tags, notes: this.notes.value });
      this.tags.value = saved.tags.join(", ");
      this.said.textContent = "saved";
    } catch (error) {
      this.said.className = "error";
      this.said.textContent =
        error instanceof ApiError && error.fieldErrors().length > 0
          ? error
              .fieldErrors()
              .map((f) => `${String(f.loc[1] ?? f.loc[0])}: ${f.msg}`)
              .join("; ")
          : String(error instanceof ApiError ? error.message : error);
    }
  }
}
