import { axisBottom, axisLeft, axisRight } from "d3-axis";
import { scaleLinear, scaleSequential } from "d3-scale";
import { interpolateRdBu, interpolateViridis } from "d3-scale-chromatic";
import { select } from "d3-selection";

const SVG = "http://www.w3.org/2000/svg";
const MARGIN = { top: 8, right: 8, bottom: 40, left: 56 };

/** How the cells of a map are coloured and what its colour key says. */
export type MapKey =
  | { kind: "discrete"; values: number[]; unit: string } // the discrete actions, one swatch each
  | { kind: "continuous"; label: string }; // a continuous scale (max-Q) with a colour bar

export interface MapData {
  /** Cell centres along the horizontal and vertical axes. */
  x: number[];
  y: number[];
  /** values[i][j] at (x[i], y[j]). */
  values: number[][];
  xLabel: string;
  yLabel: string;
  key: MapKey;
  /** Visited states to mark, as (horizontal, vertical) pairs; drawn over the cells. */
  points?: [number, number][];
}

/** A colour for each value: the discrete actions on a diverging scale (most negative red, zero white, most
 * positive blue), the continuous ones on viridis. */
function colourOf(key: MapKey, values: number[][]): (v: number) => string {
  if (key.kind === "discrete") {
    const top = Math.max(...key.values.map(Math.abs)) || 1;
    // RdBu runs from red (0) to blue (1): −top → red, 0 → white, +top → blue
    return (v) => interpolateRdBu(0.5 + (0.42 * v) / top);
  }
  const flat = values.flat();
  const scale = scaleSequential(interpolateViridis).domain([Math.min(...flat), Math.max(...flat)]);
  return (v) => scale(v);
}

/** A map (paper Fig. 13) as a canvas of cells framed by d3 axes with the state's names and units, and its
 * colour key beside it: swatches of the discrete actions, or a colour bar with its own axis. The canvas keeps
 * the ``id`` given (tests and screen readers find it) and carries a text alternative. */
export function drawMap(
  target: HTMLElement,
  data: MapData,
  { id, alt, size = 300 }: { id: string; alt: string; size?: number },
): HTMLCanvasElement {
  const width = size + MARGIN.left + MARGIN.right;
  const height = size + MARGIN.top + MARGIN.bottom;
  const canvas = document.createElement("canvas");
  canvas.id = id;
  canvas.width = size;
  canvas.height = size;
  canvas.setAttribute("role", "img");
  canvas.setAttribute("aria-label", alt);
  canvas.className = "map-cells";
  canvas.style.left = `${String(MARGIN.left)}px`;
  canvas.style.top = `${String(MARGIN.top)}px`;

  const colour = colourOf(data.key, data.values);
  const ctx = canvas.getContext("2d");
  const n = data.x.length;
  const m = data.y.length;
  if (ctx) {
    const cw = size / n;
    const ch = size / m;
    for (let i = 0; i < n; i++) {
      for (let j = 0; j < m; j++) {
        ctx.fillStyle = colour(data.values[i][j]);
        ctx.fillRect(i * cw, size - (j + 1) * ch, Math.ceil(cw), Math.ceil(ch)); // y upwards
      }
    }
  }
  // the axes span the cell centres' range, as the grid does
  const sx = scaleLinear()
    .domain([data.x[0], data.x[n - 1]])
    .range([0, size]);
  const sy = scaleLinear()
    .domain([data.y[0], data.y[m - 1]])
    .range([size, 0]);
  if (ctx && data.points) {
    ctx.fillStyle = "rgba(20, 20, 20, 0.55)";
    for (const [px, py] of data.points) {
      ctx.beginPath();
      ctx.arc(sx(px), sy(py), 1.6, 0, 2 * Math.PI);
      ctx.fill();
    }
  }
  const svg = select(document.createElementNS(SVG, "svg"))
    .attr("width", width)
    .attr("height", height)
    .attr("class", "map-axes")
    .attr("aria-hidden", "true");
  svg
    .append("g")
    .attr("transform", `translate(${String(MARGIN.left)},${String(MARGIN.top + size)})`)
    .call(axisBottom(sx).ticks(6));
  svg
    .append("g")
    .attr("transform", `translate(${String(MARGIN.left)},${String(MARGIN.top)})`)
    .call(axisLeft(sy).ticks(6));
  svg
    .append("text")
    .attr("x", MARGIN.left + size / 2)
    .attr("y", height - 6)
    .attr("text-anchor", "middle")
    .attr("class", "axis-label")
    .text(data.xLabel);
  svg
    .append("text")
    .attr("transform", `translate(14,${String(MARGIN.top + size / 2)}) rotate(-90)`)
    .attr("text-anchor", "middle")
    .attr("class", "axis-label")
    .text(data.yLabel);

  const plot = document.createElement("div");
  plot.className = "map-plot";
  plot.style.width = `${String(width)}px`;
  plot.style.height = `${String(height)}px`;
  plot.append(canvas, svg.node() as SVGSVGElement);
  const figure = document.createElement("div");
  figure.className = "map-figure";
  figure.append(plot, colourKey(data.key, data.values, colour, size));
  target.replaceChildren(figure);
  return canvas;
}

/** The key beside a map: one swatch per discrete action, or a vertical colour bar with a d3 axis. */
function colourKey(key: MapKey, values: number[][], colour: (v: number) => string, size: number): Element {
  if (key.kind === "discrete") {
    const list = document.createElement("ul");
    list.className = "map-key";
    for (const v of [...key.values].sort((a, b) => b - a)) {
      const item = document.createElement("li");
      const swatch = document.createElement("span");
      swatch.className = "swatch";
      swatch.style.background = colour(v);
      item.append(swatch, `${v > 0 ? "+" : ""}${String(v)} ${key.unit}`);
      list.append(item);
    }
    return list;
  }
  const flat = values.flat();
  const lo = Math.min(...flat);
  const hi = Math.max(...flat);
  const barHeight = size;
  const svg = select(document.createElementNS(SVG, "svg"))
    .attr("width", 84)
    .attr("height", barHeight + MARGIN.top + MARGIN.bottom)
    .attr("class", "map-key")
    .attr("role", "img")
    .attr("aria-label", `${key.label}: from ${lo.toFixed(1)} to ${hi.toFixed(1)}`);
  const gradientId = `gradient-${Math.random().toString(36).slice(2)}`;
  const gradient = svg
    .append("defs")
    .append("linearGradient")
    .attr("id", gradientId)
    .attr("x1", 0)
    .attr("y1", 1)
    .attr("x2", 0)
    .attr("y2", 0);
  for (let k = 0; k <= 10; k++) {
    gradient
      .append("stop")
      .attr("offset", k / 10)
      .attr("stop-color", colour(lo + ((hi - lo) * k) / 10));
  }
  svg
    .append("rect")
    .attr("x", 4)
    .attr("y", MARGIN.top)
    .attr("width", 14)
    .attr("height", barHeight)
    .attr("fill", `url(#${gradientId})`);
  const scale = scaleLinear().domain([lo, hi]).range([barHeight, 0]);
  svg
    .append("g")
    .attr("transform", `translate(18,${String(MARGIN.top)})`)
    .call(axisRight(scale).ticks(6));
  svg
    .append("text")
    .attr("x", 4)
    .attr("y", barHeight + MARGIN.top + 24)
    .attr("class", "axis-label")
    .text(key.label);
  return svg.node() as SVGSVGElement;
}
