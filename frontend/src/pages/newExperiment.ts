import { api, type Hyperparameter } from "../api";
import { el } from "../components/dom";
import { showErrors } from "./forms";

/** The settings every chosen algorithm takes on ``plant``, in the first one's order. */
function shared(algorithms: { name: string; hyperparameters: Record<string, Hyperparameter[]> }[], plant: string) {
  if (algorithms.length === 0) return [];
  const lists = algorithms.map((a) => a.hyperparameters[plant] ?? []);
  const names = lists.slice(1).reduce(
    (kept, list) => {
      const here = new Set(list.map((h) => h.name));
      return new Set([...kept].filter((n) => here.has(n)));
    },
    new Set(lists[0].map((h) => h.name)),
  );
  return lists[0].filter((h) => names.has(h.name));
}

/** A field of a shared setting: empty (or "default") leaves each algorithm its own default. */
function field(h: Hyperparameter): HTMLInputElement | HTMLSelectElement {
  if (h.choices || typeof h.default === "boolean") {
    const select = el("select", { name: h.name, id: `exp-param-${h.name}` }, el("option", { value: "" }, "default"));
    for (const o of h.choices ?? ["true", "false"]) select.append(el("option", { value: o }, o));
    return select;
  }
  const shown = h.default === null ? "" : Array.isArray(h.default) ? h.default.join(",") : String(h.default);
  return el("input", { name: h.name, id: `exp-param-${h.name}`, placeholder: shown, size: "10" });
}

/** The values typed (a field left empty is each algorithm's default), as the API takes them. */
function typed(form: HTMLElement, hypers: Hyperparameter[]): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const h of hypers) {
    const f = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${h.name}"]`);
    const text = f?.value.trim() ?? "";
    if (text === "") continue;
    if (typeof h.default === "boolean") out[h.name] = text === "true";
    else if (h.type.startsWith("tuple")) {
      const parts = text.split(/[,x\s]+/).filter(Boolean);
      out[h.name] = parts.every((p) => /^\d+$/.test(p)) ? parts.map(Number) : text;
    } else if (typeof h.default === "number" && !Number.isNaN(Number(text))) out[h.name] = Number(text);
    else out[h.name] = text;
  }
  return out;
}

/** A new experiment (issue 29, point 7: it had no hyperparameters, seed or source): its algorithms, runs,
 * the settings they share, the first run's seed, where it runs (the simulator, a rig, or every rig of the
 * plant in turn), and whether it starts at once. */
export async function newExperimentPage(root: HTMLElement): Promise<() => void> {
  const [plants, algorithms] = await Promise.all([api.plants(), api.algorithms()]);
  const name = el("input", { name: "name", value: "comparison" });
  const plant = el("select", { name: "plant" });
  for (const p of plants) if (p.kind !== "rig") plant.append(el("option", { value: p.name }, p.title));
  const boxes = algorithms.map((a) => {
    const box = el("input", { type: "checkbox", name: "algorithms", value: a.name });
    if (!a.installed) box.disabled = true;
    return el("label", { class: "check" }, box, a.installed ? a.name : `${a.name} (not installed)`);
  });
  const runs = el("input", { name: "runs", value: "3", size: "4" });
  const trajectories = el("input", { name: "trajectories", value: "", size: "6", placeholder: "paper's" });
  const seed = el("input", { name: "seed", value: "0", size: "6" });
  const source = el("select", { name: "source", id: "exp-source" });
  const params = el("tbody", { id: "exp-params" });
  const form = el(
    "form",
    { id: "new-experiment" },
    el("h1", {}, "New experiment"),
    el("label", {}, "Name ", name, el("span", { class: "field-error", "data-for": "name" })),
    el("label", {}, "Plant ", plant, el("span", { class: "field-error", "data-for": "plant" })),
    el(
      "fieldset",
      {},
      el("legend", {}, "Algorithms"),
      ...boxes,
      el("span", { class: "field-error", "data-for": "algorithms" }),
    ),
    el("label", {}, "Runs per algorithm ", runs, el("span", { class: "field-error", "data-for": "runs" })),
    el("label", {}, "Trajectories ", trajectories, el("span", { class: "field-error", "data-for": "trajectories" })),
    el("label", {}, "Seed of the first run ", seed, el("span", { class: "field-error", "data-for": "seed" })),
    el("label", {}, "Runs on ", source, el("span", { class: "field-error", "data-for": "source" })),
    el(
      "table",
      { class: "params" },
      el("caption", {}, "Settings the chosen algorithms share (empty: each algorithm's own default)"),
      el("thead", {}, el("tr", {}, ...["setting", "value", "range", "meaning", "error"].map((h) => el("th", {}, h)))),
      params,
    ),
    el("p", { class: "form-error" }),
    el("button", { type: "submit", id: "create-experiment" }, "Create and run"),
    el("button", { type: "submit", id: "create-experiment-only", class: "secondary" }, "Create without starting"),
  );
  const chosen = (): string[] =>
    boxes
      .map((b) => b.querySelector("input") as HTMLInputElement)
      .filter((i) => i.checked)
      .map((i) => i.value);
  let current: Hyperparameter[] = [];
  const fill = (): void => {
    const rigs = plants.filter((p) => p.kind === "rig" && p.name === plant.value && p.rig);
    source.replaceChildren(
      el("option", { value: "" }, "the simulator"),
      ...rigs.map((r) => el("option", { value: r.rig ?? "" }, `rig ${r.rig ?? ""} (real time)`)),
      ...(rigs.length > 1 ? [el("option", { value: "*" }, `every ${plant.value} rig in turn`)] : []),
    );
    const typedBefore = typed(form, current);
    current = shared(
      algorithms.filter((a) => chosen().includes(a.name)),
      plant.value,
    ).filter((h) => h.name !== "trajectories");
    params.replaceChildren(
      ...current.map((h) =>
        el(
          "tr",
          {},
          el("td", {}, el("label", { for: `exp-param-${h.name}` }, h.name)),
          el("td", {}, field(h)),
          el("td", { class: "range" }, h.range ? `[${h.range[0]}, ${h.range[1] ?? "∞"}]` : ""),
          el("td", { class: "doc" }, h.doc),
          el("td", {}, el("span", { class: "field-error", "data-for": h.name })),
        ),
      ),
    );
    for (const [k, v] of Object.entries(typedBefore)) {
      const f = form.querySelector<HTMLInputElement | HTMLSelectElement>(`[name="${k}"]`);
      if (f) f.value = Array.isArray(v) ? v.join(",") : String(v);
    }
  };
  plant.onchange = fill;
  for (const b of boxes) (b.querySelector("input") as HTMLInputElement).onchange = fill;
  fill();
  form.onsubmit = async (event) => {
    event.preventDefault();
    try {
      const rigs = plants.filter((p) => p.kind === "rig" && p.name === plant.value && p.rig).map((p) => p.rig ?? "");
      const where = source.value === "" ? undefined : { rig: source.value === "*" ? rigs : source.value };
      const exp = await api.createExperiment({
        name: name.value,
        plant: plant.value,
        algorithms: chosen(),
        runs: Number(runs.value),
        trajectories: trajectories.value ? Number(trajectories.value) : undefined,
        params: typed(form, current),
        seed: Number(seed.value),
        start: event.submitter?.id !== "create-experiment-only",
        ...(where ? { source: where } : {}),
      });
      location.hash = `#/experiment/${exp.id}`;
    } catch (error) {
      showErrors(form, error);
    }
  };
  root.append(form);
  return () => undefined;
}
