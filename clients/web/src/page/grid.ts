// The structure text form and the placement rule, as the core has them (core/structure.cc,
// core/state.cc), so that the Record page can refuse a placement at once with the same words the
// store would use on submit.
export interface BlockType { name: string; symbol: string }
export interface Spec { levels: number; rows: number; cols: number; blockTypes: BlockType[] }
export interface Act { level: number; row: number; col: number; block: string }

export const DEFAULT_SPEC: Spec = {
  levels: 3, rows: 3, cols: 5,
  blockTypes: [{ name: "CUBE", symbol: "x" }, { name: "CYLINDER", symbol: "o" }],
};

// cells[level][row][col]: a block type's name, or "" for empty.
export type Cells = string[][][];

export function emptyCells(spec: Spec): Cells {
  return Array.from({ length: spec.levels }, () =>
    Array.from({ length: spec.rows }, () => Array<string>(spec.cols).fill("")));
}

export function parseGrid(spec: Spec, text: string): Cells {
  const cells = emptyCells(spec);
  const levels = text.trim().split("|");
  if (levels.length > spec.levels) throw new Error(`${levels.length} levels; the workspace has ${spec.levels}`);
  levels.forEach((lt, l) => {
    const rows = lt.split("/");
    if (rows.length !== spec.rows) throw new Error(`level ${l}: ${rows.length} rows; the workspace has ${spec.rows}`);
    rows.forEach((rt, r) => {
      if (rt.length !== spec.cols) throw new Error(`level ${l}, row ${r}: ${rt.length} columns; the workspace has ${spec.cols}`);
      [...rt].forEach((ch, c) => {
        if (ch === ".") return;
        const t = spec.blockTypes.find((b) => b.symbol === ch);
        if (!t) throw new Error(`level ${l}, row ${r}, col ${c}: unknown symbol "${ch}"`);
        cells[l][r][c] = t.name;
      });
    });
  });
  return cells;
}

// The canonical text form: trailing empty levels omitted.
export function formatGrid(spec: Spec, cells: Cells): string {
  const levels = cells.map((lv) => lv.map((row) => row.map((b) => (b ? spec.blockTypes.find((t) => t.name === b)!.symbol : ".")).join("")).join("/"));
  while (levels.length > 1 && !/[^./]/.test(levels[levels.length - 1])) levels.pop();
  return levels.join("|");
}

export function countBlocks(cells: Cells): Map<string, number> {
  const m = new Map<string, number>();
  for (const lv of cells) for (const row of lv) for (const b of row) if (b) m.set(b, (m.get(b) ?? 0) + 1);
  return m;
}

export function describe(a: Act): string {
  return `${a.block} at (level ${a.level}, row ${a.row}, col ${a.col})`;
}

// The built cells after `actions` (assumed valid).
export function applyAll(spec: Spec, actions: Act[]): Cells {
  const built = emptyCells(spec);
  for (const a of actions) built[a.level][a.row][a.col] = a.block;
  return built;
}

// Why `a` cannot be placed now, in core/state.cc's words, or "" when it can.
export function refusal(target: Cells, built: Cells, a: Act): string {
  const wanted = target[a.level][a.row][a.col];
  if (!wanted) return `${describe(a)}: the structure has no block there`;
  if (wanted !== a.block) return `${describe(a)}: the structure needs a ${wanted} there`;
  if (built[a.level][a.row][a.col]) return `${describe(a)}: the cell is already filled`;
  if (a.level > 0 && !built[a.level - 1][a.row][a.col]) return `${describe(a)}: nothing beneath it yet`;
  return "";
}

export function placeable(target: Cells, built: Cells, level: number, row: number, col: number): boolean {
  const wanted = target[level][row][col];
  return Boolean(wanted) && !built[level][row][col] && (level === 0 || Boolean(built[level - 1][row][col]));
}

// Renders three (or spec.levels) level panels. `cell(l, r, c, el)` decorates each cell element.
export function renderLevels(spec: Spec, container: HTMLElement, cell: (l: number, r: number, c: number, el: HTMLElement) => void, idPrefix = ""): void {
  container.replaceChildren();
  container.classList.add("levels");
  for (let l = 0; l < spec.levels; l++) {
    const panel = document.createElement("div");
    panel.className = "level";
    const title = document.createElement("div");
    title.className = "level-title";
    title.textContent = l === 0 ? "Level 0 (ground)" : `Level ${l}`;
    panel.append(title);
    const grid = document.createElement("div");
    grid.className = "cells";
    grid.style.gridTemplateColumns = `repeat(${spec.cols}, 1fr)`;
    for (let r = 0; r < spec.rows; r++) {
      for (let c = 0; c < spec.cols; c++) {
        const el = document.createElement("div");
        el.className = "cell";
        if (idPrefix) el.id = `${idPrefix}-${l}-${r}-${c}`;
        el.dataset.level = String(l);
        el.dataset.row = String(r);
        el.dataset.col = String(c);
        cell(l, r, c, el);
        grid.append(el);
      }
    }
    panel.append(grid);
    container.append(panel);
  }
}

export function symbolOf(spec: Spec, block: string): string {
  return spec.blockTypes.find((t) => t.name === block)?.symbol ?? "?";
}
