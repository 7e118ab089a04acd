// The console's shell: the navigation, the emergency stop (always visible, latched until
// cleared), the banner naming a service that is down, and the pages behind #record, #data,
// #train, #robots and #auth.
import { explain, gateway, health, listeners } from "./api";
import { authPage } from "./auth";
import { dataPage } from "./data";
import { recordPage } from "./record";
import { robotsPage } from "./robots";
import { trainPage } from "./train";
import { $, type Page } from "./ui";

const PAGES: Record<string, Page> = { record: recordPage, data: dataPage, train: trainPage, robots: robotsPage, auth: authPage };
let unmount = () => {};

function show() {
  const name = location.hash.replace(/^#/, "") || "record";
  const page = PAGES[name] ?? recordPage;
  unmount();
  $("estop-message").textContent = "";
  const root = $("page");
  root.replaceChildren();
  root.dataset.page = name;
  for (const a of document.querySelectorAll<HTMLAnchorElement>("nav a")) a.classList.toggle("active", a.hash === `#${name}`);
  unmount = page(root);
}

function latched(on: boolean) {
  $("estop-banner").hidden = !on;
  document.body.classList.toggle("estopped", on);
}

async function estop() {
  const msg = $("estop-message");
  try {
    const s = await gateway.emergencyStop({ reason: "console emergency stop" });
    latched(s.emergencyStopped);
    msg.textContent = "";
  } catch (e) {
    msg.textContent = explain(e, "RobotGateway.EmergencyStop");
  }
}

async function clearEstop() {
  const msg = $("estop-message");
  try {
    const s = await gateway.clearEmergencyStop({});
    latched(s.emergencyStopped);
    msg.textContent = "";
  } catch (e) {
    msg.textContent = explain(e, "RobotGateway.ClearEmergencyStop");
  }
}

async function pollStatus() {
  try {
    const s = await gateway.getStatus({});
    latched(s.emergencyStopped);
  } catch {
    // The health banner names the gateway when it is down.
  }
}

async function pollHealth() {
  const banner = $("health-banner");
  try {
    const rows = await health();
    const down = rows.filter((r) => r.status.startsWith("UNREACHABLE"));
    banner.hidden = down.length === 0;
    banner.textContent = down.map((r) => `${r.service} (${r.address}) is down: ${r.status.replace(/^UNREACHABLE: /, "")}`).join("; ") + (down.length ? "; retrying every 2 s" : "");
    const notServing = rows.filter((r) => r.status === "NOT_SERVING").map((r) => r.service);
    $("health-note").textContent = notServing.length ? `${notServing.join(", ")}: NOT_SERVING${notServing.includes("predictor") ? " (no model promoted yet)" : ""}` : "";
  } catch {
    banner.hidden = false;
    banner.textContent = "the console server is down; retrying every 2 s";
  }
}
listeners.serviceDown = () => void pollHealth();

$("estop").addEventListener("click", estop);
$("estop-clear").addEventListener("click", clearEstop);
window.addEventListener("hashchange", show);
show();
void pollStatus();
void pollHealth();
setInterval(pollStatus, 1000);
setInterval(pollHealth, 2000);
