import type uPlot from "uplot";
import { el } from "./dom";

export function slug(text: string): string {
  return (
    text
      .replace(/[^a-z0-9]+/gi, "-")
      .replace(/^-|-$/g, "")
      .toLowerCase() || "chart"
  );
}

/** Save ``href`` (a data: or blob: URL) as a file called ``name``. */
export function download(name: string, href: string): void {
  const a = el("a", { href, download: name });
  document.body.append(a);
  a.click();
  a.remove();
  if (href.startsWith("blob:")) setTimeout(() => URL.revokeObjectURL(href), 10_000);
}

export function downloadText(name: string, text: string, type = "text/csv"): void {
  download(name, URL.createObjectURL(new Blob([text], { type })));
}

function csvCell(value: unknown): string {
  if (value === null || value === undefined) return "";
  const text =
    typeof value === "string" || typeof value === "number" || typeof value === "boolean"
      ? String(value)
      : JSON.stringify(value);
  return /[",\n]/.test(text) ? `"${text.replace(/"/g, '""')}"` : text;
}

export function csvText(header: string[], rows: unknown[][]): string {
  return [header, ...rows].map((r) => r.map(csvCell).join(",")).join("\n") + "\n";
}

/** A uPlot's data as CSV: a column per series (its label), a row per x. */
export function plotCsv(plot: uPlot): string {
  const labels = plot.series.map((s, i) => (typeof s.label === "string" ? s.label : `series ${String(i)}`));
  const xs = plot.data[0] as ArrayLike<number>;
  const rows = Array.from({ length: xs.length }, (_, r) => plot.data.map((column) => column[r]));
  return csvText(labels, rows);
}

/** "PNG" and "CSV" buttons: the picture as drawn (``png``: a data URL) and the numbers behind it. */
export function fileExports(
  id: string,
  name: string,
  png: () => string | undefined,
  csv: () => string | undefined,
): HTMLElement {
  const picture = el("button", { id: `${id}-png`, type: "button", class: "small" }, "PNG");
  picture.onclick = () => {
    const url = png();
    if (url) download(`${slug(name)}.png`, url);
  };
  const table = el("button", { id: `${id}-csv`, type: "button", class: "small" }, "CSV");
  table.onclick = () => {
    const text = csv();
    if (text !== undefined) downloadText(`${slug(name)}.csv`, text);
  };
  picture.setAttribute("aria-label", `download ${name} as PNG`);
  table.setAttribute("aria-label", `download ${name} as CSV`);
  return el("span", { class: "chart-exports" }, picture, table);
}

/** PNG and CSV of a chart; ``current`` gives the plot on screen when clicked (a chart is redrawn often),
 * ``csv`` the numbers (by default the plot's own series). */
export function chartExports(
  id: string,
  name: string,
  current: () => uPlot | undefined,
  csv: (plot: uPlot) => string = plotCsv,
): HTMLElement {
  return fileExports(
    id,
    name,
    () => current()?.ctx.canvas.toDataURL("image/png"),
    () => {
      const plot = current();
      return plot ? csv(plot) : undefined;
    },
  );
}
