#!/usr/bin/env node
// An independent gRPC client that knows nothing of robotteam's protos: like grpcurl, it learns
// every message and method from the servers' reflection (grpc.reflection.v1alpha) and calls them
// with JSON. It proves that a grpcurl user (or any other language's dynamic client) is served.
//
//   node reflect_call.mjs [--token TOKEN] [--timeout SECONDS] [--not-serving-ok SERVICE]...
//                         SERVICE=HOST:PORT...
//
// SERVICE is a proto service name, short or full (DemonstrationStore,
// robotteam.v1.DemonstrationStore) or a short alias (store, trainer, predictor, gateway). Several
// services may share one address. For each address it:
//   1. lists the services through reflection (grpcurl ADDR list) and fails if an expected one,
//      grpc.health.v1.Health or the reflection service itself is missing;
//   2. resolves every listed service's descriptors with their dependencies (grpcurl describe) and
//      prints its methods;
//   3. calls grpc.health.v1.Health/Check for the server ("") and each expected service and fails
//      unless each is SERVING (or NOT_SERVING for a service named by --not-serving-ok: the
//      predictor, for one, is NOT_SERVING until a model has been promoted);
//   4. calls one read-only method of each expected robotteam service with a JSON request parsed
//      against the reflected request type (grpcurl -d JSON ADDR Service/Method) and prints the
//      response as JSON. With --token the call carries `authorization: Bearer TOKEN`, and the same
//      call without a token must first be refused with UNAUTHENTICATED.
// Exit status: 0 when everything passed, 1 on any failure, 2 on a usage error.
import { createRequire } from 'node:module';

const require = createRequire(import.meta.url);
const grpc = require('@grpc/grpc-js');
const { GrpcReflection } = require('grpc-js-reflection-client');

// The read-only method called on each robotteam service, with the JSON request it sends
// (proto3 JSON mapping: lowerCamelCase or the proto field names).
const READ_ONLY = {
  'robotteam.v1.DemonstrationStore': {
    method: 'GetStatistics',
    json: '{"filter": {"workspace": "workspaces/default"}}',
  },
  'robotteam.v1.Trainer': { method: 'ListTrainingJobs', json: '{"pageSize": 10}' },
  'robotteam.v1.Predictor': { method: 'GetServingModel', json: '{}' },
  'robotteam.v1.RobotGateway': { method: 'GetStatus', json: '{}' },
};
const ALIASES = {
  store: 'robotteam.v1.DemonstrationStore',
  demostore: 'robotteam.v1.DemonstrationStore',
  trainer: 'robotteam.v1.Trainer',
  predictor: 'robotteam.v1.Predictor',
  gateway: 'robotteam.v1.RobotGateway',
};
const HEALTH = 'grpc.health.v1.Health';
const REFLECTION = 'grpc.reflection.v1alpha.ServerReflection';

function usage(message) {
  if (message) console.error(`reflect_call: ${message}`);
  console.error(
    'usage: node reflect_call.mjs [--token TOKEN] [--timeout SECONDS] [--not-serving-ok SERVICE]...\n' +
      '                             SERVICE=HOST:PORT...\n' +
      '  SERVICE: DemonstrationStore|Trainer|Predictor|RobotGateway (or robotteam.v1.NAME, or\n' +
      '  store|trainer|predictor|gateway)');
  process.exit(2);
}

function fullServiceName(name) {
  if (ALIASES[name.toLowerCase()]) return ALIASES[name.toLowerCase()];
  if (name.includes('.')) return name;
  return `robotteam.v1.${name}`;
}

function parseArgs(argv) {
  const options = { token: '', timeoutSeconds: 10, targets: new Map(), notServingOk: new Set() };
  for (let i = 0; i < argv.length; i++) {
    const arg = argv[i];
    if (arg === '--token') {
      if (i + 1 >= argv.length) usage('--token needs a value');
      options.token = argv[++i];
    } else if (arg === '--timeout') {
      options.timeoutSeconds = Number(argv[++i]);
      if (!(options.timeoutSeconds > 0)) usage('--timeout needs a positive number of seconds');
    } else if (arg === '--not-serving-ok') {
      if (i + 1 >= argv.length) usage('--not-serving-ok needs a service');
      options.notServingOk.add(fullServiceName(argv[++i]));
    } else if (arg === '-h' || arg === '--help') {
      usage();
    } else if (arg.startsWith('-')) {
      usage(`unknown option ${arg}`);
    } else {
      const eq = arg.indexOf('=');
      if (eq <= 0 || eq === arg.length - 1) usage(`expected SERVICE=HOST:PORT, got "${arg}"`);
      const service = fullServiceName(arg.slice(0, eq));
      const address = arg.slice(eq + 1);
      if (!/^[^:]+:\d+$/.test(address) && !/^\[.*\]:\d+$/.test(address)) {
        usage(`expected HOST:PORT, got "${address}"`);
      }
      if (!options.targets.has(address)) options.targets.set(address, []);
      options.targets.get(address).push(service);
    }
  }
  if (options.targets.size === 0) usage('no SERVICE=HOST:PORT given');
  return options;
}

const options = parseArgs(process.argv.slice(2));
const credentials = grpc.credentials.createInsecure();
let failures = 0;
let passes = 0;

function pass(what) {
  passes++;
  console.log(`  ok    ${what}`);
}
function fail(what) {
  failures++;
  console.log(`  FAIL  ${what}`);
}
function deadline() {
  return new Date(Date.now() + options.timeoutSeconds * 1000);
}
function callOptions() {
  return { deadline: deadline() };
}
function short(text, limit = 400) {
  return text.length <= limit ? text : `${text.slice(0, limit)}... (${text.length} characters)`;
}
function errorText(err) {
  if (err && typeof err.code === 'number') {
    return `${grpc.status[err.code] ?? err.code}: ${err.details ?? err.message}`;
  }
  // grpc-js-reflection-client wraps the gRPC error.
  if (err && err.message && typeof err.message === 'object') return errorText(err.message);
  return String(err && err.message ? err.message : err);
}

function lowerCamel(name) {
  return name.replace(/_([a-z0-9])/g, (_, c) => c.toUpperCase());
}

// Rewrites a proto3-JSON object into the reflected type's own field names (protobufjs keeps the
// descriptor's names), refusing unknown fields as grpcurl does.
function toFieldNames(type, object, path) {
  if (object === null || typeof object !== 'object' || Array.isArray(object)) {
    throw new Error(`${path || type.fullName}: expected a JSON object`);
  }
  type.resolveAll();
  const byJsonName = new Map();
  for (const field of type.fieldsArray) {
    byJsonName.set(field.name, field);
    byJsonName.set(lowerCamel(field.name), field);
  }
  const out = {};
  for (const [key, value] of Object.entries(object)) {
    const field = byJsonName.get(key);
    if (!field) throw new Error(`${path || type.fullName}: no field "${key}" in ${type.fullName}`);
    const where = path ? `${path}.${key}` : key;
    const nested = field.resolvedType && field.resolvedType.fieldsArray ? field.resolvedType : null;
    if (nested && field.map) {
      out[field.name] = Object.fromEntries(
        Object.entries(value).map(([k, v]) => [k, toFieldNames(nested, v, `${where}[${k}]`)]));
    } else if (nested && field.repeated) {
      out[field.name] = value.map((v, i) => toFieldNames(nested, v, `${where}[${i}]`));
    } else if (nested) {
      out[field.name] = toFieldNames(nested, value, where);
    } else {
      out[field.name] = value;
    }
  }
  return out;
}

// A unary call on a generic channel, with messages encoded and decoded by reflected types only.
function unaryCall(client, service, method, requestType, responseType, request, metadata) {
  return new Promise((resolve, reject) => {
    client.makeUnaryRequest(
      `/${service}/${method}`,
      (message) => Buffer.from(requestType.encode(message).finish()),
      (bytes) => responseType.decode(bytes),
      request,
      metadata,
      callOptions(),
      (err, response) => (err ? reject(err) : resolve(response)));
  });
}

function toJson(type, message) {
  return JSON.stringify(
    type.toObject(message, { longs: String, enums: String, bytes: String, json: true }));
}

async function checkAddress(address, expected) {
  console.log(`== ${address} (expecting ${expected.join(', ')})`);
  const reflection = new GrpcReflection(address, credentials);
  const client = new grpc.Client(address, credentials);
  try {
    // 1. List.
    let listed;
    try {
      listed = await reflection.listServices('*', callOptions());
    } catch (err) {
      fail(`list services through reflection: ${errorText(err)}`);
      return;
    }
    pass(`reflection lists ${listed.length} services: ${listed.join(', ')}`);
    for (const name of [...expected, HEALTH, REFLECTION]) {
      if (listed.includes(name)) pass(`${name} is listed`);
      else fail(`${name} is not listed by reflection`);
    }

    // 2. Describe every listed service; keep the descriptors for the calls.
    const roots = new Map();
    for (const name of listed) {
      try {
        const descriptor = await reflection.getDescriptorBySymbol(name, callOptions());
        const root = descriptor.getProtobufJsRoot();
        const service = root.lookupService(name);
        const methods = service.methodsArray.map((m) => {
          const stream = `${m.requestStream ? 'stream ' : ''}`;
          const back = `${m.responseStream ? 'stream ' : ''}`;
          return `${m.name}(${stream}${m.requestType.replace(/^\./, '')}) returns (${back}${m.responseType.replace(/^\./, '')})`;
        });
        roots.set(name, root);
        pass(`describe ${name}: ${methods.length} methods`);
        for (const line of methods) console.log(`          rpc ${line}`);
      } catch (err) {
        fail(`describe ${name}: ${errorText(err)}`);
      }
    }

    // 3. Health of the server and of each expected service.
    const healthRoot = roots.get(HEALTH);
    if (healthRoot) {
      const check = healthRoot.lookupService(HEALTH).methods.Check;
      check.resolve();
      for (const service of ['', ...expected]) {
        const request = check.resolvedRequestType.fromObject({ service });
        try {
          const response = await unaryCall(client, HEALTH, 'Check', check.resolvedRequestType,
                                            check.resolvedResponseType, request,
                                            new grpc.Metadata());
          const json = toJson(check.resolvedResponseType, response);
          const status = check.resolvedResponseType.toObject(response, { enums: String }).status;
          // The server as a whole follows its one robotteam service.
          const allowed = expected.some((e) => options.notServingOk.has(e) && (service === '' || service === e));
          if (status === 'SERVING') {
            pass(`${HEALTH}/Check ${JSON.stringify({ service })} -> ${json}`);
          } else if (status === 'NOT_SERVING' && allowed) {
            pass(`${HEALTH}/Check ${JSON.stringify({ service })} -> ${json} (allowed by --not-serving-ok)`);
          } else {
            fail(`${HEALTH}/Check ${JSON.stringify({ service })} -> ${json}, want SERVING`);
          }
        } catch (err) {
          fail(`${HEALTH}/Check ${JSON.stringify({ service })}: ${errorText(err)}`);
        }
      }
    }

    // 4. One read-only call per expected robotteam service, its request built from JSON.
    for (const service of expected) {
      const plan = READ_ONLY[service];
      if (!plan) {
        fail(`${service}: no read-only method known to this script (add one to READ_ONLY)`);
        continue;
      }
      const root = roots.get(service);
      if (!root) continue;  // already failed above
      const method = root.lookupService(service).methods[plan.method];
      if (!method) {
        fail(`${service} has no method ${plan.method} in its reflected descriptor`);
        continue;
      }
      method.resolve();
      const call = `${service}/${plan.method} ${plan.json}`;
      let request;
      try {
        const object = toFieldNames(method.resolvedRequestType, JSON.parse(plan.json), '');
        const problem = method.resolvedRequestType.verify(object);
        if (problem) throw new Error(problem);
        request = method.resolvedRequestType.fromObject(object);
      } catch (err) {
        fail(`${call}: the request does not fit ${method.resolvedRequestType.fullName}: ${err.message}`);
        continue;
      }
      if (options.token) {
        try {
          await unaryCall(client, service, plan.method, method.resolvedRequestType,
                          method.resolvedResponseType, request, new grpc.Metadata());
          fail(`${call} without a token succeeded; want UNAUTHENTICATED`);
        } catch (err) {
          if (err.code === grpc.status.UNAUTHENTICATED) pass(`${call} without a token -> ${errorText(err)}`);
          else fail(`${call} without a token: ${errorText(err)}; want UNAUTHENTICATED`);
        }
      }
      const metadata = new grpc.Metadata();
      if (options.token) metadata.set('authorization', `Bearer ${options.token}`);
      try {
        const response = await unaryCall(client, service, plan.method, method.resolvedRequestType,
                                          method.resolvedResponseType, request, metadata);
        pass(`${call} -> ${short(toJson(method.resolvedResponseType, response))}`);
      } catch (err) {
        fail(`${call}: ${errorText(err)}`);
      }
    }
  } finally {
    client.close();
  }
}

for (const [address, expected] of options.targets) {
  await checkAddress(address, expected);
}
console.log(`${passes} passed, ${failures} failed`);
process.exit(failures === 0 ? 0 : 1);
