import { ApiError, type Hyperparameter } from "../api";
import { el } from "../components/dom";

export function input(h: Hyperparameter): HTMLInputElement | HTMLSelectElement {
  if (h.choices) {
    const select = el("select", { name: h.name, id: `param-${h.name}` });
    for (const o of h.choices) select.append(el("option", { value: o }, o));
    select.value = String(h.default);
    return select;
  }
  if (typeof h.default === "boolean") {
    const box = el("input", { name: h.name, id: `param-${h.name}`, type: "checkbox" });
    box.checked = h.default;
    return box;
  }
  const value = h.default === null ? "" : Array.isArray(h.default) ? h.default.join(",") : String(h.default);
  return el("input", { name: h.name, id: `param-${h.name}`, value, type: "text", size: "10" });
}

/** Show only the settings that apply with the others' values as the form has them now (issue 29, point 7:
 * all 23 were shown, a softmax temperature beside ε-greedy). */
export function showApplicable(form: HTMLElement, hypers: Hyperparameter[]): void {
  const value = (name: string): string => {
    const field = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${name}"]`);
    if (!field) return "";
    return field instanceof HTMLInputElement && field.type === "checkbox" ? String(field.checked) : field.value;
  };
  for (const h of hypers) {
    const row = form.querySelector<HTMLInputElement>(`[name="${h.name}"]`)?.closest("tr");
    if (!row || !h.applies_when) continue;
    const applies = Object.entries(h.applies_when).every(([other, values]) => values.includes(value(other)));
    row.hidden = !applies;
    row.dataset.applies = String(applies);
  }
}

/** Put a stored value into a hyperparameter's field (a clone of a run). */
export function setValue(form: HTMLElement, name: string, value: unknown): void {
  const field = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${name}"]`);
  if (!field || value === undefined) return;
  if (field instanceof HTMLInputElement && field.type === "checkbox") field.checked = Boolean(value);
  else if (Array.isArray(value)) field.value = value.join(",");
  else if (typeof value === "string" || typeof value === "number" || typeof value === "boolean")
    field.value = String(value);
  else field.value = value === null ? "" : JSON.stringify(value);
}

/** A list of integers as the API takes it ("11,11" or "64x64" typed), or the text when it is not one. */
function integers(text: string): number[] | string {
  const parts = text.split(/[,x\s]+/).filter(Boolean);
  return parts.length > 0 && parts.every((p) => /^\d+$/.test(p)) ? parts.map(Number) : text;
}

/** The form's values that differ from the defaults, typed as the API expects them. */
export function overrides(form: HTMLElement, hypers: Hyperparameter[]): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const h of hypers) {
    const field = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${h.name}"]`);
    if (!field || field.closest("tr")?.hidden) continue; // a setting that does not apply is not sent
    if (field instanceof HTMLInputElement && field.type === "checkbox") {
      if (field.checked !== h.default) out[h.name] = field.checked;
      continue;
    }
    const original = h.default === null ? "" : Array.isArray(h.default) ? h.default.join(",") : String(h.default);
    if (field.value === original) continue;
    if (h.type.startsWith("tuple")) {
      out[h.name] = field.value.trim() === "" ? null : integers(field.value);
      continue;
    }
    const numeric = typeof h.default === "number";
    out[h.name] =
      numeric && field.value.trim() !== "" && !Number.isNaN(Number(field.value)) ? Number(field.value) : field.value;
  }
  return out;
}

export function showErrors(form: HTMLElement, error: unknown): void {
  form.querySelectorAll(".field-error").forEach((n) => (n.textContent = ""));
  const general = form.querySelector<HTMLElement>(".form-error");
  if (!(error instanceof ApiError)) {
    if (general) general.textContent = String(error);
    return;
  }
  const fields = error.fieldErrors();
  if (fields.length === 0 && general) general.textContent = String(error.detail);
  for (const f of fields) {
    const name = String(f.loc[f.loc.length - 1]);
    const slot = form.querySelector<HTMLElement>(`.field-error[data-for="${name}"]`) ?? general;
    if (slot) slot.textContent = f.msg;
  }
}
