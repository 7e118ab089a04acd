// Train: start a job with rtctl train's options, follow its progress from
// StreamTrainingProgress with the curves drawn as they grow, and the model registry with each
// model's metrics beside the baselines, with promote.
import { InputEncoding, ModelHead } from "../../gen/robotteam/v1/model_pb";
import { TrainingJob_State, type TrainingProgress, TrainingProgress_Phase } from "../../gen/robotteam/v1/trainer_pb";
import { explain, store, trainer } from "./api";
import { field, h, type Page, setMessage } from "./ui";

function num(el: HTMLInputElement): number { return Number(el.value) || 0; }
function ints(text: string): number[] { return text.split(/[ ,]+/).filter(Boolean).map(Number).filter((n) => Number.isInteger(n) && n > 0); }
function pct(x: number | undefined): string { return x === undefined ? "" : `${(100 * x).toFixed(1)} %`; }

export const trainPage: Page = (root) => {
  const abort = new AbortController();
  const message = h("div", { id: "train-message", class: "message" });
  const epochs = h("input", { id: "train-epochs", type: "number", min: 0, size: 4, placeholder: "each's own" });
  const batch = h("input", { id: "train-batch", type: "number", min: 0, size: 4, placeholder: "64" });
  const seed = h("input", { id: "train-seed", type: "number", min: 0, size: 4, value: "1" });
  const lr = h("input", { id: "train-lr", size: 6, placeholder: "each's own" });
  const network = h("select", { id: "train-network" }, h("option", { value: "search" }, "the default search"), h("option", { value: "paper" }, "the paper's network"), h("option", { value: "custom" }, "this network:"));
  const conv = h("input", { id: "train-conv", size: 8, placeholder: "conv e.g. 8,16" });
  const dense = h("input", { id: "train-dense", size: 6, placeholder: "dense e.g. 32" });
  const masked = h("input", { id: "train-masked", type: "checkbox" });
  const input = h("select", { id: "train-input" }, h("option", { value: "state" }, "state"), h("option", { value: "history" }, "history"));
  const embedding = h("input", { id: "train-embedding", type: "number", min: 0, max: 256, size: 4, value: "0" });
  const testFraction = h("input", { id: "train-test-fraction", size: 4, value: "0" });
  const budget = h("input", { id: "train-budget", size: 5, placeholder: "120" });
  const promote = h("input", { id: "train-promote", type: "checkbox" });
  const jobs = h("tbody", { id: "train-jobs" });
  const jobsMessage = h("div", { id: "train-jobs-message", class: "message" });
  const modelsMessage = h("div", { id: "train-models-message", class: "message" });
  const status = h("div", { id: "train-status" });
  const canvas = h("canvas", { id: "train-curve", width: 720, height: 260 });
  const models = h("tbody", { id: "train-models" });
  let points: TrainingProgress[] = [];
  let following = "";

  function draw() {
    const ctx = canvas.getContext("2d")!;
    const W = canvas.width, H = canvas.height, pad = 34;
    ctx.clearRect(0, 0, W, H);
    ctx.strokeStyle = "#999"; ctx.strokeRect(pad, 8, W - 2 * pad, H - pad - 8);
    const pts = points.filter((p) => p.phase === TrainingProgress_Phase.TRAINING || p.phase === TrainingProgress_Phase.SELF_TRAINING);
    const maxLoss = Math.max(1e-9, ...pts.flatMap((p) => [p.trainLoss, p.validationLoss]));
    const X = (i: number) => pad + (pts.length <= 1 ? 0 : (i / (pts.length - 1)) * (W - 2 * pad));
    const series: Array<[string, (p: TrainingProgress) => number, number]> = [
      ["#1f77b4", (p) => p.trainLoss, maxLoss], ["#ff7f0e", (p) => p.validationLoss, maxLoss],
      ["#2ca02c", (p) => p.trainTop1, 1], ["#d62728", (p) => p.validationTop1, 1]];
    for (const [color, f, max] of series) {
      ctx.strokeStyle = color; ctx.lineWidth = 2; ctx.beginPath();
      pts.forEach((p, i) => { const y = 8 + (1 - f(p) / max) * (H - pad - 8); if (i === 0) ctx.moveTo(X(i), y); else ctx.lineTo(X(i), y); });
      ctx.stroke();
      pts.forEach((p, i) => { ctx.fillStyle = color; ctx.fillRect(X(i) - 2, 8 + (1 - f(p) / max) * (H - pad - 8) - 2, 4, 4); });
    }
    ctx.fillStyle = "#333"; ctx.font = "12px sans-serif";
    ctx.fillText(`loss (0..${maxLoss.toFixed(2)}): train blue, validation orange; top-1 (0..1): train green, validation red; ${pts.length} epochs`, pad, H - 10);
    canvas.dataset.points = String(pts.length);
  }

  async function follow(name: string) {
    following = name;
    points = [];
    draw();
    try {
      for await (const p of trainer.streamTrainingProgress({ name }, { signal: abort.signal })) {
        if (following !== name) return;
        points.push(p);
        status.textContent = `${name}: ${TrainingProgress_Phase[p.phase]} round ${p.round} candidate ${p.candidate} epoch ${p.epoch}/${p.epochs}; ` +
          `train loss ${p.trainLoss.toFixed(3)} top-1 ${pct(p.trainTop1)}, validation loss ${p.validationLoss.toFixed(3)} top-1 ${pct(p.validationTop1)}; ${Math.round(p.samplesPerSecond)} samples/s, ETA ${Math.round(p.etaSeconds)} s`;
        status.dataset.phase = TrainingProgress_Phase[p.phase];
        draw();
      }
      const j = await trainer.getTrainingJob({ name });
      status.textContent = `${name}: ${TrainingJob_State[j.state]}${j.model ? `, published as ${j.model}` : ""}${j.error ? `: ${j.error}` : ""}` +
        (j.metrics ? `; top-1 ${pct(j.metrics.topKAccuracy[0])} on ${j.metrics.states} states` : "") + (j.notes.length ? `. Notes: ${j.notes.join(" ")}` : "");
      status.dataset.state = TrainingJob_State[j.state];
      void loadJobs();
      void loadModels();
    } catch (e) {
      if (!abort.signal.aborted) status.textContent = explain(e, "Trainer.StreamTrainingProgress");
    }
  }

  async function start() {
    const arch: Record<string, unknown> = { inputEncoding: input.value === "history" ? InputEncoding.STATE_AND_HISTORY : InputEncoding.STATE_ONLY, demonstratorEmbeddingDim: num(embedding) };
    if (network.value === "paper") Object.assign(arch, { head: ModelHead.HEAD_DENSE, convChannels: [32, 64], denseUnits: [256] });
    if (network.value === "custom") Object.assign(arch, { head: ModelHead.HEAD_DENSE, convChannels: ints(conv.value), denseUnits: ints(dense.value) });
    try {
      const j = await trainer.createTrainingJob({ job: {
        config: { epochs: num(epochs), batchSize: num(batch), seed: BigInt(num(seed)), learningRate: Number(lr.value) || 0, maskedLoss: masked.checked, searchBudgetSeconds: Number(budget.value) || 0, architecture: arch },
        testFraction: Number(testFraction.value) || 0, promote: promote.checked } });
      setMessage(message, `Training job ${j.name} queued`, "ok");
      void loadJobs();
      void follow(j.name);
    } catch (e) { setMessage(message, explain(e, "Trainer.CreateTrainingJob"), "error"); }
  }

  async function loadJobs() {
    try {
      jobsMessage.textContent = "";
      const r = await trainer.listTrainingJobs({ pageSize: 20 });
      jobs.replaceChildren(...r.jobs.map((j) => h("tr", {},
        h("td", {}, h("a", { href: "#", onclick: (ev: Event) => { ev.preventDefault(); void follow(j.name); } }, j.name)),
        h("td", {}, TrainingJob_State[j.state]), h("td", {}, j.model), h("td", {}, j.metrics ? pct(j.metrics.topKAccuracy[0]) : ""), h("td", {}, j.error),
        h("td", {}, j.state === TrainingJob_State.QUEUED || j.state === TrainingJob_State.RUNNING
          ? h("button", { class: "cancel-training", "data-job": j.name, onclick: () => cancel(j.name) }, "Cancel") : ""))));
    } catch (e) { setMessage(jobsMessage, explain(e, "Trainer.ListTrainingJobs"), "error"); }
  }

  async function cancel(name: string) {
    try {
      const j = await trainer.cancelTrainingJob({ name });
      setMessage(message, `${name}: ${TrainingJob_State[j.state]}`, "ok");
      void loadJobs();
    } catch (e) { setMessage(message, explain(e, "Trainer.CancelTrainingJob"), "error"); }
  }

  async function loadModels() {
    try {
      modelsMessage.textContent = "";
      const r = await store.listModels({ pageSize: 50 });
      models.replaceChildren(...r.models.map((m) => {
        const ref = m.metrics?.reference ?? {};
        return h("tr", { "data-model": m.name },
          h("td", {}, m.name), h("td", {}, m.production ? "production" : ""), h("td", {}, pct(m.metrics?.topKAccuracy[0])),
          h("td", {}, pct(ref["best_rule_top1"])), h("td", {}, pct(ref["row_major_top1"])), h("td", {}, pct(ref["uniform_valid_top1"])),
          h("td", {}, m.metrics ? String(m.metrics.states) : ""), h("td", {}, m.metrics?.bestRule ?? ""), h("td", {}, m.trainingJob),
          h("td", {}, m.production ? "" : h("button", { class: "promote-button", onclick: () => promoteModel(m.name) }, "Promote")));
      }));
    } catch (e) { setMessage(modelsMessage, explain(e, "DemonstrationStore.ListModels"), "error"); }
  }

  async function promoteModel(name: string) {
    try { await store.promoteModel({ name }); setMessage(message, `${name} is production; the predictor loads it.`, "ok"); void loadModels(); }
    catch (e) { setMessage(message, explain(e, "DemonstrationStore.PromoteModel"), "error"); }
  }

  root.append(
    h("h2", {}, "Train"), message,
    h("section", {}, h("h3", {}, "Start a training job"),
      h("div", { class: "row" }, field("Epochs", epochs), field("Batch", batch), field("Seed", seed), field("Learning rate", lr), field("Network", network), conv, dense),
      h("div", { class: "row" }, field("Masked loss", masked), field("Input", input), field("Person embedding", embedding), field("Test fraction", testFraction), field("Search budget (s)", budget), field("Promote when done", promote),
        h("button", { id: "train-start", class: "primary", onclick: start }, "Start training"))),
    h("section", {}, h("h3", {}, "Progress"), status, canvas),
    h("section", {}, h("h3", {}, "Jobs"), jobsMessage, h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "job"), h("th", {}, "state"), h("th", {}, "model"), h("th", {}, "top-1"), h("th", {}, "error"), h("th", {}))), jobs)),
    h("section", {}, h("h3", {}, "Model registry"), modelsMessage,
      h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "model"), h("th", {}), h("th", {}, "top-1"), h("th", {}, "best rule top-1"), h("th", {}, "row-major top-1"), h("th", {}, "uniform valid top-1"), h("th", {}, "states"), h("th", {}, "best rule"), h("th", {}, "job"), h("th", {}))), models)),
  );
  draw();
  void loadJobs();
  void loadModels();
  return () => abort.abort();
};
