// Data: the store's structures and demonstrations with paging and filters, one demonstration
// replayed step by step, the statistics (order agreement per structure), and JSONL import
// (all or nothing, the bad line named) and export (canonical, as `rtctl export` writes it).
import { create } from "@bufbuild/protobuf";
import { DemonstrationFilterSchema, DemoSource } from "../../gen/robotteam/v1/common_pb";
import { type Demonstration, ListStructuresRequest_DemonstrationPresence as Presence } from "../../gen/robotteam/v1/demostore_pb";
import { toLine } from "../shared/interchange";
import { explain, store, token } from "./api";
import { applyAll, parseGrid, renderLevels, symbolOf } from "./grid";
import { loadSpec, spec } from "./record";
import { field, h, type Page, setMessage } from "./ui";

const PAGE = 10;

// Next/previous over a List method's page tokens.
class Pager {
  tokens: string[] = [""];
  index = 0;
  next = "";
  current(): string { return this.tokens[this.index]; }
  forward(): void { if (this.next) { this.tokens = this.tokens.slice(0, this.index + 1); this.tokens.push(this.next); this.index++; } }
  back(): void { if (this.index > 0) this.index--; }
  restart(): void { this.tokens = [""]; this.index = 0; this.next = ""; }
}

export const dataPage: Page = (root) => {
  const message = h("div", { id: "data-message", class: "message" });

  // ---- statistics
  const stats = h("div", { id: "data-stats" });
  async function loadStats() {
    try {
      const s = await store.getStatistics({});
      const per = [...s.perStructure].sort((a, b) => Number(b.demonstrations - a.demonstrations)).slice(0, 15);
      stats.replaceChildren(
        h("p", { id: "data-stats-summary" }, `${s.demonstrations} demonstrations of ${s.structures} structures by ${s.demonstrators} demonstrators; ${s.stateActionPairs} state-action pairs. ` +
          `By source: ${Object.entries(s.bySource).map(([k, v]) => `${k} ${v}`).join(", ") || "none"}. ` +
          `Mean pairwise order agreement ${s.meanPairwiseOrderAgreement.toFixed(3)}, mean modal order share ${s.meanModalOrderShare.toFixed(3)} (structures with two or more demonstrations).`),
        h("table", { class: "table" },
          h("thead", {}, h("tr", {}, h("th", {}, "structure"), h("th", {}, "grid"), h("th", {}, "demos"), h("th", {}, "distinct orders"), h("th", {}, "pairwise agreement"), h("th", {}, "modal share"))),
          h("tbody", {}, ...per.map((p) => h("tr", {}, h("td", {}, p.structure), h("td", { class: "mono" }, p.grid), h("td", {}, String(p.demonstrations)),
            h("td", {}, String(p.distinctOrders)), h("td", {}, p.pairwiseOrderAgreement.toFixed(3)), h("td", {}, p.modalOrderShare.toFixed(3)))))),
      );
    } catch (e) {
      stats.replaceChildren(h("p", { class: "message error" }, explain(e, "DemonstrationStore.GetStatistics")));
    }
  }

  // ---- structures
  const sPager = new Pager();
  const sMin = h("input", { id: "structures-min", type: "number", min: 0, size: 4 });
  const sMax = h("input", { id: "structures-max", type: "number", min: 0, size: 4 });
  const sPresence = h("select", { id: "structures-presence" },
    h("option", { value: String(Presence.DEMONSTRATION_PRESENCE_UNSPECIFIED) }, "all"),
    h("option", { value: String(Presence.WITH_DEMONSTRATIONS) }, "with demonstrations"),
    h("option", { value: String(Presence.WITHOUT_DEMONSTRATIONS) }, "without demonstrations"));
  const sBody = h("tbody", { id: "structures-rows" });
  const sInfo = h("span", { id: "structures-info" });
  async function loadStructures() {
    try {
      const r = await store.listStructures({ pageSize: PAGE, pageToken: sPager.current(), minBlocks: Number(sMin.value) || 0, maxBlocks: Number(sMax.value) || 0, demonstrations: Number(sPresence.value) });
      sPager.next = r.nextPageToken;
      sInfo.textContent = `page ${sPager.index + 1}, ${r.totalSize} structures match`;
      sBody.replaceChildren(...r.structures.map((s) => h("tr", {},
        h("td", {}, h("a", { href: "#", onclick: (ev: Event) => { ev.preventDefault(); dStructure.value = s.name; dPager.restart(); void loadDemos(); } }, s.name)),
        h("td", {}, s.label), h("td", { class: "mono" }, s.grid), h("td", {}, String(s.blockCount)), h("td", {}, String(s.demonstrationCount)))));
    } catch (e) {
      setMessage(message, explain(e, "DemonstrationStore.ListStructures"), "error");
    }
  }

  // ---- demonstrations
  const dPager = new Pager();
  const dWho = h("input", { id: "demos-demonstrator", placeholder: "demonstrator", size: 10 });
  const dSource = h("select", { id: "demos-source" }, h("option", { value: "" }, "any source"),
    ...["AR_TABLET", "SIMULATOR", "SYNTHETIC"].map((s) => h("option", { value: s }, s)));
  const dStructure = h("input", { id: "demos-structure", placeholder: "structures/ID", size: 14 });
  const dBody = h("tbody", { id: "demos-rows" });
  const dInfo = h("span", { id: "demos-info" });
  function filter() {
    return create(DemonstrationFilterSchema, {
      demonstrators: dWho.value.trim() ? [dWho.value.trim()] : [],
      sources: dSource.value ? [DemoSource[dSource.value as keyof typeof DemoSource]] : [],
      structures: dStructure.value.trim() ? [dStructure.value.trim()] : [],
    });
  }
  async function loadDemos() {
    try {
      const r = await store.listDemonstrations({ pageSize: PAGE, pageToken: dPager.current(), filter: filter() });
      dPager.next = r.nextPageToken;
      dInfo.textContent = `page ${dPager.index + 1}, ${r.totalSize} demonstrations match`;
      dBody.replaceChildren(...r.demonstrations.map((d) => h("tr", {},
        h("td", {}, h("a", { href: "#", class: "replay-link", onclick: (ev: Event) => { ev.preventDefault(); replay(d); } }, d.name)),
        h("td", {}, d.structure), h("td", {}, d.demonstrator), h("td", {}, DemoSource[d.source]), h("td", {}, String(d.actions.length)))));
    } catch (e) {
      setMessage(message, explain(e, "DemonstrationStore.ListDemonstrations"), "error");
    }
  }

  // ---- replay
  const rTitle = h("div", { id: "replay-title" });
  const rLevels = h("div", { id: "replay-levels" });
  const rStep = h("span", { id: "replay-step" });
  let current: Demonstration | null = null;
  let step = 0;
  function drawReplay() {
    if (!current) return;
    const d = current;
    const target = parseGrid(spec, d.grid);
    const built = applyAll(spec, d.actions.slice(0, step));
    const order = new Map(d.actions.slice(0, step).map((a, i) => [`${a.level}-${a.row}-${a.col}`, i + 1]));
    renderLevels(spec, rLevels, (l, r, c, el) => {
      if (built[l][r][c]) {
        el.classList.add("placed", `block-${symbolOf(spec, built[l][r][c]) === "o" ? "cylinder" : "cube"}`);
        el.textContent = String(order.get(`${l}-${r}-${c}`));
        if (order.get(`${l}-${r}-${c}`) === step) el.classList.add("latest");
      } else if (target[l][r][c]) {
        el.classList.add("ghost");
        el.textContent = symbolOf(spec, target[l][r][c]);
      }
    });
    const a = d.actions[step - 1];
    rStep.textContent = step === 0 ? `step 0 of ${d.actions.length}: nothing placed` : `step ${step} of ${d.actions.length}: ${a.block} at (level ${a.level}, row ${a.row}, col ${a.col})`;
  }
  function replay(d: Demonstration) {
    current = d;
    step = 0;
    rTitle.textContent = `${d.name}: ${d.structure} by ${d.demonstrator} (${DemoSource[d.source]})`;
    drawReplay();
  }

  // ---- import / export
  const file = h("input", { id: "import-file", type: "file", accept: ".jsonl,.json,.txt" });
  const importResult = h("div", { id: "import-result", class: "message" });
  const exportLink = h("a", { id: "export-link", hidden: true }, "download");
  async function doImport() {
    const f = file.files?.[0];
    if (!f) { setMessage(importResult, "Choose a JSONL file first.", "error"); return; }
    setMessage(importResult, `Importing ${f.name}...`);
    const headers: Record<string, string> = { "content-type": "application/x-ndjson" };
    if (token()) headers.authorization = `Bearer ${token()}`;
    try {
      const r = await fetch("/api/import", { method: "POST", headers, body: await f.text() });
      const body = await r.json() as { error?: string; code?: string; received?: number; stored?: number; duplicates?: number };
      if (body.error) {
        const denied = body.code === "permission_denied" || body.code === "unauthenticated";
        setMessage(importResult, denied ? `not allowed: DemonstrationStore.BatchSubmitDemonstrations needs the demonstrator role (${body.error})`
          : `Nothing stored: ${body.error}`, "error");
      } else {
        setMessage(importResult, `Imported ${f.name}: ${body.stored} stored, ${body.duplicates} already there, of ${body.received} lines.`, "ok");
        void refreshAll();
      }
    } catch (e) {
      setMessage(importResult, `Import failed: ${(e as Error).message}`, "error");
    }
  }
  async function doExport() {
    setMessage(importResult, "Exporting...");
    const lines: string[] = [];
    let pageToken = "";
    try {
      do {
        const r = await store.listDemonstrations({ pageSize: 500, pageToken, filter: filter() });
        for (const d of r.demonstrations) lines.push(toLine(d));
        pageToken = r.nextPageToken;
      } while (pageToken);
    } catch (e) {
      setMessage(importResult, explain(e, "DemonstrationStore.ListDemonstrations"), "error");
      return;
    }
    const blob = new Blob([lines.map((l) => `${l}\n`).join("")], { type: "application/x-ndjson" });
    exportLink.href = URL.createObjectURL(blob);
    exportLink.download = "demonstrations.jsonl";
    exportLink.hidden = false;
    exportLink.dataset.lines = String(lines.length);
    exportLink.textContent = `download demonstrations.jsonl (${lines.length} lines)`;
    setMessage(importResult, `Exported ${lines.length} demonstrations (the filter above applies).`, "ok");
    exportLink.click();
  }

  async function refreshAll() {
    await Promise.all([loadStats(), loadStructures(), loadDemos()]);
  }

  root.append(
    h("h2", {}, "Data"), message,
    h("section", {}, h("h3", {}, "Import and export (interchange JSONL)"),
      h("div", { class: "row" }, file, h("button", { id: "import-button", onclick: doImport }, "Import (all or nothing)"),
        h("button", { id: "export-button", onclick: doExport }, "Export"), exportLink),
      importResult),
    h("section", {}, h("h3", {}, "Statistics"), stats),
    h("section", {}, h("h3", {}, "Structures"),
      h("div", { class: "row" }, field("Min blocks", sMin), field("Max blocks", sMax), field("Demonstrations", sPresence),
        h("button", { id: "structures-apply", onclick: () => { sPager.restart(); void loadStructures(); } }, "Filter"),
        h("button", { id: "structures-prev", onclick: () => { sPager.back(); void loadStructures(); } }, "Previous"),
        h("button", { id: "structures-next", onclick: () => { sPager.forward(); void loadStructures(); } }, "Next"), sInfo),
      h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "name"), h("th", {}, "label"), h("th", {}, "grid"), h("th", {}, "blocks"), h("th", {}, "demos"))), sBody)),
    h("section", {}, h("h3", {}, "Demonstrations"),
      h("div", { class: "row" }, dWho, dSource, dStructure,
        h("button", { id: "demos-apply", onclick: () => { dPager.restart(); void loadDemos(); } }, "Filter"),
        h("button", { id: "demos-prev", onclick: () => { dPager.back(); void loadDemos(); } }, "Previous"),
        h("button", { id: "demos-next", onclick: () => { dPager.forward(); void loadDemos(); } }, "Next"), dInfo),
      h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "name"), h("th", {}, "structure"), h("th", {}, "demonstrator"), h("th", {}, "source"), h("th", {}, "steps"))), dBody)),
    h("section", {}, h("h3", {}, "Replay"), rTitle,
      h("div", { class: "row" },
        h("button", { id: "replay-first", onclick: () => { step = 0; drawReplay(); } }, "First"),
        h("button", { id: "replay-prev", onclick: () => { step = Math.max(0, step - 1); drawReplay(); } }, "Previous step"),
        h("button", { id: "replay-next", onclick: () => { if (current) step = Math.min(current.actions.length, step + 1); drawReplay(); } }, "Next step"),
        h("button", { id: "replay-last", onclick: () => { if (current) step = current.actions.length; drawReplay(); } }, "Last"), rStep),
      rLevels),
  );
  void loadSpec().then(refreshAll);
  return () => {};
};
