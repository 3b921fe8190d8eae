import { api, type AlgorithmInfo, type Hyperparameter, type SweepMetric } from "../api";
import { el } from "../components/dom";
import { showErrors } from "./forms";

/** One swept setting: which, and its values (a grid) or its range (random search). */
class Dimension {
  readonly element: HTMLElement;
  readonly name = el("select", { class: "dimension-name", "aria-label": "setting" });
  readonly values = el("input", { class: "dimension-values", size: "18", placeholder: "0.05, 0.1, 0.2" });
  readonly low = el("input", { class: "dimension-low", size: "6", placeholder: "low" });
  readonly high = el("input", { class: "dimension-high", size: "6", placeholder: "high" });
  readonly log = el("input", { type: "checkbox", class: "dimension-log" });
  readonly integer = el("input", { type: "checkbox", class: "dimension-integer" });

  constructor(hypers: Hyperparameter[], onRemove: (d: Dimension) => void) {
    for (const h of hypers) if (h.name !== "trajectories") this.name.append(el("option", { value: h.name }, h.name));
    const remove = el("button", { type: "button", class: "secondary" }, "remove");
    remove.onclick = () => onRemove(this);
    this.element = el(
      "div",
      { class: "dimension" },
      this.name,
      el("label", { class: "grid-only" }, " values ", this.values),
      el(
        "span",
        { class: "random-only" },
        " from ",
        this.low,
        " to ",
        this.high,
        el("label", { class: "check" }, this.log, " log"),
        el("label", { class: "check" }, this.integer, " integer"),
      ),
      remove,
    );
  }

  /** The space's entry for this setting, as POST /api/sweeps takes it. */
  entry(method: string): unknown {
    if (method === "random") {
      const bound = (input: HTMLInputElement) => (input.value.trim() === "" ? input.value : Number(input.value));
      return { low: bound(this.low), high: bound(this.high), log: this.log.checked, integer: this.integer.checked };
    }
    return this.values.value
      .split(",")
      .map((v) => v.trim())
      .filter(Boolean)
      .map((v) => (v === "true" || v === "false" ? v === "true" : Number.isNaN(Number(v)) ? v : Number(v)));
  }
}

/** A sweep from the page: the algorithm and plant, grid or random, the settings swept and their values, runs
 * per point, the metric that ranks them; created (every point's settings checked first) and opened. */
export async function newSweepPage(root: HTMLElement): Promise<() => void> {
  const [plants, algorithms] = await Promise.all([api.plants(), api.algorithms()]);
  const name = el("input", { name: "name", value: "sweep", size: "24" });
  const plant = el("select", { name: "plant" });
  for (const p of plants) if (p.kind !== "rig") plant.append(el("option", { value: p.name }, p.title));
  const algorithm = el("select", { name: "algorithm" });
  for (const a of algorithms.filter((a) => a.installed))
    algorithm.append(el("option", { value: a.name }, `${a.name} — ${a.summary}`));
  const method = el(
    "select",
    { name: "method" },
    el("option", { value: "grid" }, "grid"),
    el("option", { value: "random" }, "random"),
  );
  const samples = el("input", { name: "samples", value: "20", size: "5" });
  const runs = el("input", { name: "runs", value: "3", size: "5" });
  const trajectories = el("input", { name: "trajectories", value: "", size: "6", placeholder: "paper's" });
  const metric = el("select", { name: "metric" });
  for (const [value, label] of [
    ["final", "final mean return"],
    ["auc", "mean return over the run"],
    ["time_to_5", "time to within 5% of near-optimal"],
  ] as [SweepMetric, string][])
    metric.append(el("option", { value }, label));
  const dims = el("div", { id: "sweep-dimensions" });
  const dimensions: Dimension[] = [];
  const hypers = (): Hyperparameter[] =>
    algorithms.find((a: AlgorithmInfo) => a.name === algorithm.value)?.hyperparameters[plant.value] ?? [];
  const remove = (d: Dimension) => {
    dimensions.splice(dimensions.indexOf(d), 1);
    d.element.remove();
  };
  const add = () => {
    const d = new Dimension(hypers(), remove);
    dimensions.push(d);
    dims.append(d.element);
    showMethod();
  };
  const showMethod = () => {
    form.dataset.method = method.value;
    samples.disabled = method.value !== "random";
  };
  const addButton = el("button", { type: "button", id: "add-dimension", class: "secondary" }, "add a setting");
  addButton.onclick = add;
  const form = el(
    "form",
    { id: "new-sweep" },
    el("h1", {}, "New sweep"),
    el("label", {}, "Name ", name, el("span", { class: "field-error", "data-for": "name" })),
    el("label", {}, "Plant ", plant, el("span", { class: "field-error", "data-for": "plant" })),
    el("label", {}, "Algorithm ", algorithm, el("span", { class: "field-error", "data-for": "algorithm" })),
    el(
      "label",
      {},
      "Search ",
      method,
      " points drawn ",
      samples,
      el("span", { class: "field-error", "data-for": "samples" }),
    ),
    el("label", {}, "Runs per point ", runs, el("span", { class: "field-error", "data-for": "runs" })),
    el("label", {}, "Trajectories ", trajectories, el("span", { class: "field-error", "data-for": "trajectories" })),
    el("label", {}, "Ranked by ", metric, el("span", { class: "field-error", "data-for": "metric" })),
    el(
      "fieldset",
      {},
      el("legend", {}, "Swept settings"),
      dims,
      addButton,
      el("span", { class: "field-error", "data-for": "space" }),
    ),
    el("p", { class: "form-error" }),
    el("button", { type: "submit", id: "create-sweep" }, "Create and start"),
  );
  const restart = () => {
    for (const d of [...dimensions]) remove(d);
    add();
  };
  algorithm.onchange = restart;
  plant.onchange = restart;
  method.onchange = showMethod;
  add();
  form.onsubmit = async (event) => {
    event.preventDefault();
    const space: Record<string, unknown> = {};
    for (const d of dimensions) space[d.name.value] = d.entry(method.value);
    try {
      const created = await api.createSweep({
        name: name.value,
        plant: plant.value,
        algorithm: algorithm.value,
        method: method.value as "grid" | "random",
        space,
        runs: Number(runs.value),
        metric: metric.value as SweepMetric,
        ...(method.value === "random" ? { samples: Number(samples.value) } : {}),
        ...(trajectories.value.trim() ? { trajectories: Number(trajectories.value) } : {}),
      });
      location.hash = `#/sweep/${created.id}`;
    } catch (error) {
      showErrors(form, error);
    }
  };
  root.append(form);
  return () => undefined;
}
