import { api, type AlgorithmInfo, type Hyperparameter, type Session } from "../api";
import { el } from "../components/dom";
import { input, overrides, setValue, showApplicable, showErrors } from "./forms";

/** The new-session form; ``?clone=<id>`` fills it with that run's plant, source, algorithm, seed and every
 * setting (issue 29, point 7: no "clone this run"). */
export async function newSessionPage(root: HTMLElement, query = new URLSearchParams()): Promise<() => void> {
  const [plants, algorithms] = await Promise.all([api.plants(), api.algorithms()]);
  const cloneOf = Number(query.get("clone") ?? "");
  const original: Session | null = Number.isInteger(cloneOf) && cloneOf > 0 ? await api.session(cloneOf) : null;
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
    el("h1", {}, original ? `New session: a clone of #${String(original.id)}` : "New session"),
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
    showApplicable(form, current);
  };
  plant.onchange = fill;
  algorithm.onchange = fill;
  if (original) {
    const rig = original.source.startsWith("rig:") ? original.source.slice(4) : null;
    plant.value = rig ? `rig:${rig}:${original.plant}` : original.plant;
    if (plant.value === "") plant.value = original.plant; // that rig is not online: the simulated plant
    algorithm.value = original.algorithm;
    seed.value = String(original.seed);
  }
  fill();
  if (original) for (const h of current) setValue(form, h.name, original.config[h.name]);
  showApplicable(form, current);
  params.addEventListener("change", () => showApplicable(form, current));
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
