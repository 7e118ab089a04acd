// Robots: the workspace map and the team from the gateway, a structure's plan as grids before it
// is built, build / pause / resume / cancel with the job's live events, faults and reset for
// drills, and manual mode as the tablet has it. The emergency stop is in the header (main.ts),
// on every page.
import { type JobEvent, Job_State, type Job, MapBlock_Area, Robot_State, type TeamStatus, InjectFaultRequest_When, Robot_Kind, BlockEvent_Kind, Task_Kind, Task_State, MaterialEvent_Kind, ManualSession_State, type ManualSession } from "../../gen/robotteam/v1/gateway_pb";
import { timestampMs } from "@bufbuild/protobuf/wkt";
import { explain, gateway, predictor } from "./api";
import { parseGrid, renderLevels, symbolOf } from "./grid";
import { loadSpec, spec } from "./record";
import { field, h, type Page, setMessage } from "./ui";

// Event latencies (ms from the gateway's event time to the event on screen), read by
// tests and the benchmark script.
declare global { interface Window { __console: { eventLatencies: number[]; events: number } } }
window.__console = window.__console ?? { eventLatencies: [], events: 0 };


function describeEvent(ev: JobEvent): string {
  const k = ev.kind;
  switch (k.case) {
    case "jobState": return `job ${Job_State[k.value]}`;
    case "task": {
      const t = k.value;
      const a = t.action;
      return `task ${t.index} ${Task_Kind[t.kind]} ${Task_State[t.state]} ${t.robot}${a ? ` ${a.block} (${a.level},${a.row},${a.col})` : ""}${t.error ? `: ${t.error}` : ""}`;
    }
    case "block": {
      const b = k.value;
      const a = b.action;
      return `block ${b.blockId} ${BlockEvent_Kind[b.kind]} by ${b.robot}${a ? ` at (${a.level},${a.row},${a.col})` : ""}`;
    }
    case "error": return `error: ${k.value}`;
    case "material": return `material ${MaterialEvent_Kind[k.value.kind]}: ${k.value.message}`;
    case "robotPose": return `pose ${k.value.robot}`;
    default: return "event";
  }
}

export const robotsPage: Page = (root) => {
  const abort = new AbortController();
  const message = h("div", { id: "robots-message", class: "message" });
  const robots = h("tbody", { id: "robots-rows" });
  const construction = h("div", { id: "robots-construction", class: "compact" });
  const materialInfo = h("div", { id: "robots-material" });
  const map = document.createElementNS("http://www.w3.org/2000/svg", "svg");
  map.id = "robots-map";
  map.setAttribute("viewBox", "0 0 100 60");
  const gridInput = h("input", { id: "build-grid", size: 40, placeholder: "xox../...../.....|.x.../...../....." });
  const planView = h("div", { id: "plan-view", class: "compact" });
  const planInfo = h("div", { id: "plan-info" });
  const jobInfo = h("div", { id: "job-info" });
  const events = h("ul", { id: "job-events", class: "events" });
  const camera = h("img", { id: "camera-frame", alt: "overhead camera frame", hidden: true });
  const arCanvas = h("canvas", { id: "ar-view", hidden: true });
  const arInfo = h("div", { id: "ar-info" });
  const manualInfo = h("div", { id: "manual-info" });
  const restockInputs = spec.blockTypes.map((b) => h("input", { id: `restock-${b.name}`, type: "number", min: 0, value: "0", "data-block": b.name }));
  const manualLevels = h("div", { id: "manual-levels" });
  let job: Job | null = null;
  let poses = new Map<string, { x: number; y: number }>();
  let lastStatus: TeamStatus | null = null;
  let mapQueued = false;
  let followed = "";
  let session: ManualSession | null = null;

  function drawMap(s: TeamStatus) {
    const pts: Array<{ x: number; y: number }> = [];
    for (const b of s.map?.blocks ?? []) if (b.pose) pts.push(b.pose);
    for (const r of s.robots) if (r.pose) pts.push(poses.get(r.name) ?? r.pose);
    if (pts.length === 0) { map.replaceChildren(); return; }
    const xs = pts.map((p) => p.x), ys = pts.map((p) => p.y);
    const minX = Math.min(...xs) - 0.1, maxX = Math.max(...xs) + 0.1, minY = Math.min(...ys) - 0.1, maxY = Math.max(...ys) + 0.1;
    const sc = Math.min(100 / (maxX - minX), 60 / (maxY - minY));
    const X = (x: number) => (x - minX) * sc, Y = (y: number) => 60 - (y - minY) * sc;
    const ns = "http://www.w3.org/2000/svg";
    const kids: Element[] = [];
    for (const b of s.map?.blocks ?? []) {
      if (!b.pose) continue;
      const e = document.createElementNS(ns, b.block === "CYLINDER" ? "circle" : "rect");
      const size = 1.6;
      if (b.block === "CYLINDER") { e.setAttribute("cx", String(X(b.pose.x))); e.setAttribute("cy", String(Y(b.pose.y))); e.setAttribute("r", String(size / 2)); }
      else { e.setAttribute("x", String(X(b.pose.x) - size / 2)); e.setAttribute("y", String(Y(b.pose.y) - size / 2)); e.setAttribute("width", String(size)); e.setAttribute("height", String(size)); }
      e.setAttribute("class", `map-block area-${MapBlock_Area[b.area].toLowerCase()}${b.stale ? " stale" : ""}`);
      kids.push(e);
    }
    for (const r of s.robots) {
      const p = poses.get(r.name) ?? r.pose;
      if (!p) continue;
      const g = document.createElementNS(ns, "g");
      const c = document.createElementNS(ns, r.kind === Robot_Kind.ARM ? "rect" : "circle");
      if (r.kind === Robot_Kind.ARM) { c.setAttribute("x", String(X(p.x) - 2)); c.setAttribute("y", String(Y(p.y) - 2)); c.setAttribute("width", "4"); c.setAttribute("height", "4"); }
      else { c.setAttribute("cx", String(X(p.x))); c.setAttribute("cy", String(Y(p.y))); c.setAttribute("r", "2.2"); }
      c.setAttribute("class", `map-robot state-${Robot_State[r.state].toLowerCase()}`);
      const t = document.createElementNS(ns, "text");
      t.setAttribute("x", String(X(p.x) + 2.5)); t.setAttribute("y", String(Y(p.y) - 2.5)); t.setAttribute("class", "map-label");
      t.textContent = r.name.replace("robots/", "");
      g.append(c, t);
      kids.push(g);
    }
    map.replaceChildren(...kids);
  }

  function drawConstruction(grid: string) {
    let cells;
    try { cells = parseGrid(spec, grid || "...../...../....."); } catch { return; }
    renderLevels(spec, construction, (l, r, c, el) => {
      const b = cells[l][r][c];
      if (b) { el.classList.add("placed", `block-${symbolOf(spec, b) === "o" ? "cylinder" : "cube"}`); el.textContent = symbolOf(spec, b); }
    }, "construction");
    construction.dataset.grid = grid;
  }

  function onStatus(s: TeamStatus) {
    lastStatus = s;
    // A build started elsewhere (rtctl, another console) is followed too.
    if (s.activeJob && s.activeJob !== followed) {
      const name = s.activeJob;
      void follow(name);
      void gateway.getJob({ name }).then((j) => { if (followed === name) { job = j; drawJob(); } }, () => {});
    }
    robots.replaceChildren(...s.robots.map((r) => h("tr", { "data-robot": r.name },
      h("td", {}, r.name), h("td", {}, Robot_Kind[r.kind]), h("td", { class: `state state-${Robot_State[r.state].toLowerCase()}` }, Robot_State[r.state]),
      h("td", {}, `${Math.round(r.battery * 100)} %`), h("td", {}, r.currentTask), h("td", {}, r.fault),
      h("td", {}, h("button", { class: "fault-button", onclick: () => fault(r.name) }, "Fault now")))));
    drawConstruction(s.constructionGrid);
    const m = s.material;
    materialInfo.textContent = m ? `Material area: ${Object.entries(m.available).map(([k, v]) => `${v} ${k}`).join(", ") || "empty"}; ${m.freePlaces} free places${m.waitingFor ? `; ${m.waitingFor}` : ""}` : "";
    drawMap(s);
  }

  async function refresh() {
    try { onStatus(await gateway.getStatus({})); } catch (e) { setMessage(message, explain(e, "RobotGateway.GetStatus"), "error"); }
  }

  async function fault(robot: string) {
    try {
      onStatus(await gateway.injectFault({ robot, when: InjectFaultRequest_When.NOW }));
      setMessage(message, `${robot}: fault injected (Reset workspace brings every robot home healthy)`, "ok");
    } catch (e) { setMessage(message, explain(e, "RobotGateway.InjectFault"), "error"); }
  }

  async function showPlan() {
    const grid = gridInput.value.trim();
    try {
      const r = await predictor.plan({ grid });
      const p = r.plan!;
      const order = new Map(p.steps.map((s, i) => [`${s.action!.level}-${s.action!.row}-${s.action!.col}`, i + 1]));
      renderLevels(spec, planView, (l, rr, c, el) => {
        const n = order.get(`${l}-${rr}-${c}`);
        if (n) { el.classList.add("placed", "plan-step"); el.textContent = String(n); el.title = p.steps[n - 1].action!.block; if (p.steps[n - 1].action!.block === "CYLINDER") el.classList.add("block-cylinder"); else el.classList.add("block-cube"); }
      }, "plan");
      planInfo.textContent = `Plan by ${p.model}: ${p.steps.length} steps, log-likelihood ${p.logLikelihood.toFixed(2)}. Numbers are the order of placement.`;
    } catch (e) { planInfo.textContent = explain(e, "Predictor.Plan"); }
  }

  function drawJob() {
    if (!job) { jobInfo.textContent = "No job followed."; return; }
    const r = job.report;
    jobInfo.textContent = `${job.name}: ${Job_State[job.state]}${job.waitingFor ? ` (${job.waitingFor})` : ""}${job.error ? `: ${job.error}` : ""}` +
      (r ? `; placed ${r.placed} of ${r.total}` : "") + (job.constructionGrid ? `; construction ${job.constructionGrid}` : "");
    jobInfo.dataset.state = Job_State[job.state];
  }

  async function follow(name: string) {
    followed = name;
    events.replaceChildren();
    const opened = Date.now();
    try {
      for await (const ev of gateway.streamJobEvents({ name, includePoses: true }, { signal: abort.signal })) {
        if (followed !== name) return;
        if (ev.kind.case === "robotPose") {
          const p = ev.kind.value.pose;
          if (p) poses.set(ev.kind.value.robot, p);
          // Poses come many a second: the map is redrawn at most once a frame.
          if (lastStatus && !mapQueued) {
            mapQueued = true;
            requestAnimationFrame(() => { mapQueued = false; if (lastStatus) drawMap(lastStatus); });
          }
          continue;
        }
        const li = h("li", { "data-kind": ev.kind.case ?? "" }, `#${ev.sequence} t=${ev.simTimeS.toFixed(1)} s ${describeEvent(ev)}`);
        events.prepend(li);
        while (events.childElementCount > 300) events.lastElementChild!.remove();
        // Measured at the next frame, when the event is on screen.
        // Only live events count: those sent after the stream opened (not the replayed start).
        if (ev.time && timestampMs(ev.time) > opened) { const sent = timestampMs(ev.time); requestAnimationFrame(() => window.__console.eventLatencies.push(Date.now() - sent)); }
        window.__console.events++;
        if (ev.constructionGrid) drawConstruction(ev.constructionGrid);
        if (job && ev.kind.case === "jobState") { job.state = ev.kind.value; drawJob(); }
      }
      const ended = await gateway.getJob({ name });
      if (followed !== name) return;
      job = ended;
      drawJob();
      void refresh();
    } catch (e) {
      if (!abort.signal.aborted) setMessage(message, explain(e, "RobotGateway.StreamJobEvents"), "error");
    }
  }

  async function jobCall(what: "build" | "pause" | "resume" | "cancel") {
    try {
      if (what === "build") {
        poses = new Map();
        job = await gateway.build({ grid: gridInput.value.trim() });
        drawJob();
        void follow(job.name);
        setMessage(message, `Build queued as ${job.name}`, "ok");
        return;
      }
      if (!job) { setMessage(message, "No job to " + what, "error"); return; }
      const name = job.name;
      job = what === "pause" ? await gateway.pauseJob({ name }) : what === "resume" ? await gateway.resumeJob({ name }) : await gateway.cancelJob({ name });
      drawJob();
    } catch (e) {
      const m = { build: "Build", pause: "PauseJob", resume: "ResumeJob", cancel: "CancelJob" }[what];
      setMessage(message, explain(e, `RobotGateway.${m}`), "error");
    }
  }

  async function resetWorkspace() {
    try { onStatus(await gateway.resetWorkspace({})); setMessage(message, "Workspace reset: the construction area is empty.", "ok"); }
    catch (e) { setMessage(message, explain(e, "RobotGateway.ResetWorkspace"), "error"); }
  }

  async function restock() {
    const material: Record<string, number> = {};
    for (const el of restockInputs) if (Number(el.value)) material[el.dataset.block!] = Number(el.value);
    try {
      onStatus(await gateway.restock({ material }));
      setMessage(message, `Restocked ${Object.entries(material).map(([k, v]) => `${v} ${k}`).join(", ") || "nothing"}`, "ok");
    } catch (e) { setMessage(message, explain(e, "RobotGateway.Restock"), "error"); }
  }

  // The AR view: the camera frame with the next block drawn where it goes. The next block is the
  // followed build's first plan step not yet placed, or, in a manual session, the model's first
  // choice for the session's state (PredictNext). Cells are projected with the simulated camera's
  // default pose (docs/vision.md: 1280 x 720, fx = fy = 1000 px, 2.1 m above the table's centre,
  // looking straight down) and the grid's geometry (docs/robots.md: cell (row 0, col 0) at
  // (1.78, 0.49) m, pitch 5.5 cm, 5 cm blocks); a real camera's pose is not known to the page.
  function project(x: number, y: number, z: number, w: number, hgt: number): [number, number] {
    const f = 1000 * (w / 1280), zc = 2.1 - z;
    return [f * (x - 1.0) / zc + (w - 1) / 2, f * -(y - 0.6) / zc + (hgt - 1) / 2];
  }
  async function nextBlock(): Promise<{ level: number; row: number; col: number; block: string; why: string } | null> {
    if (session && session.state === ManualSession_State.ACTIVE) {
      const r = await predictor.predictNext({ grid: session.grid, actionsSoFar: session.actions, topK: 1 });
      const a = r.actions[0]?.action;
      return a ? { ...a, why: `the model's first choice (${r.model})` } : null;
    }
    if (job?.plan && lastStatus) {
      const built = parseGrid(spec, lastStatus.constructionGrid || "...../...../.....");
      const step = job.plan.steps.find((st) => st.action && !built[st.action.level][st.action.row][st.action.col]);
      if (step?.action) return { ...step.action, why: `the next step of ${job.name}'s plan` };
    }
    return null;
  }
  async function showAr() {
    try {
      const f = await gateway.getCameraFrame({ annotate: false });
      const img = new Image();
      img.src = URL.createObjectURL(new Blob([f.png as BlobPart], { type: "image/png" }));
      await img.decode();
      arCanvas.width = img.naturalWidth;
      arCanvas.height = img.naturalHeight;
      const ctx = arCanvas.getContext("2d")!;
      ctx.drawImage(img, 0, 0);
      arCanvas.hidden = false;
      const next = await nextBlock();
      if (!next) { arInfo.textContent = "No next block: start a build or a manual session."; return; }
      const cx = 1.78 + 0.055 * next.row, cy = 0.49 + 0.055 * next.col, top = 0.05 * (next.level + 1);
      const corners = [[-1, -1], [1, -1], [1, 1], [-1, 1]].map(([dx, dy]) => project(cx + 0.025 * dx, cy + 0.025 * dy, top, img.naturalWidth, img.naturalHeight));
      ctx.strokeStyle = "#00e676";
      ctx.lineWidth = 3;
      ctx.beginPath();
      corners.forEach(([u, v], i) => (i === 0 ? ctx.moveTo(u, v) : ctx.lineTo(u, v)));
      ctx.closePath();
      ctx.stroke();
      const [u, v] = project(cx, cy, top, img.naturalWidth, img.naturalHeight);
      ctx.fillStyle = "#00e676";
      ctx.font = "bold 16px sans-serif";
      ctx.fillText(`next: ${next.block}`, u + 20, v - 10);
      arCanvas.dataset.u = String(Math.round(u));
      arCanvas.dataset.v = String(Math.round(v));
      arInfo.textContent = `next: ${next.block} at (level ${next.level}, row ${next.row}, col ${next.col}), ${next.why}`;
    } catch (e) { arInfo.textContent = explain(e, "RobotGateway.GetCameraFrame"); }
  }

  async function showCamera() {
    try {
      const f = await gateway.getCameraFrame({ annotate: true });
      camera.src = URL.createObjectURL(new Blob([f.png as BlobPart], { type: "image/png" }));
      camera.hidden = false;
    } catch (e) { setMessage(message, explain(e, "RobotGateway.GetCameraFrame"), "error"); }
  }

  // ---- manual mode
  function drawManual() {
    if (!session) { manualInfo.textContent = "No manual session."; manualLevels.replaceChildren(); return; }
    const s = session;
    manualInfo.textContent = `${s.name} (${ManualSession_State[s.state]}): ${s.actions.length} placed${s.demonstration ? `, stored as ${s.demonstration}` : ""}. ${s.lastMessage}`;
    let target, built;
    try { target = parseGrid(spec, s.grid); built = parseGrid(spec, s.constructionGrid || "...../...../....."); } catch { return; }
    renderLevels(spec, manualLevels, (l, r, c, el) => {
      if (built[l][r][c]) { el.classList.add("placed"); el.textContent = symbolOf(spec, built[l][r][c]); }
      else if (target[l][r][c]) { el.classList.add("ghost"); el.textContent = symbolOf(spec, target[l][r][c]); }
      el.addEventListener("click", () => manual({ case: "place", value: { level: l, row: r, col: c } }));
    }, "manual");
  }
  async function manualStart() {
    try { session = await gateway.startManualSession({ grid: gridInput.value.trim(), demonstrator: localStorage.getItem("robotteam.demonstrator") || "console" }); drawManual(); }
    catch (e) { setMessage(message, explain(e, "RobotGateway.StartManualSession"), "error"); }
  }
  async function manual(command: { case: "fetch"; value: { block: string } } | { case: "place"; value: { level: number; row: number; col: number } }) {
    if (!session) return;
    try { session = await gateway.sendManualCommand({ session: session.name, command }); drawManual(); void refresh(); }
    catch (e) { setMessage(message, explain(e, "RobotGateway.SendManualCommand"), "error"); }
  }
  async function manualEnd() {
    if (!session) return;
    try { session = await gateway.endManualSession({ name: session.name }); drawManual(); }
    catch (e) { setMessage(message, explain(e, "RobotGateway.EndManualSession"), "error"); }
  }

  root.append(
    h("h2", {}, "Robots"), message,
    h("div", { class: "columns" },
      h("section", {}, h("h3", {}, "Workspace map"), map, materialInfo,
        h("h3", {}, "Construction area"), construction,
        h("div", { class: "row" }, h("button", { id: "reset-workspace", onclick: resetWorkspace }, "Reset workspace"),
          h("button", { id: "camera-button", onclick: showCamera }, "Camera frame"),
          h("button", { id: "ar-button", onclick: showAr }, "AR view: the next block")),
        h("div", { class: "row" }, ...restockInputs.map((el) => field(el.dataset.block!, el)),
          h("button", { id: "restock-button", onclick: restock }, "Restock the material area")), camera, arInfo, arCanvas),
      h("section", {}, h("h3", {}, "Team"),
        h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "robot"), h("th", {}, "kind"), h("th", {}, "state"), h("th", {}, "battery"), h("th", {}, "task"), h("th", {}, "fault"), h("th", {}, "drills"))), robots))),
    h("section", {}, h("h3", {}, "Plan and build"),
      h("div", { class: "row" }, field("Structure", gridInput),
        h("button", { id: "plan-button", onclick: showPlan }, "Show plan"),
        h("button", { id: "build-button", class: "primary", onclick: () => jobCall("build") }, "Build"),
        h("button", { id: "pause-button", onclick: () => jobCall("pause") }, "Pause"),
        h("button", { id: "resume-button", onclick: () => jobCall("resume") }, "Resume"),
        h("button", { id: "cancel-button", onclick: () => jobCall("cancel") }, "Cancel")),
      planInfo, planView, jobInfo, h("h3", {}, "Events"), events),
    h("section", {}, h("h3", {}, "Manual mode (as on the tablet)"),
      h("div", { class: "row" }, h("button", { id: "manual-start", onclick: manualStart }, "Start session for the structure above"),
        ...spec.blockTypes.map((b) => h("button", { class: "manual-fetch", "data-block": b.name, onclick: () => manual({ case: "fetch", value: { block: b.name } }) }, `Fetch ${b.name}`)),
        h("button", { id: "manual-end", onclick: manualEnd }, "End session")),
      h("p", { class: "hint" }, "Fetch a block, then tap the cell the arm should put it on. A finished session is stored as a demonstration with source AR_TABLET."),
      manualInfo, manualLevels),
  );
  drawJob();
  drawManual();
  void loadSpec().then(async () => {
    await refresh();
    try {
      const r = await gateway.listJobs({ pageSize: 1 });
      const j = r.jobs[0];
      // The last job, ended or not, with its events (an ended job's stream replays its log).
      if (j && !job && !followed) { job = j; drawJob(); if (!gridInput.value) gridInput.value = j.grid; void follow(j.name); }
    } catch { /* shown by refresh */ }
  });
  const timer = setInterval(refresh, 1000);
  return () => { clearInterval(timer); abort.abort(); };
};
