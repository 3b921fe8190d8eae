import { api } from "./api";
import { el } from "./components/dom";
import { experimentPage, newExperimentPage } from "./pages/experiment";
import { newSessionPage } from "./pages/newSession";
import { sessionPage } from "./pages/session";
import { sessionsPage } from "./pages/sessions";
import "./style.css";

let cleanup: () => void = () => undefined;

async function route(): Promise<void> {
  cleanup();
  cleanup = () => undefined;
  const main = document.querySelector<HTMLElement>("main");
  if (!main) return;
  main.replaceChildren();
  const hash = location.hash || "#/sessions";
  const [, page, arg] = hash.split("/");
  try {
    if (page === "session" && arg) cleanup = await sessionPage(main, Number(arg));
    else if (page === "experiment" && arg) cleanup = await experimentPage(main, Number(arg));
    else if (page === "new") cleanup = await newSessionPage(main);
    else if (page === "new-experiment") cleanup = await newExperimentPage(main);
    else cleanup = await sessionsPage(main);
  } catch (error) {
    main.append(el("p", { class: "error" }, `could not load this page: ${String(error)}`));
  }
}

async function start(): Promise<void> {
  const app = document.querySelector<HTMLDivElement>("#app");
  if (!app) return;
  const status = el("span", { id: "status" }, "connecting…");
  app.append(
    el("header", {}, el("a", { href: "#/sessions", class: "brand" }, "ER Lab"), el("nav", {}, el("a", { href: "#/sessions" }, "Sessions"), el("a", { href: "#/new" }, "New session"), el("a", { href: "#/new-experiment" }, "New experiment")), status),
    el("main"),
  );
  try {
    const health = await api.health();
    status.textContent = `service ${health.status} · v${health.version} · workers ${health.workers.size}`;
    status.dataset.state = health.status;
  } catch (error) {
    status.textContent = `service unreachable: ${String(error)}`;
    status.dataset.state = "error";
  }
  window.addEventListener("hashchange", () => void route());
  await route();
}

void start();
