// Record: the simulator in the page. A person builds a target block by block; the order is
// submitted to the store as a demonstration with source SIMULATOR. One click or tap per block
// (the block the target needs there, unless a type is chosen), one to submit.
import { DemoSource } from "../../gen/robotteam/v1/common_pb";
import { explain, store } from "./api";
import { type Act, applyAll, countBlocks, DEFAULT_SPEC, parseGrid, placeable, refusal, renderLevels, type Spec, symbolOf } from "./grid";
import { field, h, newRequestId, type Page, setMessage } from "./ui";

const DRAFT_KEY = "robotteam.record.draft";
const NAME_KEY = "robotteam.demonstrator";

interface Draft { grid: string; actions: Act[]; requestId: string; stored: string }

function loadDraft(): Draft | null {
  try {
    const d = JSON.parse(localStorage.getItem(DRAFT_KEY) ?? "null") as Draft | null;
    return d && typeof d.grid === "string" && Array.isArray(d.actions) ? d : null;
  } catch {
    return null;
  }
}

export let spec: Spec = DEFAULT_SPEC;
export async function loadSpec(): Promise<Spec> {
  try {
    const w = await store.getWorkspace({ name: "workspaces/default" });
    if (w.spec) spec = { levels: w.spec.levels, rows: w.spec.rows, cols: w.spec.cols, blockTypes: w.spec.blockTypes.map((b) => ({ name: b.name, symbol: b.symbol })) };
  } catch {
    // The default spec is the store's "workspaces/default"; the banner says if the store is down.
  }
  return spec;
}

export const recordPage: Page = (root) => {
  let draft: Draft | null = loadDraft();
  const save = () => (draft ? localStorage.setItem(DRAFT_KEY, JSON.stringify(draft)) : localStorage.removeItem(DRAFT_KEY));

  const name = h("input", { id: "record-demonstrator", placeholder: "your name", value: localStorage.getItem(NAME_KEY) ?? "" });
  name.addEventListener("input", () => localStorage.setItem(NAME_KEY, name.value.trim()));
  const picker = h("select", { id: "record-structure" }, h("option", { value: "" }, "choose a structure from the store"));
  const gridInput = h("input", { id: "record-grid", placeholder: "or type a grid: xox../...../.....|.x.../...../.....", size: 40 });
  const blockChoice = h("select", { id: "record-block" }, h("option", { value: "" }, "the block the target needs"));
  const levels = h("div", { id: "record-levels" });
  const material = h("div", { id: "record-material", class: "material" });
  const message = h("div", { id: "record-message", class: "message" });
  const submit = h("button", { id: "record-submit", class: "primary" }, "Submit");
  const undo = h("button", { id: "record-undo" }, "Undo");
  const reset = h("button", { id: "record-reset" }, "Reset");
  const again = h("button", { id: "record-again" }, "Record it again");

  root.append(
    h("h2", {}, "Record a demonstration"),
    h("div", { class: "row" }, field("Demonstrator", name), field("Target", picker), gridInput,
      h("button", { id: "record-use-grid", onclick: () => start(gridInput.value.trim()) }, "Use grid")),
    h("div", { class: "row" }, field("Block", blockChoice), undo, reset, submit, again),
    levels, material, message,
    h("p", { class: "hint" }, "Grey cells are the target's blocks still to place; a green edge marks those that can be placed now. Placed blocks show the step that placed them. The draft is kept in this browser until it is stored."),
  );

  function target() {
    return draft ? parseGrid(spec, draft.grid) : null;
  }

  function render() {
    const t = target();
    again.hidden = !draft?.stored;
    submit.disabled = !draft || Boolean(draft.stored);
    undo.disabled = !draft || draft.actions.length === 0 || Boolean(draft.stored);
    if (!draft || !t) {
      levels.replaceChildren(h("p", {}, "Choose a target structure to start."));
      material.replaceChildren();
      return;
    }
    const built = applyAll(spec, draft.actions);
    const step = new Map(draft.actions.map((a, i) => [`${a.level}-${a.row}-${a.col}`, i + 1]));
    renderLevels(spec, levels, (l, r, c, el) => {
      const placed = built[l][r][c];
      const wanted = t[l][r][c];
      if (placed) {
        el.classList.add("placed", `block-${symbolOf(spec, placed) === "o" ? "cylinder" : "cube"}`);
        el.textContent = String(step.get(`${l}-${r}-${c}`));
      } else if (wanted) {
        el.classList.add("ghost");
        el.textContent = symbolOf(spec, wanted);
        if (placeable(t, built, l, r, c)) el.classList.add("placeable");
      }
      el.addEventListener("click", () => place(l, r, c));
    }, "rc");
    const need = countBlocks(t);
    const have = countBlocks(built);
    material.replaceChildren(...spec.blockTypes.filter((b) => need.has(b.name)).map((b) => {
      const n = need.get(b.name) ?? 0;
      const p = have.get(b.name) ?? 0;
      return h("span", { class: "count", id: `record-count-${b.name}` }, `${b.name}: ${p} placed of ${n}, ${n - p} left`);
    }), h("span", { class: "count" }, `${draft.actions.length} of ${[...need.values()].reduce((a, b) => a + b, 0)} blocks`));
  }

  function start(grid: string) {
    if (!grid) return;
    try {
      parseGrid(spec, grid);
    } catch (e) {
      setMessage(message, `Not a grid: ${(e as Error).message}`, "error");
      return;
    }
    draft = { grid, actions: [], requestId: newRequestId("console-record"), stored: "" };
    save();
    setMessage(message, `Target ${grid}: place its blocks, bottom up.`);
    render();
  }

  function place(level: number, row: number, col: number) {
    const t = target();
    if (!draft || !t) return;
    if (draft.stored) {
      setMessage(message, `Already stored as ${draft.stored}: press "Record it again" for a new demonstration.`, "error");
      return;
    }
    const block = blockChoice.value || t[level][row][col] || spec.blockTypes[0].name;
    const a: Act = { level, row, col, block };
    const why = refusal(t, applyAll(spec, draft.actions), a);
    if (why) {
      setMessage(message, `Refused: ${why}`, "error");
      return;
    }
    draft.actions.push(a);
    save();
    setMessage(message, `Placed ${block} at (level ${level}, row ${row}, col ${col}).`);
    render();
  }

  undo.addEventListener("click", () => {
    if (!draft || draft.actions.length === 0) return;
    const a = draft.actions.pop()!;
    save();
    setMessage(message, `Took back ${a.block} at (level ${a.level}, row ${a.row}, col ${a.col}).`);
    render();
  });
  reset.addEventListener("click", () => {
    if (!draft) return;
    draft = { grid: draft.grid, actions: [], requestId: newRequestId("console-record"), stored: "" };
    save();
    setMessage(message, "Started again.");
    render();
  });
  again.addEventListener("click", () => draft && start(draft.grid));
  picker.addEventListener("change", () => start(picker.value));

  submit.addEventListener("click", async () => {
    const t = target();
    if (!draft || !t || draft.stored) return;
    const total = [...countBlocks(t).values()].reduce((a, b) => a + b, 0);
    if (draft.actions.length < total) {
      setMessage(message, `Refused: the build is not complete: ${draft.actions.length} of ${total} blocks placed`, "error");
      return;
    }
    const who = name.value.trim();
    if (!who) {
      setMessage(message, "Refused: enter the demonstrator's name first.", "error");
      name.focus();
      return;
    }
    submit.disabled = true;
    setMessage(message, "Submitting...");
    try {
      const d = await store.submitDemonstration({
        demonstration: { grid: draft.grid, demonstrator: who, source: DemoSource.SIMULATOR, actions: draft.actions },
        clientRequestId: draft.requestId,
      });
      draft.stored = d.name;
      save();
      setMessage(message, `Stored as ${d.name}`, "ok");
    } catch (e) {
      // The build stays as it is (and in the draft): Submit retries with the same request id.
      setMessage(message, `Store error (press Submit to retry): ${explain(e, "DemonstrationStore.SubmitDemonstration")}`, "error");
    }
    render();
  });

  void (async () => {
    await loadSpec();
    for (const b of spec.blockTypes) blockChoice.append(h("option", { value: b.name }, b.name));
    try {
      const r = await store.listStructures({ pageSize: 200 });
      for (const s of r.structures) picker.append(h("option", { value: s.grid }, `${s.label || s.name} (${s.blockCount} blocks, ${s.demonstrationCount} demos) ${s.grid}`));
    } catch (e) {
      setMessage(message, explain(e, "DemonstrationStore.ListStructures"), "error");
    }
    if (draft) {
      if (!gridInput.value) gridInput.value = draft.grid;
      if (!message.textContent) setMessage(message, draft.stored ? `Stored as ${draft.stored}` : `Draft restored: ${draft.actions.length} blocks placed.`);
    }
    render();
    root.dataset.ready = "1";
    root.dataset.readyAt = String(performance.now());
  })();
  render();
  return () => {};
};

