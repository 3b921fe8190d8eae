import { api, ApiError, type PlantSummary, type PolicyMap } from "../../api";
import { el } from "../../components/dom";
import { csvText, fileExports } from "../../components/exports";
import { drawMap } from "../../components/mapPlot";

/** At most this many visited states are marked on the policy map: the paper shows 10% of ~6 000, and more
 * hide the policy under them (issue 19, point 4). */
const MAX_MARKS = 600;

const label = (name: string, unit: string) => (unit ? `${name} [${unit}]` : name);

/** PNG of a map as drawn, and its grid as CSV: a row per cell, both state values and the cell's value. */
function mapExports(
  id: string,
  name: string,
  canvas: HTMLCanvasElement,
  map: PolicyMap,
  grid: number[][],
  value: string,
): HTMLElement {
  return fileExports(
    id,
    name,
    () => canvas.toDataURL("image/png"),
    () =>
      csvText(
        [map.names[0], map.names[1], value],
        grid.flatMap((row, i) => row.map((v, j) => [map.x[i], map.y[j], v])), // values[i][j] at (x[i], y[j])
      ),
  );
}

/** The greedy policy (one map per action component) and max-Q of the latest snapshot, or any stored one
 * (paper Fig. 13) over
 * two chosen state dimensions, the others held at values one sets, with the visited states thinned and
 * toggleable. Redrawn at most twice a second. */
export class PolicyMaps {
  readonly element: HTMLElement;
  private readonly maps = el(
    "div",
    { class: "maps" },
    el("p", { class: "empty" }, "No policy yet: the first snapshot comes after the first trajectory."),
  );
  private readonly pickers = el("div", { class: "controls map-pickers" });
  private readonly label = el("p", { class: "caption", id: "map-caption" }, "");
  private readonly showVisited = el("input", { type: "checkbox", id: "map-visited", checked: "" });
  private readonly held = el("span", { class: "map-held" });
  /** Which snapshot: empty for the latest (followed as new ones come), or the trajectory it was taken after. */
  private readonly snapshot = el("input", {
    id: "map-snapshot",
    type: "number",
    min: "0",
    step: "1",
    placeholder: "latest",
    size: "6",
    "aria-label": "policy snapshot after trajectory (empty: the latest)",
  });
  private plant: PlantSummary | undefined;
  private dims: [number, number] = [0, 1];
  private fixed: number[] = [];
  private timer: number | undefined;
  private dirty = false;

  constructor(
    private readonly sessionId: number,
    private readonly plantName: string,
  ) {
    this.showVisited.onchange = () => void this.refresh();
    this.snapshot.onchange = () => void this.refresh();
    this.element = el(
      "div",
      { class: "policy-maps" },
      el("h3", {}, "Policy and value"),
      el("div", { class: "controls" }, el("label", {}, "snapshot after trajectory ", this.snapshot)),
      this.pickers,
      this.maps,
      this.label,
    );
  }

  /** The dimension pickers, built once the plant's state is known: two axes, and a value for each other. */
  private async controls(): Promise<PlantSummary | undefined> {
    if (this.plant) return this.plant;
    const plant = (await api.plants()).find((p) => p.name === this.plantName);
    if (!plant) return undefined;
    this.plant = plant;
    this.fixed = plant.state.map(() => 0);
    const visited = el("label", { class: "check" }, this.showVisited, " visited states");
    if (plant.state.length <= 2) {
      this.pickers.replaceChildren(visited);
      return plant;
    }
    const selects: HTMLSelectElement[] = [];
    const axis = (name: string, which: 0 | 1) => {
      const select = el("select", { id: `map-${name}`, name: `map-${name}` });
      plant.state.forEach((s, d) => select.append(el("option", { value: String(d) }, label(s.name, s.unit))));
      select.value = String(this.dims[which]);
      select.onchange = () => {
        const chosen = Number(select.value);
        const previous = this.dims[which];
        const other = this.dims[1 - which];
        // picking the other axis' dimension swaps the two
        const next: [number, number] = [...this.dims];
        next[which] = chosen;
        next[1 - which] = chosen === other ? previous : other;
        this.dims = next;
        selects.forEach((s, i) => (s.value = String(this.dims[i])));
        this.buildHeld();
        void this.refresh();
      };
      selects.push(select);
      return el("label", {}, `${name} `, select);
    };
    this.pickers.replaceChildren(axis("horizontal", 0), axis("vertical", 1), this.held, visited);
    this.buildHeld();
    return plant;
  }

  /** A number field for each dimension not on an axis: the value it is held at in the maps. */
  private buildHeld(): void {
    const plant = this.plant;
    if (!plant) return;
    this.held.replaceChildren();
    plant.state.forEach((s, d) => {
      if (this.dims.includes(d)) return;
      const input = el("input", {
        type: "number",
        id: `map-fixed-${String(d)}`,
        step: "any",
        min: String(s.low),
        max: String(s.high),
        value: String(this.fixed[d]),
      });
      input.onchange = () => {
        const value = Number(input.value);
        if (!Number.isFinite(value) || value < s.low || value > s.high) {
          input.setCustomValidity(`between ${String(s.low)} and ${String(s.high)}`);
          input.reportValidity();
          return;
        }
        input.setCustomValidity("");
        this.fixed[d] = value;
        void this.refresh();
      };
      this.held.append(el("label", {}, `${label(s.name, s.unit)} held at `, input));
    });
  }

  async refresh(): Promise<void> {
    const plant = await this.controls().catch(() => undefined);
    let map: PolicyMap;
    const pinned = this.snapshot.value.trim() === "" ? null : Number(this.snapshot.value);
    try {
      map = await api.policy(this.sessionId, 60, this.dims, this.fixed.length > 0 ? this.fixed : null, pinned);
    } catch (error) {
      // "no policy yet" only when there is none; anything else is an error and says so (issue 29, point 4)
      const none = error instanceof ApiError && error.status === 404;
      const text =
        none && pinned !== null
          ? `No snapshot after trajectory ${String(pinned)}.`
          : none
            ? "No policy yet: the first snapshot comes after the first trajectory."
            : `The policy could not be loaded: ${error instanceof Error ? error.message : String(error)}`;
      this.maps.replaceChildren(el("p", { class: none ? "empty" : "error", id: "map-error" }, text));
      return;
    }
    const visited = this.showVisited.checked ? await this.visited(map) : { points: undefined, note: "" };
    if (!this.showVisited.checked) delete this.maps.dataset.marks;
    const xLabel = label(map.names[0], map.units[0]);
    const yLabel = label(map.names[1], map.units[1]);
    const boxes: HTMLElement[] = [];
    map.actions.forEach((grid, c) => {
      const box = el(
        "div",
        { class: "map-box" },
        el("h4", {}, `greedy ${label(map.action_names[c], map.action_units[c])}`),
      );
      const values = Array.from(new Set(map.action_set.map((a) => a[c])));
      const target = el("div", {});
      box.append(target);
      const canvas = drawMap(
        target,
        {
          x: map.x,
          y: map.y,
          values: grid,
          xLabel,
          yLabel,
          key: { kind: "discrete", values, unit: map.action_units[c] },
          points: visited.points,
        },
        {
          id: c === 0 ? "policy-map" : `policy-map-${String(c)}`,
          alt: `Greedy ${map.action_names[c]} after trajectory ${String(map.l)} over ${xLabel} and ${yLabel}: actions ${values.join(", ")} ${map.action_units[c]}`,
        },
      );
      canvas.dataset.l = String(map.l);
      canvas.dataset.signature = String(grid.flat().reduce((a, b, k) => a + b * ((k % 7) + 1), 0));
      const what = `greedy ${map.action_names[c]} after trajectory ${String(map.l)}`;
      box.append(mapExports(`policy-map-${String(c)}-export`, what, canvas, map, grid, map.action_names[c]));
      boxes.push(box);
    });
    const qBox = el("div", { class: "map-box" }, el("h4", {}, "max Q"));
    const qTarget = el("div", {});
    qBox.append(qTarget);
    const flat = map.q_max.flat();
    const qCanvas = drawMap(
      qTarget,
      { x: map.x, y: map.y, values: map.q_max, xLabel, yLabel, key: { kind: "continuous", label: "max Q" } },
      {
        id: "q-map",
        alt: `max Q after trajectory ${String(map.l)} over ${xLabel} and ${yLabel}: from ${Math.min(...flat).toFixed(1)} to ${Math.max(...flat).toFixed(1)}`,
      },
    );
    qCanvas.dataset.l = String(map.l);
    qBox.append(
      mapExports("q-map-export", `max Q after trajectory ${String(map.l)}`, qCanvas, map, map.q_max, "max_q"),
    );
    this.maps.replaceChildren(...boxes, qBox);
    const held =
      plant && plant.state.length > 2
        ? `; ${plant.state
            .map((s, d) => (map.dims.includes(d) ? "" : `${s.name} = ${String(map.fixed[d])}`))
            .filter(Boolean)
            .join(", ")}`
        : "";
    this.label.textContent = `after trajectory ${String(map.l)}${held}${visited.note}`;
  }

  /** Visited states on the map's two axes, thinned to at most MAX_MARKS (every k-th sample). */
  private async visited(map: PolicyMap): Promise<{ points: [number, number][] | undefined; note: string }> {
    try {
      // only what the dots draw: every stride-th state, its x alone (all samples with every column were
      // 4.35 MB for 36 000 to draw at most 600 dots)
      const { total } = await api.visitedStates(this.sessionId, 0, 1);
      const stride = Math.max(1, Math.ceil(total / MAX_MARKS));
      const page = await api.visitedStates(this.sessionId, 0, MAX_MARKS, stride);
      const points = page.samples.x.map((x): [number, number] => [x[map.dims[0]], x[map.dims[1]]]);
      this.maps.dataset.marks = String(points.length);
      return { points, note: `; dots: 1 in ${String(stride)} of ${String(total)} visited states` };
    } catch {
      return { points: undefined, note: "" };
    }
  }

  /** A new snapshot was stored: redraw soon, once for any number of snapshots in half a second. */
  schedule(): void {
    if (this.snapshot.value.trim() !== "") return; // a snapshot picked by the user stays on screen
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
