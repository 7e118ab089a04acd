// The console in a real browser: Debian's chromium, headless, driven by puppeteer-core, against
// the real services and the console server that tests/browser/run_test.sh started. What the page
// did is checked through the services' own RPCs, not through the page.
//
//   node dist/browser_test.mjs record-data|train-build-estop|measure
//
// Environment (set by run_test.sh): CONSOLE_TEST_URL, CONSOLE_TEST_STORE, CONSOLE_TEST_GATEWAY,
// CONSOLE_TEST_TRAINER, CONSOLE_TEST_PREDICTOR, CONSOLE_TEST_CHROMIUM, CONSOLE_TEST_TMP, CONSOLE_TEST_RTCTL, and for
// train-build-estop the tokens CONSOLE_TEST_ADMIN, CONSOLE_TEST_DEMONSTRATOR. Optional:
// CONSOLE_TEST_SCREENSHOTS=DIR writes a PNG of each page there (docs/images come from it).
import { execFileSync } from "node:child_process";
import * as fs from "node:fs";
import * as path from "node:path";
import { createClient } from "@connectrpc/connect";
import { createConnectTransport, createGrpcTransport } from "@connectrpc/connect-node";
import puppeteer, { type Browser, type Page } from "puppeteer-core";
import { DemoSource } from "../gen/robotteam/v1/common_pb";
import { DemonstrationStore } from "../gen/robotteam/v1/demostore_pb";
import { Job_State, Robot_State, RobotGateway } from "../gen/robotteam/v1/gateway_pb";
import { Predictor } from "../gen/robotteam/v1/predictor_pb";
import { Trainer, TrainingJob_State } from "../gen/robotteam/v1/trainer_pb";

const env = (k: string) => {
  const v = process.env[k];
  if (!v) throw new Error(`${k} is not set (run through tests/browser/run_test.sh)`);
  return v;
};
const URL_ = env("CONSOLE_TEST_URL");
const TMP = env("CONSOLE_TEST_TMP");
const SHOTS = process.env.CONSOLE_TEST_SCREENSHOTS ?? "";
const ADMIN = process.env.CONSOLE_TEST_ADMIN ?? "";
const auth = ADMIN ? { authorization: `Bearer ${ADMIN}` } : undefined;
const store = createClient(DemonstrationStore, createGrpcTransport({ baseUrl: `http://${env("CONSOLE_TEST_STORE")}` }));
const gateway = createClient(RobotGateway, createGrpcTransport({ baseUrl: `http://${env("CONSOLE_TEST_GATEWAY")}` }));
const predictor = createClient(Predictor, createGrpcTransport({ baseUrl: `http://${env("CONSOLE_TEST_PREDICTOR")}` }));
const trainer = createClient(Trainer, createGrpcTransport({ baseUrl: `http://${env("CONSOLE_TEST_TRAINER")}` }));

let passes = 0;
let failures = 0;
function check(ok: boolean, what: string): void {
  if (ok) { passes++; console.log(`  PASS ${what}`); } else { failures++; console.log(`  FAIL ${what}`); }
}
const show = (v: unknown) => JSON.stringify(v, (_k, x) => (typeof x === "bigint" ? `${x}n` : x));
function equal<T>(got: T, want: T, what: string): void {
  const ok = show(got) === show(want);
  const g = show(got);
  check(ok, ok ? `${what}: ${g.length > 200 ? `${g.slice(0, 200)}... (${g.length} characters)` : g}` : `${what}: got ${g}, want ${show(want)}`);
}

async function text(page: Page, sel: string): Promise<string> {
  return page.$eval(sel, (e) => (e as HTMLElement).textContent ?? "");
}
async function waitText(page: Page, sel: string, want: RegExp, timeoutMs = 15000): Promise<string> {
  const t0 = Date.now();
  let last = "";
  while (Date.now() - t0 < timeoutMs) {
    last = await page.$eval(sel, (e) => (e as HTMLElement).textContent ?? "").catch(() => "");
    if (want.test(last)) return last;
    await new Promise((r) => setTimeout(r, 100));
  }
  throw new Error(`${sel}: waited ${timeoutMs} ms for ${want}, last "${last}"`);
}
async function shot(page: Page, name: string, fullPage = false): Promise<void> {
  if (!SHOTS) return;
  fs.mkdirSync(SHOTS, { recursive: true });
  await page.evaluate(() => window.scrollTo(0, 0));
  await page.screenshot({ path: path.join(SHOTS, `console-${name}.png`) as `${string}.png`, fullPage });
}
async function go(page: Page, hash: string): Promise<void> {
  await page.goto(`${URL_}/#${hash}`, { waitUntil: "load" });
  await page.waitForFunction((h) => document.getElementById("page")?.dataset.page === h, {}, hash);
}
async function setToken(page: Page, token: string): Promise<void> {
  await go(page, "auth");
  await page.$eval("#auth-token", (e, t) => { (e as HTMLInputElement).value = t as string; }, token);
  await press(page, "#auth-save");
  await waitText(page, "#auth-message", /./);
}
// A click in the page itself: immune to the layout moving under the mouse (the Robots page
// re-renders its tables every second and an image may load above the buttons).
async function press(page: Page, sel: string): Promise<void> {
  await page.waitForSelector(sel);
  await page.$eval(sel, (e) => (e as HTMLElement).click());
}
// Presses a button and waits for its message: the message is cleared first, so that one left
// from an earlier press cannot satisfy the wait.
async function pressFor(page: Page, sel: string, messageSel: string, want: RegExp, timeoutMs = 15000): Promise<string> {
  await page.$eval(messageSel, (e) => { e.textContent = ""; });
  await press(page, sel);
  return waitText(page, messageSel, want, timeoutMs);
}
// A mouse click on a cell (cells are rendered anew after each placement, so one may be replaced
// between finding it and clicking it: then it is found again).
async function cellClick(page: Page, prefix: string, l: number, r: number, c: number): Promise<void> {
  for (let attempt = 0; ; attempt++) {
    try {
      await page.click(`#${prefix}-${l}-${r}-${c}`);
      return;
    } catch (e) {
      if (attempt >= 3 || !/detached|not clickable/i.test(String(e))) throw e;
    }
  }
}

const TARGET = "xox../...../.....|.x.../...../.....";

async function recordData(browser: Browser): Promise<void> {
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 900, hasTouch: true });
  console.log("== Record: a demonstration by clicks and taps");
  await go(page, "record");
  await page.waitForSelector("#page[data-ready]");
  const clicks = { n: 0 };
  await page.type("#record-demonstrator", "browser-tester");
  await page.type("#record-grid", TARGET);
  await page.click("#record-use-grid");
  await page.waitForSelector("#rc-0-0-0.placeable");
  equal(await page.$$eval(".cell.placeable", (els) => els.map((e) => e.id)), ["rc-0-0-0", "rc-0-0-1", "rc-0-0-2"], "the placeable cells are the ground's three ghosts");
  equal(await page.$$eval(".cell.ghost", (els) => els.length), 4, "the target's four blocks are ghosts");
  // Refused placements, in the store's words.
  await cellClick(page, "rc", 1, 0, 1);
  equal(await text(page, "#record-message"), "Refused: CUBE at (level 1, row 0, col 1): nothing beneath it yet", "a block with nothing beneath it is refused with the reason");
  await cellClick(page, "rc", 0, 1, 1);
  equal(await text(page, "#record-message"), "Refused: CUBE at (level 0, row 1, col 1): the structure has no block there", "a cell outside the structure is refused");
  await page.select("#record-block", "CUBE");
  await cellClick(page, "rc", 0, 0, 1);
  equal(await text(page, "#record-message"), "Refused: CUBE at (level 0, row 0, col 1): the structure needs a CYLINDER there", "the wrong type is refused");
  await page.select("#record-block", "");
  // The order: (0,0,1) cylinder by a tap, (0,0,0), (1,0,1), (0,0,2). Undo once on the way.
  const box = await (await page.$("#rc-0-0-1"))!.boundingBox();
  await page.touchscreen.tap(box!.x + box!.width / 2, box!.y + box!.height / 2); clicks.n++;
  await page.waitForSelector("#rc-0-0-1.placed");
  check(true, "a tap places a block (touch)");
  await cellClick(page, "rc", 0, 0, 0); clicks.n++;
  await cellClick(page, "rc", 0, 0, 2);
  await page.click("#record-undo");
  equal(await page.$eval("#rc-0-0-2", (e) => e.className.includes("placeable")), true, "undo takes the last placement back");
  await page.reload({ waitUntil: "load" });
  await page.waitForSelector("#rc-0-0-0.placed");
  equal(await page.$$eval(".cell.placed", (els) => els.map((e) => e.textContent)), ["2", "1"], "the draft survives a reload (steps 2 and 1 placed)");
  await cellClick(page, "rc", 1, 0, 1); clicks.n++;
  await cellClick(page, "rc", 0, 0, 2); clicks.n++;
  equal(await text(page, "#record-count-CUBE"), "CUBE: 3 placed of 3, 0 left", "the material counts");
  await shot(page, "record");
  await page.click("#record-submit"); clicks.n++;
  const stored = await waitText(page, "#record-message", /^Stored as demonstrations\/\d+$/);
  const name = stored.replace("Stored as ", "");
  equal(clicks.n, 5, "clicks or taps to record the four-block structure: one per block plus one to submit");
  const d = await store.getDemonstration({ name });
  equal(d.grid, TARGET, `${name}'s grid, read through GetDemonstration`);
  equal(d.source, DemoSource.SIMULATOR, `${name}'s source is SIMULATOR`);
  equal(d.demonstrator, "browser-tester", `${name}'s demonstrator`);
  equal(d.actions.map((a) => `${a.block}@${a.level}${a.row}${a.col}`), ["CYLINDER@001", "CUBE@000", "CUBE@101", "CUBE@002"], `${name}'s actions are the clicks, in order`);
  equal((await store.listDemonstrations({ filter: { sources: [DemoSource.SIMULATOR] } })).totalSize, 1n, "one SIMULATOR demonstration in the store");

  console.log("== Data: import (all or nothing), paging, filters, replay, statistics, export");
  const good = path.join(TMP, "demos.jsonl");
  execFileSync(env("CONSOLE_TEST_RTCTL"), ["synth", "--out", good, "--structures", "14", "--per-structure", "2", "--demonstrators", "4", "--seed", "3"]);
  const lines = fs.readFileSync(good, "utf8").trim().split("\n");
  const bad = path.join(TMP, "bad.jsonl");
  const broken = JSON.parse(lines[2]);
  broken.actions[1] = broken.actions[0];
  fs.writeFileSync(bad, [lines[0], lines[1], JSON.stringify(broken), lines[3]].join("\n") + "\n");
  await go(page, "data");
  const input = await page.$("#import-file");
  await (input as unknown as { uploadFile(p: string): Promise<void> }).uploadFile(bad);
  const refused = await pressFor(page, "#import-button", "#import-result", /Nothing stored|Imported/);
  check(/^Nothing stored: line 3: step 2: .*already filled/.test(refused), `a file with a bad line stores nothing and names the line: "${refused}"`);
  equal((await store.listDemonstrations({})).totalSize, 1n, "the store still holds only the recorded demonstration");
  const badJson = path.join(TMP, "badjson.jsonl");
  fs.writeFileSync(badJson, `${lines[0]}\n{"grid": \n`);
  await (input as unknown as { uploadFile(p: string): Promise<void> }).uploadFile(badJson);
  const notJson = await pressFor(page, "#import-button", "#import-result", /Nothing stored|Imported/);
  check(/^Nothing stored: line 2: not valid JSON/.test(notJson), `a line that is not JSON is named: "${notJson}"`);
  await (input as unknown as { uploadFile(p: string): Promise<void> }).uploadFile(good);
  equal(await pressFor(page, "#import-button", "#import-result", /Imported|Nothing/), `Imported demos.jsonl: ${lines.length} stored, 0 already there, of ${lines.length} lines.`, "the good file is imported whole");
  equal((await store.listDemonstrations({})).totalSize, BigInt(lines.length + 1), "the store holds them all");
  await waitText(page, "#structures-info", /15 structures match/);
  const page1 = await page.$$eval("#structures-rows tr", (rows) => rows.map((r) => r.firstElementChild!.textContent));
  await page.click("#structures-next");
  await waitText(page, "#structures-info", /^page 2, 15 structures match/);
  const page2 = await page.$$eval("#structures-rows tr", (rows) => rows.map((r) => r.firstElementChild!.textContent));
  equal([page1.length, page2.length], [10, 5], "structures page by page (10 a page)");
  check(!page2.some((n) => page1.includes(n)), "page 2 holds other structures than page 1");
  await page.select("#demos-source", "SIMULATOR");
  await page.click("#demos-apply");
  await waitText(page, "#demos-info", /^page 1, 1 demonstrations match/);
  check(true, "the source filter finds the one SIMULATOR demonstration");
  await page.click(".replay-link");
  await page.click("#replay-next");
  await page.click("#replay-next");
  equal(await text(page, "#replay-step"), "step 2 of 4: CUBE at (level 0, row 0, col 0)", "the replay steps through the demonstration");
  equal(await page.$$eval("#replay-levels .placed", (els) => els.length), 2, "two blocks stand after step 2");
  await page.click("#replay-last");
  equal(await page.$$eval("#replay-levels .placed", (els) => els.length), 4, "the whole structure at the last step");
  const summary = await waitText(page, "#data-stats-summary", new RegExp(`^${lines.length + 1} demonstrations of`));
  check(summary.startsWith(`${lines.length + 1} demonstrations of 15 structures`), `statistics: "${summary.slice(0, 90)}..."`);
  check(/SIMULATOR 1/.test(summary) && /SYNTHETIC 28/.test(summary), "statistics by source");
  await page.select("#demos-source", "");
  await page.click("#demos-apply");
  await page.click("#export-button");
  await waitText(page, "#import-result", /^Exported/);
  equal(await page.$eval("#export-link", (e) => (e as HTMLElement).dataset.lines), String(lines.length + 1), "export writes every demonstration");
  const exported = await page.$eval("#export-link", (e) => fetch((e as HTMLAnchorElement).href).then((r) => r.text()));
  const byRtctl = execFileSync(env("CONSOLE_TEST_RTCTL"), ["--store", env("CONSOLE_TEST_STORE"), "export"], { encoding: "utf8" });
  const sorted = (t: string) => t.trim().split("\n").sort();
  equal(sorted(exported), sorted(byRtctl), "the exported file is line for line what rtctl export writes");
  await shot(page, "data");

  console.log("== A service that is down is named; a failed submit loses nothing");
  await go(page, "record");
  await page.waitForSelector("#page[data-ready]");
  await page.$eval("#record-grid", (e) => { (e as HTMLInputElement).value = "x..../...../....."; });
  await page.click("#record-use-grid");
  await cellClick(page, "rc", 0, 0, 0);
  process.kill(Number(env("CONSOLE_TEST_STORE_PID")), "SIGTERM");
  await waitText(page, "#health-banner", /store \(127\.0\.0\.1:\d+\) is down: .*; retrying every 2 s/, 10000);
  check(true, `the banner names the store: "${await text(page, "#health-banner")}"`);
  await page.click("#record-submit");
  const failed = await waitText(page, "#record-message", /Store error/);
  check(/^Store error \(press Submit to retry\): service unavailable: store \(127\.0\.0\.1:\d+\)/.test(failed), `the submit fails naming the store: "${failed.slice(0, 100)}..."`);
  await page.reload({ waitUntil: "load" });
  await page.waitForSelector("#rc-0-0-0.placed");
  check(true, "the draft is still there after the failed submit and a reload");
  await page.close();
}

async function waitJob(name: string, states: Job_State[], timeoutMs: number) {
  const t0 = Date.now();
  for (;;) {
    const j = await gateway.getJob({ name }, { headers: auth });
    if (states.includes(j.state)) return j;
    if (Date.now() - t0 > timeoutMs) throw new Error(`${name} still ${Job_State[j.state]} after ${timeoutMs} ms`);
    await new Promise((r) => setTimeout(r, 100));
  }
}

async function trainBuildEstop(browser: Browser): Promise<void> {
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 900 });
  const data = path.join(TMP, "demos.jsonl");
  execFileSync(env("CONSOLE_TEST_RTCTL"), ["synth", "--out", data, "--structures", "30", "--per-structure", "2", "--demonstrators", "4", "--seed", "5"]);
  execFileSync(env("CONSOLE_TEST_RTCTL"), ["--store", env("CONSOLE_TEST_STORE"), "--token", ADMIN, "import", data], { stdio: "ignore" });

  console.log("== Auth: a demonstrator's token is refused where an operator is needed");
  await setToken(page, env("CONSOLE_TEST_DEMONSTRATOR"));
  equal(await text(page, "#auth-message"), "The store accepts this token (demonstrator or above). Actions that need more say so when refused.", "the demonstrator's token is accepted for reading");
  await press(page, "#estop");
  const denied = await waitText(page, "#estop-message", /not allowed/);
  check(denied.startsWith("not allowed: RobotGateway.EmergencyStop needs the operator role (the token on the Auth page does not have it"), `e-stop with a demonstrator's token: "${denied}"`);
  await setToken(page, "wrong-token");
  await go(page, "train");
  await press(page, "#train-start");
  const wrong = await waitText(page, "#train-message", /not allowed/);
  check(wrong.startsWith("not allowed: Trainer.CreateTrainingJob needs the admin role"), `training with a wrong token: "${wrong}"`);
  await setToken(page, ADMIN);
  await shot(page, "auth");

  console.log("== Train: a job with live progress, the registry, promote");
  await go(page, "train");
  await page.select("#train-network", "custom");
  await page.type("#train-conv", "8");
  await page.type("#train-dense", "32");
  await page.type("#train-epochs", "4");
  await press(page, "#train-start");
  await waitText(page, "#train-message", /^Training job trainingJobs\/\S+ queued$/);
  await waitText(page, "#train-status", /TRAINING|EVALUATING|PUBLISHING|SUCCEEDED/, 60000);
  await waitText(page, "#train-status", /SUCCEEDED, published as models\/1/, 90000);
  const points = Number(await page.$eval("#train-curve", (e) => (e as HTMLElement).dataset.points));
  check(points >= 4, `the curve has a point per epoch (${points})`);
  await page.waitForSelector('tr[data-model="models/1"] .promote-button');
  await shot(page, "train");
  await press(page, 'tr[data-model="models/1"] .promote-button');
  await waitText(page, "#train-message", /models\/1 is production/);
  equal((await store.getModel({ name: "models/production" }, { headers: auth })).name, "models/1", "models/1 is production in the store");
  // A second job, the default search, cancelled from the jobs list.
  await page.select("#train-network", "search");
  await page.$eval("#train-epochs", (e) => { (e as HTMLInputElement).value = "50"; });
  const queued = await pressFor(page, "#train-start", "#train-message", /^Training job trainingJobs\/\S+ queued$/);
  const second = queued.split(" ")[2];
  await pressFor(page, `.cancel-training[data-job="${second}"]`, "#train-message", new RegExp(`^${second}: `));
  let cancelled = TrainingJob_State.RUNNING;
  for (let i = 0; i < 100 && cancelled !== TrainingJob_State.CANCELLED; i++) {
    cancelled = (await trainer.getTrainingJob({ name: second }, { headers: auth })).state;
    await new Promise((r) => setTimeout(r, 100));
  }
  equal(TrainingJob_State[cancelled], "CANCELLED", `${second} cancelled from the jobs list (GetTrainingJob)`);

  console.log("== Robots: plan, build with live events, e-stop stops every robot");
  await go(page, "robots");
  await page.type("#build-grid", TARGET);
  // The predictor loads the promoted model within a moment.
  for (const t0 = Date.now(); Date.now() - t0 < 30000;) {
    await page.$eval("#plan-info", (e) => { e.textContent = ""; });
    await press(page, "#plan-button");
    const info = await waitText(page, "#plan-info", /./);
    if (info.startsWith("Plan by")) break;
    await new Promise((r) => setTimeout(r, 200));
  }
  check((await text(page, "#plan-info")).startsWith("Plan by models/1: 4 steps"), `the plan: "${await text(page, "#plan-info")}"`);
  equal(await page.$$eval("#plan-view .plan-step", (els) => els.map((e) => e.textContent).sort()), ["1", "2", "3", "4"], "the plan is shown as grids, numbered");
  await pressFor(page, "#build-button", "#robots-message", /^Build queued as jobs\//);
  const job = (await text(page, "#robots-message")).replace("Build queued as ", "");
  // The same stream straight from the gateway, for the latency the console adds.
  const direct: number[] = [];
  const directDone = (async () => {
    const opened = Date.now();
    for await (const ev of gateway.streamJobEvents({ name: job, includePoses: true }, { headers: auth })) {
      const sent = ev.time ? Number(ev.time.seconds) * 1000 + Math.floor(ev.time.nanos / 1e6) : 0;
      if (ev.kind.case !== "robotPose" && sent > opened) direct.push(Date.now() - sent);
    }
  })();
  await waitText(page, "#job-info", /SUCCEEDED/, 60000);
  const final = await waitJob(job, [Job_State.SUCCEEDED], 1000);
  equal(final.constructionGrid, TARGET, `${job} built the structure (GetJob)`);
  await page.waitForFunction((t) => document.getElementById("robots-construction")?.dataset.grid === t, { timeout: 5000 }, TARGET);
  check(true, "the page shows the final construction");
  const kinds = await page.$$eval("#job-events li", (els) => els.map((e) => e.textContent ?? ""));
  equal(kinds.filter((k) => / PLACED by /.test(k)).length, 4, "four PLACED events on the page");
  check(kinds.some((k) => /job SUCCEEDED/.test(k)), "the job's end event on the page");
  await directDone;
  const lat = await page.evaluate(() => window.__console.eventLatencies);
  const stat = (xs: number[]) => { const v = [...xs].sort((a, b) => a - b); return `median ${v[Math.floor(v.length / 2)]} ms, 95th percentile ${v[Math.floor(v.length * 0.95)]} ms, max ${v[v.length - 1]} ms over ${v.length} events`; };
  console.log(`  event latency, gateway to the page on screen: ${stat(lat)}`);
  console.log(`  event latency, gateway to a direct gRPC client: ${stat(direct)}`);
  await shot(page, "robots", true);

  await press(page, "#camera-button");
  await page.waitForFunction(() => { const i = document.getElementById("camera-frame") as HTMLImageElement; return !i.hidden && i.complete && i.naturalWidth > 0; }, { timeout: 5000 });
  check(true, "the camera frame is shown (GetCameraFrame)");

  console.log("== Manual mode: fetch and place by taps, stored as AR_TABLET");
  await pressFor(page, "#reset-workspace", "#robots-message", /Workspace reset/);
  await press(page, "#manual-start");
  await waitText(page, "#manual-info", /ACTIVE/);
  await press(page, "#ar-button");
  const ar = await waitText(page, "#ar-info", /^next: |No next|not allowed|UNAVAILABLE|_/);
  const top = (await predictor.predictNext({ grid: TARGET, topK: 1 }, { headers: auth })).actions[0].action!;
  equal(ar, `next: ${top.block} at (level ${top.level}, row ${top.row}, col ${top.col}), the model's first choice (models/1)`, "the AR view names the model's next block (PredictNext)");
  const [u, v] = await page.$eval("#ar-view", (e) => [Number((e as HTMLElement).dataset.u), Number((e as HTMLElement).dataset.v)]);
  check(u > 640 && u < 1280 && v > 0 && v < 720, `the next block is drawn over the construction area, right of the image centre: (${u}, ${v}) px`);
  if (SHOTS) await (await page.$("#ar-view"))!.screenshot({ path: path.join(SHOTS, "console-ar.png") as `${string}.png` });
  for (const [l, r, c, block] of [[0, 0, 1, "CYLINDER"], [0, 0, 0, "CUBE"], [0, 0, 2, "CUBE"], [1, 0, 1, "CUBE"]] as const) {
    const before = await text(page, "#manual-info");
    await press(page, `.manual-fetch[data-block="${block}"]`);
    await page.waitForFunction((b) => document.getElementById("manual-info")?.textContent !== b, { timeout: 10000 }, before);
    const fetched = await text(page, "#manual-info");
    await press(page, `#manual-${l}-${r}-${c}`);
    await page.waitForFunction((b) => document.getElementById("manual-info")?.textContent !== b, { timeout: 10000 }, fetched);
  }
  const manual = await waitText(page, "#manual-info", /SUBMITTED/);
  const manualDemo = /stored as (demonstrations\/\d+)/.exec(manual)?.[1] ?? "";
  check(manualDemo !== "", `the finished session is submitted: "${manual.slice(0, 80)}"`);
  if (manualDemo) {
    const md = await store.getDemonstration({ name: manualDemo }, { headers: auth });
    equal([DemoSource[md.source], md.actions.map((a) => `${a.block}@${a.level}${a.row}${a.col}`)], ["AR_TABLET", ["CYLINDER@001", "CUBE@000", "CUBE@002", "CUBE@101"]], `${manualDemo} (GetDemonstration)`);
  }

  await pressFor(page, "#reset-workspace", "#robots-message", /Workspace reset/);
  await press(page, "#manual-start");
  await waitText(page, "#manual-info", /^manualSessions\/2 \(ACTIVE\)/);
  await press(page, "#manual-end");
  check(/^manualSessions\/2 \(DRAFT\): 0 placed/.test(await waitText(page, "#manual-info", /DRAFT/)), "a session ended unfinished stays a draft (EndManualSession)");

  console.log("== Pause, resume, cancel; faults for drills");
  await pressFor(page, "#reset-workspace", "#robots-message", /Workspace reset/);
  const big = "xxxxx/x...x/xxxxx|o...o/...../o...o";
  await page.$eval("#build-grid", (e, g) => { (e as HTMLInputElement).value = g as string; }, big);
  await pressFor(page, "#build-button", "#robots-message", /^Build queued as jobs\//);
  const job3 = (await text(page, "#robots-message")).replace("Build queued as ", "");
  await waitJob(job3, [Job_State.RUNNING], 20000);
  await press(page, "#pause-button");
  await waitText(page, "#job-info", /PAUSED/, 5000);
  equal(Job_State[(await gateway.getJob({ name: job3 }, { headers: auth })).state], "PAUSED", `${job3} paused from the page`);
  await press(page, "#resume-button");
  await waitText(page, "#job-info", /RUNNING/, 5000);
  equal(Job_State[(await gateway.getJob({ name: job3 }, { headers: auth })).state], "RUNNING", `${job3} resumed`);
  await press(page, "#cancel-button");
  equal(Job_State[(await waitJob(job3, [Job_State.CANCELLED, Job_State.SUCCEEDED, Job_State.FAILED], 10000)).state], "CANCELLED", `${job3} cancelled from the page`);
  await waitJob(job3, [Job_State.CANCELLED], 1000);
  await page.waitForFunction(() => !(document.querySelector("#robots-rows") as HTMLElement)?.textContent?.includes("BUSY"), { timeout: 20000 });
  await press(page, 'tr[data-robot="robots/mobile-1"] .fault-button');
  await waitText(page, "#robots-message", /robots\/mobile-1: fault injected/);
  equal(Robot_State[(await gateway.getStatus({}, { headers: auth })).robots.find((r) => r.name === "robots/mobile-1")!.state], "FAULT", "robots/mobile-1 is in FAULT (InjectFault)");
  await pressFor(page, "#reset-workspace", "#robots-message", /Workspace reset/);
  check(Robot_State[(await gateway.getStatus({}, { headers: auth })).robots.find((r) => r.name === "robots/mobile-1")!.state] !== "FAULT", "a reset clears the fault");

  // A second, larger build; the e-stop while it runs.
  await pressFor(page, "#reset-workspace", "#robots-message", /Workspace reset/);
  await page.$eval("#build-grid", (e, g) => { (e as HTMLInputElement).value = g as string; }, big);
  await pressFor(page, "#build-button", "#robots-message", /^Build queued as jobs\//);
  const job2 = (await text(page, "#robots-message")).replace("Build queued as ", "");
  await waitJob(job2, [Job_State.RUNNING], 20000);
  await press(page, "#estop");
  await page.waitForSelector("#estop-banner:not([hidden])", { timeout: 3000 });
  check(true, "the latched e-stop banner shows");
  const st = await gateway.getStatus({}, { headers: auth });
  equal(st.emergencyStopped, true, "the gateway reports the stop latched");
  equal(st.robots.map((r) => Robot_State[r.state]), st.robots.map(() => "STOPPED"), "every robot is STOPPED (GetStatus)");
  equal(Job_State[(await waitJob(job2, [Job_State.ABORTED, Job_State.SUCCEEDED, Job_State.FAILED], 5000)).state], "ABORTED", `${job2} is aborted`);
  await page.waitForFunction(() => [...document.querySelectorAll("#robots-rows tr td:nth-child(3)")].every((e) => e.textContent === "STOPPED"), { timeout: 5000 });
  check(true, "the page shows every robot STOPPED");
  await shot(page, "estop");
  await go(page, "data");
  check(await page.$eval("#estop-banner", (e) => !(e as HTMLElement).hidden), "the stop stays visible on another page (latched)");
  await press(page, "#estop-clear");
  await page.waitForSelector("#estop-banner[hidden]", { timeout: 3000 });
  equal((await gateway.getStatus({}, { headers: auth })).emergencyStopped, false, "cleared from the page");

  console.log("== Restock: more blocks than free places is refused with the gateway's reason");
  await go(page, "robots");
  const free = (await gateway.getStatus({}, { headers: auth })).material?.freePlaces ?? 0;
  await page.$eval("#restock-CUBE", (e, n) => { (e as HTMLInputElement).value = String(n); }, free + 1);
  const refusedRestock = await pressFor(page, "#restock-button", "#robots-message", /./);
  check(/^INVALID_ARGUMENT: .*material/.test(refusedRestock), `restocking ${free + 1} CUBE into ${free} free places: "${refusedRestock}"`);
  if (free > 0) {
    await page.$eval("#restock-CUBE", (e) => { (e as HTMLInputElement).value = "1"; });
    equal(await pressFor(page, "#restock-button", "#robots-message", /./), "Restocked 1 CUBE", "restocking one CUBE");
  }
  await page.close();
}

// The figures of docs/console.md, "Performance": the first load of the page (a fresh browser
// context each time, so nothing is cached) and the latency of the gateway's events to the
// Robots page, beside a direct gRPC client of the same stream. Builds run by ExecutePlan, so
// no model is needed.
async function measure(browser: Browser): Promise<void> {
  const loads: number[] = [];
  const ready: number[] = [];
  for (let i = 0; i < 10; i++) {
    const ctx = await browser.createBrowserContext();
    const p = await ctx.newPage();
    await p.goto(`${URL_}/#record`, { waitUntil: "load" });
    await p.waitForSelector("#page[data-ready]");
    // The browser's own clock: from the start of the navigation.
    const [load, filled] = await p.evaluate(() => [
      Math.round((performance.getEntriesByType("navigation")[0] as PerformanceNavigationTiming).loadEventEnd),
      Math.round(Number(document.getElementById("page")!.dataset.readyAt))]);
    loads.push(load);
    ready.push(filled);
    await ctx.close();
  }
  const stat = (xs: number[]) => { const v = [...xs].sort((a, b) => a - b); return `median ${v[Math.floor(v.length / 2)]} ms, 95th percentile ${v[Math.floor(v.length * 0.95)]} ms, max ${v[v.length - 1]} ms (${v.length})`; };
  console.log(`first load, navigation to the load event: ${stat(loads)}`);
  console.log(`first load, navigation to the Record page filled from the store: ${stat(ready)}`);

  const file = path.join(TMP, "plans.jsonl");
  execFileSync(env("CONSOLE_TEST_RTCTL"), ["synth", "--out", file, "--structures", "20", "--per-structure", "1", "--seed", "7"]);
  const demos = fs.readFileSync(file, "utf8").trim().split("\n").map((l) => JSON.parse(l) as { grid: string; actions: Array<{ level: number; row: number; col: number; block: string }> });
  demos.sort((a, b) => b.actions.length - a.actions.length);
  const page = await browser.newPage();
  await page.setViewport({ width: 1280, height: 900 });
  await go(page, "robots");
  const direct: number[] = [];
  const viaConsole: number[] = [];
  const consoleGateway = createClient(RobotGateway, createConnectTransport({ baseUrl: `${URL_}/rpc`, httpVersion: "1.1", useBinaryFormat: true }));
  const collect = async (client: typeof gateway, name: string, out: number[]) => {
    const opened = Date.now();
    for await (const ev of client.streamJobEvents({ name, includePoses: true })) {
      const sent = ev.time ? Number(ev.time.seconds) * 1000 + Math.floor(ev.time.nanos / 1e6) : 0;
      if (ev.kind.case !== "robotPose" && sent > opened) out.push(Date.now() - sent);
    }
  };
  for (const d of demos.slice(0, 3)) {
    await gateway.resetWorkspace({});
    const job = await gateway.executePlan({ plan: { grid: d.grid, steps: d.actions.map((a) => ({ action: a })) } });
    await Promise.all([collect(gateway, job.name, direct), collect(consoleGateway, job.name, viaConsole)]);
    const end = await waitJob(job.name, [Job_State.SUCCEEDED, Job_State.FAILED, Job_State.ABORTED, Job_State.CANCELLED], 60000);
    console.log(`${job.name}: ${d.actions.length} blocks, ${Job_State[end.state]}`);
    await page.waitForFunction((n) => document.getElementById("job-info")?.textContent?.startsWith(`${n}: SUCCEEDED`), { timeout: 10000 }, job.name);
  }
  const onPage = await page.evaluate(() => window.__console.eventLatencies);
  console.log(`event latency, gateway to the Robots page on screen: ${stat(onPage)}`);
  console.log(`event latency, gateway to a Node.js Connect client through the console server: ${stat(viaConsole)}`);
  console.log(`event latency, gateway to a direct gRPC client: ${stat(direct)}`);
  await page.close();
}

async function main() {
  const scenario = process.argv[2];
  const browser = await puppeteer.launch({
    executablePath: env("CONSOLE_TEST_CHROMIUM"),
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run"],
  });
  const t0 = Date.now();
  try {
    if (scenario === "record-data") await recordData(browser);
    else if (scenario === "train-build-estop") await trainBuildEstop(browser);
    else if (scenario === "measure") await measure(browser);
    else throw new Error(`unknown scenario "${scenario}"`);
  } catch (e) {
    failures++;
    console.log(`  FAIL ${(e as Error).stack ?? e}`);
  } finally {
    await browser.close();
  }
  console.log(`${scenario}: ${((Date.now() - t0) / 1000).toFixed(1)} s`);
  console.log(`${passes} passed, ${failures} failed`);
  process.exit(failures === 0 ? 0 : 1);
}
void main();
