// The interchange JSONL (docs/interchange.md) in both directions, shared by the server (import)
// and the page (export). Lines are parsed with the same rules and messages as the C++ reader
// (core/jsonl.cc), so an error reads the same whichever tool found it; the grid and the steps are
// then checked by the store itself, which names the line it was given.
import { create } from "@bufbuild/protobuf";
import { DemoSource } from "../../gen/robotteam/v1/common_pb";
import { type Demonstration as StoreDemonstration, DemonstrationSchema as StoreDemonstrationSchema } from "../../gen/robotteam/v1/demostore_pb";

export const SOURCES = ["AR_TABLET", "SIMULATOR", "SYNTHETIC"] as const;

function got(v: unknown): string {
  if (v === null) return "null";
  if (Array.isArray(v)) return "an array";
  return typeof v === "object" ? "an object" : `a ${typeof v}`;
}

function stringField(o: Record<string, unknown>, key: string, required: boolean): string {
  const v = o[key];
  if (v === undefined) {
    if (required) throw new Error(`missing field "${key}"`);
    return "";
  }
  if (typeof v !== "string") throw new Error(`field "${key}": expected a string, got ${got(v)}`);
  return v;
}

function intField(o: Record<string, unknown>, key: string): number {
  const v = o[key];
  if (v === undefined) throw new Error(`missing field "${key}"`);
  if (typeof v !== "number" || !Number.isInteger(v)) {
    throw new Error(`field "${key}": expected an integer, got ${got(v)}`);
  }
  return v;
}

// One line of a JSONL file as a store demonstration; throws an Error whose message is the reason
// (without the line number, which the caller adds).
export function parseLine(text: string): StoreDemonstration {
  let j: unknown;
  try {
    j = JSON.parse(text);
  } catch (e) {
    throw new Error(`not valid JSON: ${(e as Error).message}`);
  }
  if (j === null || typeof j !== "object" || Array.isArray(j)) {
    throw new Error(`expected a JSON object, got ${got(j)}`);
  }
  const o = j as Record<string, unknown>;
  const structureLabel = stringField(o, "structure_id", false);
  const grid = stringField(o, "grid", true);
  const demonstrator = stringField(o, "demonstrator", true);
  if (demonstrator === "") throw new Error(`field "demonstrator": must not be empty`);
  const sourceName = stringField(o, "source", true);
  if (!(SOURCES as readonly string[]).includes(sourceName)) {
    throw new Error(`field "source": unknown source "${sourceName}" (expected AR_TABLET, SIMULATOR or SYNTHETIC)`);
  }
  const actions = o["actions"];
  if (actions === undefined) throw new Error(`missing field "actions"`);
  if (!Array.isArray(actions)) throw new Error(`field "actions": expected an array, got ${got(actions)}`);
  const parsed = actions.map((a: unknown, i: number) => {
    try {
      if (a === null || typeof a !== "object" || Array.isArray(a)) {
        throw new Error(`expected a JSON object, got ${got(a)}`);
      }
      const ao = a as Record<string, unknown>;
      return {
        level: intField(ao, "level"),
        row: intField(ao, "row"),
        col: intField(ao, "col"),
        block: stringField(ao, "block", true),
      };
    } catch (e) {
      throw new Error(`step ${i + 1}: ${(e as Error).message}`);
    }
  });
  return create(StoreDemonstrationSchema, {
    grid,
    structureLabel,
    demonstrator,
    source: DemoSource[sourceName as keyof typeof DemoSource],
    actions: parsed,
  });
}

// A stored demonstration as one canonical JSONL line, byte for byte what `rtctl export` writes.
export function toLine(d: StoreDemonstration): string {
  const q = JSON.stringify;
  const label = d.structureLabel ? `"structure_id": ${q(d.structureLabel)}, ` : "";
  const actions = d.actions
    .map((a) => `{"level": ${a.level}, "row": ${a.row}, "col": ${a.col}, "block": ${q(a.block)}}`)
    .join(", ");
  return `{${label}"grid": ${q(d.grid)}, "demonstrator": ${q(d.demonstrator)}, "source": "${DemoSource[d.source]}", "actions": [${actions}]}`;
}
