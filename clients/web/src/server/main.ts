// The console server: serves the page (dist/) and forwards the page's Connect calls to the four
// C++ services over gRPC (HTTP/2). The services speak gRPC only and a browser cannot; Connect's
// protocol runs over plain fetch, so the page speaks it to this server and the server speaks
// gRPC onwards, method by method, with the caller's bearer token passed through unchanged: the
// services alone decide who may do what.
//
//   node dist/server.mjs [--listen HOST:PORT] [--store ADDR] [--trainer ADDR] [--predictor ADDR]
//                        [--gateway ADDR] [--tls-ca FILE] [--timeout SECONDS]
import * as fs from "node:fs";
import * as http from "node:http";
import * as path from "node:path";
import { fileURLToPath } from "node:url";
import { parseArgs } from "node:util";
import { type DescService } from "@bufbuild/protobuf";
import { type ConnectRouter, Code, ConnectError, createClient, type HandlerContext, type Transport } from "@connectrpc/connect";
import { connectNodeAdapter, createGrpcTransport } from "@connectrpc/connect-node";
import { Health, HealthCheckResponse_ServingStatus } from "../../gen/grpc/health/v1/health_pb";
import { BatchMode, DemonstrationStore } from "../../gen/robotteam/v1/demostore_pb";
import { type JobEvent, RobotGateway } from "../../gen/robotteam/v1/gateway_pb";
import { Predictor } from "../../gen/robotteam/v1/predictor_pb";
import { Trainer } from "../../gen/robotteam/v1/trainer_pb";
import { parseLine } from "../shared/interchange";

const USAGE = `Usage: node dist/server.mjs [OPTIONS]

The robotteam console: serves the page and forwards its calls to the services.

Options (each also from the environment variable shown; a flag wins):
  --listen HOST:PORT   where to serve the page (ROBOTTEAM_CONSOLE_LISTEN; default 127.0.0.1:8080;
                       port 0 picks a free one)
  --store ADDR         demonstration store (ROBOTTEAM_STORE; default 127.0.0.1:50051)
  --trainer ADDR       trainer (ROBOTTEAM_TRAINER; default 127.0.0.1:50052)
  --predictor ADDR     predictor (ROBOTTEAM_PREDICTOR; default 127.0.0.1:50053)
  --gateway ADDR       robot gateway (ROBOTTEAM_GATEWAY; default 127.0.0.1:50054)
  --tls-ca FILE        PEM CA bundle: use TLS to every service and verify it (ROBOTTEAM_TLS_CA)
  --timeout SECONDS    deadline of one unary call to a service (default 30); streams have none
  -h, --help           print this and exit

The page's bearer token (its Auth page) is passed to the services unchanged.`;

function usageError(message: string): never {
  process.stderr.write(`console: ${message}\n\n${USAGE}\n`);
  process.exit(2);
}

function parseAddress(flag: string, value: string): { host: string; port: number } {
  const m = /^(.+):(\d{1,5})$/.exec(value);
  if (!m || Number(m[2]) > 65535) usageError(`${flag}: expected HOST:PORT, got "${value}"`);
  return { host: m[1].replace(/^\[(.*)\]$/, "$1"), port: Number(m[2]) };
}

let args;
try {
  args = parseArgs({
    options: {
      listen: { type: "string" },
      store: { type: "string" },
      trainer: { type: "string" },
      predictor: { type: "string" },
      gateway: { type: "string" },
      "tls-ca": { type: "string" },
      timeout: { type: "string" },
      help: { type: "boolean", short: "h" },
    },
    strict: true,
    allowPositionals: false,
  }).values;
} catch (e) {
  usageError((e as Error).message);
}
if (args.help) {
  process.stdout.write(`${USAGE}\n`);
  process.exit(0);
}
const env = process.env;
const listen = parseAddress("--listen", args.listen ?? env.ROBOTTEAM_CONSOLE_LISTEN ?? "127.0.0.1:8080");
const addresses = {
  store: args.store ?? env.ROBOTTEAM_STORE ?? "127.0.0.1:50051",
  trainer: args.trainer ?? env.ROBOTTEAM_TRAINER ?? "127.0.0.1:50052",
  predictor: args.predictor ?? env.ROBOTTEAM_PREDICTOR ?? "127.0.0.1:50053",
  gateway: args.gateway ?? env.ROBOTTEAM_GATEWAY ?? "127.0.0.1:50054",
};
for (const [name, value] of Object.entries(addresses)) parseAddress(`--${name}`, value);
const tlsCaFile = args["tls-ca"] ?? env.ROBOTTEAM_TLS_CA ?? "";
let tlsCa: Buffer | undefined;
if (tlsCaFile) {
  try {
    tlsCa = fs.readFileSync(tlsCaFile);
  } catch (e) {
    usageError(`--tls-ca: cannot read ${tlsCaFile}: ${(e as Error).message}`);
  }
}
const timeoutS = Number(args.timeout ?? "30");
if (!(timeoutS > 0 && timeoutS <= 3600)) usageError(`--timeout: expected seconds in (0, 3600], got "${args.timeout}"`);

type ServiceKey = keyof typeof addresses;
const transports = {} as Record<ServiceKey, Transport>;
for (const key of Object.keys(addresses) as ServiceKey[]) {
  transports[key] = createGrpcTransport({
    baseUrl: `${tlsCa ? "https" : "http"}://${addresses[key]}`,
    nodeOptions: tlsCa ? { ca: tlsCa } : undefined,
    // The services' own limit is 8 MiB by default (docs/operations.md); a camera frame fits.
    readMaxBytes: 64 << 20,
  });
}

// Which service each forwarded proto service lives on.
const FORWARDED: Array<[DescService, ServiceKey]> = [
  [DemonstrationStore, "store"],
  [Trainer, "trainer"],
  [Predictor, "predictor"],
  [RobotGateway, "gateway"],
];

function forwardHeaders(ctx: HandlerContext): Record<string, string> {
  const auth = ctx.requestHeader.get("authorization");
  return auth ? { authorization: auth } : {};
}

// Names the service that could not be reached, so that the page can say which one is down.
// The upstream's metadata is dropped: its gRPC headers (content-type: application/grpc,
// grpc-status) would be copied onto the Connect response and hide the error from the page.
// A call cancelled although the page did not cancel it was cut by the connection (a plaintext
// call to a TLS service ends so): that is the service being unreachable.
function upstreamError(e: unknown, key: ServiceKey, callerCancelled = false): ConnectError {
  const err = ConnectError.from(e);
  if (err.code === Code.Canceled && !callerCancelled) {
    return new ConnectError(`${key} (${addresses[key]}): ${err.rawMessage}${tlsCa ? "" : " (does it serve TLS? see --tls-ca)"}`, Code.Unavailable);
  }
  if (err.code === Code.Unavailable || err.code === Code.DeadlineExceeded) {
    return new ConnectError(`${key} (${addresses[key]}): ${err.rawMessage}`, err.code);
  }
  return new ConnectError(err.rawMessage, err.code);
}

// Every unary and server-streaming method of a service, passed through as it is. Client streams
// cannot come from a browser (fetch has no request streams over HTTP/1.1); the one the console
// needs, the JSONL import, is /api/import below.
// The gateway sends robot poses at a fixed simulated rate, which a fast simulation turns into
// thousands a second; a page cannot draw them that fast, and forwarding them all delays the
// events that matter behind them. At most one pose per robot per POSE_PERIOD_MS is passed on
// (the proto allows the gaps: a stream skips the numbers of the poses it leaves out); every
// other event is passed on at once.
const POSE_PERIOD_MS = 100;
async function* thinPoses(events: AsyncIterable<unknown>): AsyncIterable<unknown> {
  const last = new Map<string, number>();
  for await (const ev of events as AsyncIterable<JobEvent>) {
    if (ev.kind.case === "robotPose") {
      const now = Date.now();
      const robot = ev.kind.value.robot;
      if (now - (last.get(robot) ?? 0) < POSE_PERIOD_MS) continue;
      last.set(robot, now);
    }
    yield ev;
  }
}

function forwarder(desc: DescService, key: ServiceKey) {
  const client = createClient(desc, transports[key]) as unknown as Record<string, (...a: unknown[]) => unknown>;
  const impl: Record<string, unknown> = {};
  for (const method of desc.methods) {
    const call = client[method.localName];
    if (method.methodKind === "unary") {
      impl[method.localName] = async (req: unknown, ctx: HandlerContext) => {
        try {
          return await (call(req, { headers: forwardHeaders(ctx), signal: ctx.signal, timeoutMs: timeoutS * 1000 }) as Promise<unknown>);
        } catch (e) {
          throw upstreamError(e, key, ctx.signal.aborted);
        }
      };
    } else if (method.methodKind === "server_streaming") {
      const thin = desc === RobotGateway && method.name === "StreamJobEvents" ? thinPoses : (s: AsyncIterable<unknown>) => s;
      impl[method.localName] = async function* (req: unknown, ctx: HandlerContext) {
        try {
          yield* thin(call(req, { headers: forwardHeaders(ctx), signal: ctx.signal }) as AsyncIterable<unknown>);
        } catch (e) {
          throw upstreamError(e, key, ctx.signal.aborted);
        }
      };
    }
  }
  return impl;
}

const routes = (router: ConnectRouter) => {
  for (const [desc, key] of FORWARDED) router.service(desc, forwarder(desc, key) as never);
};

// ---- the console's own endpoints

async function health() {
  const out = [];
  for (const key of Object.keys(addresses) as ServiceKey[]) {
    const client = createClient(Health, transports[key]);
    let status: string;
    try {
      const r = await client.check({ service: "" }, { timeoutMs: 2000 });
      status = HealthCheckResponse_ServingStatus[r.status];
    } catch (e) {
      status = `UNREACHABLE: ${ConnectError.from(e).rawMessage}`;
    }
    out.push({ service: key, address: addresses[key], status });
  }
  return out;
}

async function readBody(req: http.IncomingMessage, limit: number): Promise<string> {
  const chunks: Buffer[] = [];
  let size = 0;
  for await (const chunk of req) {
    size += (chunk as Buffer).length;
    if (size > limit) throw new Error(`the file is larger than ${limit >> 20} MiB`);
    chunks.push(chunk as Buffer);
  }
  return Buffer.concat(chunks).toString("utf8");
}

// JSONL import, all or nothing: every line is parsed first (a bad one names its line and nothing
// is sent), then the whole file goes to the store in one ALL_OR_NOTHING batch, each item with its
// line number, so a line the store refuses is named by the store and nothing is stored either.
async function importJsonl(req: http.IncomingMessage): Promise<[number, unknown]> {
  const text = await readBody(req, 256 << 20);
  const items: Array<{ line: bigint; demonstration: ReturnType<typeof parseLine> }> = [];
  const lines = text.split("\n");
  for (let i = 0; i < lines.length; i++) {
    const line = lines[i].trim();
    if (line === "") continue;
    try {
      items.push({ line: BigInt(i + 1), demonstration: parseLine(line) });
    } catch (e) {
      return [400, { error: `line ${i + 1}: ${(e as Error).message}`, code: "invalid_argument" }];
    }
  }
  if (items.length === 0) return [400, { error: "the file has no demonstrations", code: "invalid_argument" }];
  const store = createClient(DemonstrationStore, transports.store);
  async function* stream() {
    for (let i = 0; i < items.length; i++) {
      yield {
        mode: i === 0 ? BatchMode.ALL_OR_NOTHING : BatchMode.BATCH_MODE_UNSPECIFIED,
        line: items[i].line,
        item: { demonstration: items[i].demonstration },
      };
    }
  }
  const auth = req.headers.authorization;
  try {
    const r = await store.batchSubmitDemonstrations(stream(), { headers: auth ? { authorization: auth } : {} });
    return [200, { received: Number(r.received), stored: Number(r.stored), duplicates: Number(r.duplicates) }];
  } catch (e) {
    const err = upstreamError(e, "store");
    return [err.code === Code.Unavailable ? 503 : 400, { error: err.rawMessage, code: Code[err.code].replace(/([a-z])([A-Z])/g, "$1_$2").toLowerCase() }];
  }
}

// ---- static files

const here = path.dirname(fileURLToPath(import.meta.url));
const STATIC: Record<string, [string, string]> = {
  "/": ["index.html", "text/html; charset=utf-8"],
  "/index.html": ["index.html", "text/html; charset=utf-8"],
  "/app.js": ["app.js", "text/javascript; charset=utf-8"],
  "/app.css": ["app.css", "text/css; charset=utf-8"],
};
const files = new Map<string, Buffer>();
for (const [, [file]] of Object.entries(STATIC)) {
  const p = path.join(here, file);
  if (!fs.existsSync(p)) {
    process.stderr.write(`console: ${p} is missing: build the console first (bash clients/web/build.sh)\n`);
    process.exit(1);
  }
  files.set(file, fs.readFileSync(p));
}

function send(res: http.ServerResponse, status: number, type: string, body: string | Buffer) {
  res.writeHead(status, { "content-type": type, "cache-control": "no-cache" });
  res.end(body);
}

const rpc = connectNodeAdapter({ routes, requestPathPrefix: "/rpc" });

const server = http.createServer((req, res) => {
  const url = new URL(req.url ?? "/", "http://console");
  if (url.pathname.startsWith("/rpc/")) {
    rpc(req, res);
    return;
  }
  if (url.pathname === "/api/health" && req.method === "GET") {
    health().then((h) => send(res, 200, "application/json", JSON.stringify(h)));
    return;
  }
  if (url.pathname === "/api/config" && req.method === "GET") {
    send(res, 200, "application/json", JSON.stringify({ addresses, tls: Boolean(tlsCa) }));
    return;
  }
  if (url.pathname === "/api/import" && req.method === "POST") {
    importJsonl(req).then(
      ([status, body]) => send(res, status, "application/json", JSON.stringify(body)),
      (e) => send(res, 400, "application/json", JSON.stringify({ error: (e as Error).message, code: "invalid_argument" })),
    );
    return;
  }
  const file = STATIC[url.pathname];
  if (file && req.method === "GET") {
    send(res, 200, file[1], files.get(file[0])!);
    return;
  }
  send(res, 404, "text/plain; charset=utf-8", `not found: ${url.pathname}\n`);
});

server.on("error", (e) => {
  process.stderr.write(`console: cannot listen on ${listen.host}:${listen.port}: ${e.message}\n`);
  process.exit(1);
});
server.listen(listen.port, listen.host, () => {
  const a = server.address();
  const port = a && typeof a === "object" ? a.port : listen.port;
  const host = listen.host.includes(":") ? `[${listen.host}]` : listen.host;
  process.stderr.write(
    `console serving on http://${host}:${port} (store ${addresses.store}, trainer ${addresses.trainer}, ` +
      `predictor ${addresses.predictor}, gateway ${addresses.gateway}${tlsCa ? ", TLS" : ""})\n`,
  );
});

function stop(signal: string) {
  process.stderr.write(`console: ${signal}, stopping\n`);
  server.close();
  server.closeAllConnections?.();
  setTimeout(() => process.exit(0), 200).unref();
}
process.on("SIGTERM", () => stop("SIGTERM"));
process.on("SIGINT", () => stop("SIGINT"));
