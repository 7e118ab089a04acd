// Validates Kubernetes manifests offline: every YAML document of every .yaml/.yml file under the
// given folders is checked against the Kubernetes API's schema of its apiVersion and kind (the
// JSON schemas of the OpenAPI spec, compiled to ajv validators, that kubernetes-models ships:
// Kubernetes 1.27), with unknown fields refused (as `kubectl apply --validate=strict` does),
// and then across documents: every Secret, ConfigMap and PersistentVolumeClaim a pod uses is
// defined, every Service selects a workload, every probe's port is a container port.
//
//   node validate.mjs DIR...     prints one line per document; exit 1 naming file, document and
//                                path of every error
import { readFileSync, readdirSync, statSync } from "node:fs";
import { join, relative } from "node:path";
import { parseAllDocuments } from "yaml";

const errors = [];
const fail = (where, message) => errors.push(`${where}: ${message}`);

function yamlFiles(dir) {
  const out = [];
  for (const entry of readdirSync(dir).sort()) {
    const path = join(dir, entry);
    if (statSync(path).isDirectory()) out.push(...yamlFiles(path));
    else if (/\.ya?ml$/.test(entry)) out.push(path);
  }
  return out;
}

// The model class of apiVersion/kind: "apps/v1" Deployment is kubernetes-models/apps/v1/Deployment,
// "v1" Service is kubernetes-models/v1/Service.
async function modelOf(apiVersion, kind) {
  if (!/^([a-z0-9.-]+\/)?v[0-9]+((alpha|beta)[0-9]+)?$/.test(apiVersion) || !/^[A-Z][A-Za-z]+$/.test(kind)) {
    return null;
  }
  try {
    const module = await import(`kubernetes-models/${apiVersion}/${kind}`);
    return module[kind] ?? null;
  } catch (e) {
    // Only "no such model"; a package that cannot load at all is the test's failure, said as such.
    if (e.code === "ERR_MODULE_NOT_FOUND" || e.code === "ERR_PACKAGE_PATH_NOT_EXPORTED") return null;
    throw e;
  }
}

// Kubernetes' schemas leave additionalProperties open, so a misspelt field ("readinesProbe")
// would pass them, where the API server in strict mode refuses it. The compiled validators carry
// no schema text to read the known fields from, so the validator runs on a proxy that records
// which fields it looks up on each object: a field it never looked up is one the schema does not
// define. An object whose keys it enumerated is a map (labels, data, resources) and any key goes.
function tracked(value, info) {
  if (value === null || typeof value !== "object") return value;
  const node = { read: new Set(), enumerated: false, children: new Map() };
  info.set(value, node);
  return new Proxy(value, {
    get(target, key, receiver) {
      const child = Reflect.get(target, key, receiver);
      if (typeof key !== "string") return child;
      node.read.add(key);
      if (child === null || typeof child !== "object") return child;
      if (!node.children.has(key)) node.children.set(key, tracked(child, info));
      return node.children.get(key);
    },
    ownKeys(target) {
      node.enumerated = true;
      return Reflect.ownKeys(target);
    },
  });
}

function unknownFields(value, info, path, out) {
  const node = info.get(value);
  if (!node) return out;  // never reached by the validator: reported at its parent
  for (const key of Object.keys(value)) {
    const at = Array.isArray(value) ? `${path}[${key}]` : path ? `${path}.${key}` : key;
    if (!Array.isArray(value) && !node.enumerated && !node.read.has(key)) {
      out.push(at);
      continue;
    }
    const child = value[key];
    if (child !== null && typeof child === "object") unknownFields(child, info, at, out);
  }
  return out;
}

const seen = { Secret: new Set(), ConfigMap: new Set(), PersistentVolumeClaim: new Set() };
const workloads = [];  // {where, labels, pod}
const services = [];   // {where, selector}

for (const dir of process.argv.slice(2)) {
  const files = yamlFiles(dir);
  if (files.length === 0) fail(dir, "no .yaml or .yml file");
  for (const file of files) {
    const name = relative(process.cwd(), file);
    const text = readFileSync(file, "utf8");
    const docs = parseAllDocuments(text, { prettyErrors: true, uniqueKeys: true });
    let index = 0;
    for (const doc of docs) {
      index++;
      const where = `${name} document ${index}`;
      if (doc.errors.length > 0) {
        for (const e of doc.errors) fail(where, `YAML: ${e.message.split("\n")[0]}`);
        continue;
      }
      const object = doc.toJS();
      if (object === null || object === undefined) continue;  // an empty document
      const { apiVersion, kind } = object;
      const Model = await modelOf(apiVersion, kind);
      if (!Model) {
        fail(where, `no Kubernetes schema for apiVersion ${JSON.stringify(apiVersion)} kind ${JSON.stringify(kind)}`);
        continue;
      }
      const label = `${where} (${kind} ${object.metadata?.name ?? "?"})`;
      if (typeof object.metadata?.name !== "string") {
        fail(label, "metadata.name: missing");
        continue;
      }
      const info = new Map();
      try {
        // The model's validate() runs the compiled schema on `this`: here, the tracking proxy.
        Model.prototype.validate.call(tracked(object, info));
      } catch (e) {
        // ajv's errors: "instancePath message", one per problem.
        const list = e.errors ?? [{ instancePath: "", message: e.message }];
        for (const err of list) {
          const extra = err.params?.additionalProperty ? ` (${err.params.additionalProperty})` : "";
          fail(label, `${err.instancePath || "/"} ${err.message}${extra}`);
        }
        continue;
      }
      const unknown = unknownFields(object, info, "", []);
      for (const path of unknown) fail(label, `${path}: unknown field`);
      if (unknown.length === 0) console.log(`ok ${label}`);
      collect(object, label);
    }
  }
}

function collect(object, where) {
  const kind = object.kind;
  if (kind in seen) seen[kind].add(object.metadata.name);
  if (kind === "StatefulSet") {
    for (const t of object.spec.volumeClaimTemplates ?? []) seen.PersistentVolumeClaim.add(t.metadata?.name);
  }
  if (kind === "Service") services.push({ where, selector: object.spec?.selector ?? {} });
  if (["Deployment", "StatefulSet", "DaemonSet", "Job"].includes(kind)) {
    const template = object.spec.template;
    const labels = template.metadata?.labels ?? {};
    const match = object.spec.selector?.matchLabels ?? {};
    for (const [k, v] of Object.entries(match)) {
      if (labels[k] !== v) fail(where, `spec.selector.matchLabels.${k}: the pod template's labels do not have ${k}=${v}`);
    }
    workloads.push({ where, labels, pod: template.spec, object });
  }
}

for (const { where, pod, object } of workloads) {
  const claimTemplates = new Set((object.spec.volumeClaimTemplates ?? []).map((t) => t.metadata?.name));
  const volumes = new Set();
  for (const v of pod.volumes ?? []) {
    volumes.add(v.name);
    if (v.secret && !seen.Secret.has(v.secret.secretName)) fail(where, `volume ${v.name}: Secret ${v.secret.secretName} is not defined`);
    if (v.configMap && !seen.ConfigMap.has(v.configMap.name)) fail(where, `volume ${v.name}: ConfigMap ${v.configMap.name} is not defined`);
    if (v.persistentVolumeClaim && !seen.PersistentVolumeClaim.has(v.persistentVolumeClaim.claimName)) {
      fail(where, `volume ${v.name}: PersistentVolumeClaim ${v.persistentVolumeClaim.claimName} is not defined`);
    }
  }
  for (const c of pod.containers ?? []) {
    const at = `${where} container ${c.name}`;
    for (const m of c.volumeMounts ?? []) {
      if (!volumes.has(m.name) && !claimTemplates.has(m.name)) fail(at, `volumeMount ${m.name}: no such volume`);
    }
    for (const e of c.envFrom ?? []) {
      if (e.configMapRef && !seen.ConfigMap.has(e.configMapRef.name)) fail(at, `envFrom: ConfigMap ${e.configMapRef.name} is not defined`);
      if (e.secretRef && !seen.Secret.has(e.secretRef.name)) fail(at, `envFrom: Secret ${e.secretRef.name} is not defined`);
    }
    for (const e of c.env ?? []) {
      const s = e.valueFrom?.secretKeyRef;
      if (s && !seen.Secret.has(s.name)) fail(at, `env ${e.name}: Secret ${s.name} is not defined`);
      const m = e.valueFrom?.configMapKeyRef;
      if (m && !seen.ConfigMap.has(m.name)) fail(at, `env ${e.name}: ConfigMap ${m.name} is not defined`);
    }
    const ports = c.ports ?? [];
    for (const probe of ["readinessProbe", "livenessProbe", "startupProbe"]) {
      const p = c[probe];
      if (!p) continue;
      const port = p.grpc?.port ?? p.tcpSocket?.port ?? p.httpGet?.port;
      const known = ports.some((q) => q.containerPort === port || (q.name !== undefined && q.name === port));
      if (port !== undefined && !known) fail(at, `${probe}: port ${port} is not one of the container's ports`);
    }
  }
}

for (const { where, selector } of services) {
  const entries = Object.entries(selector);
  if (entries.length === 0) continue;
  if (!workloads.some((w) => entries.every(([k, v]) => w.labels[k] === v))) {
    fail(where, `spec.selector ${JSON.stringify(selector)} selects no workload's pods`);
  }
}

if (errors.length > 0) {
  for (const e of errors) console.error(e);
  console.error(`${errors.length} error(s)`);
  process.exit(1);
}
