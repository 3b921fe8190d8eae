import { api, ApiError, type AlgorithmInfo, type Hyperparameter } from "../api";
import { el } from "../components/dom";

function input(h: Hyperparameter): HTMLInputElement | HTMLSelectElement {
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

/** A list of integers as the API takes it ("11,11" or "64x64" typed), or the text when it is not one. */
function integers(text: string): number[] | string {
  const parts = text.split(/[,x\s]+/).filter(Boolean);
  return parts.length > 0 && parts.every((p) => /^\d+$/.test(p)) ? parts.map(Number) : text;
}

/** The form's values that differ from the defaults, typed as the API expects them. */
function overrides(form: HTMLElement, hypers: Hyperparameter[]): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const h of hypers) {
    const field = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${h.name}"]`);
    if (!field) continue;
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

export async function newSessionPage(root: HTMLElement): Promise<() => void> {
  const [plants, algorithms] = await Promise.all([api.plants(), api.algorithms()]);
  const plant = el("select", { name: "plant" });
  for (const p of plants) {
    const value = p.kind === "rig" ? `rig:${p.rig ?? ""}:${p.name}` : p.name;
    plant.append(el("option", { value }, p.kind === "rig" ? `rig ${p.rig ?? ""} (${p.name}, real time)` : p.title));
  }
  const plantName = () => (plant.value.startsWith("rig:") ? plant.value.split(":")[2] : plant.value);
  const algorithm = el("select", { name: "algorithm" });
  for (const a of algorithms) {
    const option = el("option", { value: a.name }, `${a.name} — ${a.summary}`);
    if (!a.installed) {
      option.disabled = true; // the deep baselines need their optional install
      option.textContent += ` (not installed: ${a.install ?? "make baselines"})`;
    }
    algorithm.append(option);
  }
  const seed = el("input", { name: "seed", value: "0", size: "6" });
  const params = el("tbody", { id: "params" });
  const form = el(
    "form",
    { id: "new-session" },
    el("h1", {}, "New session"),
    el("label", {}, "Plant ", plant, el("span", { class: "field-error", "data-for": "plant" })),
    el("label", {}, "Algorithm ", algorithm, el("span", { class: "field-error", "data-for": "algorithm" })),
    el("label", {}, "Seed ", seed, el("span", { class: "field-error", "data-for": "seed" })),
    el(
      "table",
      { class: "params" },
      el(
        "thead",
        {},
        el(
          "tr",
          {},
          el("th", {}, "hyperparameter"),
          el("th", {}, "value"),
          el("th", {}, "range"),
          el("th", {}, "meaning"),
          el("th", {}, "error"),
        ),
      ),
      params,
    ),
    el("p", { class: "form-error" }),
    el("button", { type: "submit", id: "create" }, "Create and start"),
    el("button", { type: "submit", id: "create-only", class: "secondary" }, "Create without starting"),
  );
  let current: Hyperparameter[] = [];
  const fill = () => {
    const info = algorithms.find((a: AlgorithmInfo) => a.name === algorithm.value);
    current = info?.hyperparameters[plantName()] ?? [];
    params.replaceChildren(
      ...current.map((h) =>
        el(
          "tr",
          {},
          el("td", {}, el("label", { for: `param-${h.name}` }, h.name)),
          el("td", {}, input(h)),
          el("td", { class: "range" }, h.range ? `[${h.range[0]}, ${h.range[1] ?? "∞"}]` : ""),
          el("td", { class: "doc" }, h.doc),
          el("td", {}, el("span", { class: "field-error", "data-for": h.name })),
        ),
      ),
    );
  };
  plant.onchange = fill;
  algorithm.onchange = fill;
  fill();
  form.onsubmit = async (event) => {
    event.preventDefault();
    try {
      const rig = plant.value.startsWith("rig:") ? plant.value.split(":")[1] : undefined;
      const created = await api.createSession({
        plant: plantName(),
        algorithm: algorithm.value,
        seed: Number(seed.value),
        params: overrides(form, current),
        ...(rig ? { source: { rig } } : {}),
      });
      const submitter = event.submitter;
      if (submitter?.id !== "create-only") await api.control(created.id, "start");
      location.hash = `#/session/${created.id}`;
    } catch (error) {
      showErrors(form, error);
    }
  };
  root.append(form);
  return () => undefined;
}
