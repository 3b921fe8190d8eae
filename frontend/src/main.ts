import { api, ApiError, ingestText } from "./api";
import { destroyDetachedPlots } from "./components/charts";
import { connection } from "./components/connection";
import { el } from "./components/dom";
import { comparePage } from "./pages/compare";
import { experimentPage, experimentsPage } from "./pages/experiment";
import { newExperimentPage } from "./pages/newExperiment";
import { newSessionPage } from "./pages/newSession";
import { rigsPage } from "./pages/rigs";
import { sessionPage } from "./pages/session/index";
import { sessionsPage } from "./pages/sessions";
import { newSweepPage } from "./pages/newSweep";
import { sweepPage, sweepsPage } from "./pages/sweeps";
import "./style.css";

let cleanup: () => void = () => undefined;
let generation = 0;

async function render(
  view: HTMLElement,
  page: string | undefined,
  arg: string | undefined,
  query: URLSearchParams,
): Promise<() => void> {
  if (page === "session" && arg) return sessionPage(view, Number(arg));
  if (page === "experiment" && arg) return experimentPage(view, Number(arg));
  if (page === "experiments") return experimentsPage(view);
  if (page === "new") return newSessionPage(view, query);
  if (page === "new-experiment") return newExperimentPage(view);
  if (page === "rigs") return rigsPage(view);
  if (page === "sweeps") return sweepsPage(view);
  if (page === "new-sweep") return newSweepPage(view);
  if (page === "sweep" && arg) return sweepPage(view, Number(arg));
  if (page === "compare") return comparePage(view, query);
  return sessionsPage(view, query);
}

async function route(): Promise<void> {
  // Pages render asynchronously; when the route changes while one is still loading, only the newest may
  // stay on screen (two renders of one page would give two elements with the same id).
  const mine = ++generation;
  cleanup();
  cleanup = () => undefined;
  const main = document.querySelector<HTMLElement>("main");
  if (!main) return;
  // a region that may scroll sideways is reachable by keyboard (axe: scrollable-region-focusable)
  const view = el("div", { class: "view", tabindex: "0", role: "region", "aria-label": "page" });
  main.replaceChildren(view);
  destroyDetachedPlots(); // the charts of the page just replaced
  const hash = location.hash || "#/sessions";
  // "#/sessions?status=running": the page and its argument, then the query the page keeps its state in
  const [path, search = ""] = hash.split("?");
  const [, page, arg] = path.split("/");
  try {
    const done = await render(view, page, arg, new URLSearchParams(search));
    if (mine !== generation) {
      done();
      view.remove();
      return;
    }
    cleanup = done;
    // each tab says which page it is (in the tab bar, the history and a screen reader's announcement)
    const heading = view.querySelector("h1")?.textContent?.trim();
    document.title = heading ? `${heading} · ER Lab` : "ER Lab";
  } catch (error) {
    if (mine === generation) view.append(...notLoaded(error));
  }
}

/** A page that could not load (an unknown id, the lab gone): what happened in words, and the way back
 * (issue 29, point 9: a raw "Error: …" and no way back). */
function notLoaded(error: unknown): HTMLElement[] {
  const missing = error instanceof ApiError && error.status === 404;
  document.title = `${missing ? "Not found" : "Could not load"} · ER Lab`;
  return [
    el("h1", {}, missing ? "Not found" : "This page could not be loaded"),
    el("p", { class: "error", id: "page-error" }, error instanceof Error ? error.message : String(error)),
    el("p", {}, el("a", { href: "#/sessions", id: "back-to-runs" }, "← back to the runs")),
  ];
}

/** Keys for the main tasks: "/" searches the runs, "n" starts a new session, "g" then "r", "e" or "s" goes
 * to the runs, experiments or sweeps; none while typing in a field. */
function shortcuts(): void {
  let go = false;
  document.addEventListener("keydown", (event) => {
    const target = event.target as HTMLElement | null;
    if (event.ctrlKey || event.metaKey || event.altKey) return;
    if (target && (target.isContentEditable || ["INPUT", "TEXTAREA", "SELECT"].includes(target.tagName))) return;
    if (go) {
      go = false;
      const to = { r: "#/sessions", e: "#/experiments", s: "#/sweeps" }[event.key];
      if (to) location.hash = to;
      return;
    }
    if (event.key === "g") go = true;
    else if (event.key === "n") location.hash = "#/new";
    else if (event.key === "/") {
      const search = document.querySelector<HTMLInputElement>("#search");
      if (search) {
        event.preventDefault();
        search.focus();
      } else location.hash = "#/sessions";
    }
  });
}

async function start(): Promise<void> {
  const app = document.querySelector<HTMLDivElement>("#app");
  if (!app) return;
  const status = el("span", { id: "status" }, "connecting…");
  const skip = el("a", { href: "#main", class: "skip-link", id: "skip-link" }, "Skip to the page");
  skip.onclick = (event) => {
    event.preventDefault(); // the hash is the router's: move the focus, not the page
    document.querySelector<HTMLElement>("main .view")?.focus();
  };
  app.append(
    skip,
    el(
      "header",
      {},
      el("a", { href: "#/sessions", class: "brand" }, "ER Lab"),
      el(
        "nav",
        {},
        el("a", { href: "#/sessions" }, "Sessions"),
        el("a", { href: "#/new" }, "New session"),
        el("a", { href: "#/experiments" }, "Experiments"),
        el("a", { href: "#/new-experiment" }, "New experiment"),
        el("a", { href: "#/sweeps" }, "Sweeps"),
        el("a", { href: "#/rigs" }, "Rigs"),
      ),
      status,
    ),
    connection.banner,
    el("main"),
  );
  // back after an outage: the page is rebuilt from the server's state now (a run that was running may be
  // interrupted, its buttons others, its charts further on)
  connection.onRegained(() => void route());
  await showHealth(status);
  // the header follows the service: its load and problems change while a page stays open
  window.setInterval(() => void showHealth(status), HEALTH_EVERY_MS);
  window.addEventListener("hashchange", () => void route());
  shortcuts();
  await route();
}

const HEALTH_EVERY_MS = 2000;

async function showHealth(status: HTMLElement): Promise<void> {
  try {
    const health = await api.health();
    status.textContent =
      `service ${health.status} · v${health.version} · workers ${health.workers?.size ?? "?"}` +
      (health.workers?.ingest ? ` · ${ingestText(health.workers.ingest)}` : "") +
      (health.problems ? ` · ${health.problems.join("; ")}` : "");
    status.dataset.state = health.status;
  } catch (error) {
    status.textContent = `service unreachable: ${String(error)}`;
    status.dataset.state = "error";
    connection.lose("the service does not answer");
  }
}

void start();
