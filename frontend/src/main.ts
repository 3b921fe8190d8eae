import { api, type PlantSummary } from "./api";
import "./style.css";

function el<K extends keyof HTMLElementTagNameMap>(tag: K, text?: string): HTMLElementTagNameMap[K] {
  const node = document.createElement(tag);
  if (text !== undefined) node.textContent = text;
  return node;
}

function plantRow(plant: PlantSummary): HTMLTableRowElement {
  const row = el("tr");
  const dims = plant.state.map((s) => `${s.name} [${s.unit}]`).join(", ");
  for (const cell of [plant.title, dims, `${plant.ts * 1000} ms`, String(plant.gamma), String(plant.trial_steps)]) {
    row.append(el("td", cell));
  }
  row.dataset.plant = plant.name;
  return row;
}

async function main(): Promise<void> {
  const app = document.querySelector<HTMLDivElement>("#app");
  if (!app) return;
  const header = el("header");
  header.append(el("h1", "ER Lab"));
  const status = el("p", "connecting…");
  status.id = "status";
  header.append(status);
  app.append(header);

  const table = el("table");
  table.id = "plants";
  const head = el("tr");
  for (const title of ["Plant", "State", "Ts", "γ", "T"]) head.append(el("th", title));
  table.append(head);
  app.append(el("h2", "Plants"), table);

  try {
    const health = await api.health();
    status.textContent = `service ${health.status} · version ${health.version} · zenoh ${String(health.zenoh.state)}`;
    status.dataset.state = health.status;
    for (const plant of await api.plants()) table.append(plantRow(plant));
  } catch (error) {
    status.textContent = `service unreachable: ${String(error)}`;
    status.dataset.state = "error";
  }
}

void main();
