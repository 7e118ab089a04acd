// The page's clients of the four services (through the console server), the bearer token, and
// how a failed call is shown: "not allowed" with the role the method needs (read from the protos'
// min_role option, the same source the services enforce), or which service is down.
import { type DescMethod, type DescService, getOption } from "@bufbuild/protobuf";
import { Code, ConnectError, createClient, type Client, type Interceptor } from "@connectrpc/connect";
import { createConnectTransport } from "@connectrpc/connect-web";
import { min_role, Role } from "../../gen/robotteam/v1/common_pb";
import { DemonstrationStore } from "../../gen/robotteam/v1/demostore_pb";
import { RobotGateway } from "../../gen/robotteam/v1/gateway_pb";
import { Predictor } from "../../gen/robotteam/v1/predictor_pb";
import { Trainer } from "../../gen/robotteam/v1/trainer_pb";

const TOKEN_KEY = "robotteam.token";

export function token(): string {
  return localStorage.getItem(TOKEN_KEY) ?? "";
}
export function setToken(t: string): void {
  if (t) localStorage.setItem(TOKEN_KEY, t);
  else localStorage.removeItem(TOKEN_KEY);
}

const auth: Interceptor = (next) => async (req) => {
  const t = token();
  if (t) req.header.set("authorization", `Bearer ${t}`);
  return next(req);
};

const transport = createConnectTransport({
  baseUrl: `${location.origin}/rpc`,
  useBinaryFormat: true,
  interceptors: [auth],
});

export const store: Client<typeof DemonstrationStore> = createClient(DemonstrationStore, transport);
export const trainer: Client<typeof Trainer> = createClient(Trainer, transport);
export const predictor: Client<typeof Predictor> = createClient(Predictor, transport);
export const gateway: Client<typeof RobotGateway> = createClient(RobotGateway, transport);

const SERVICES: DescService[] = [DemonstrationStore, Trainer, Predictor, RobotGateway];

export function roleName(r: Role): string {
  return Role[r].toLowerCase();
}

// "RobotGateway.EmergencyStop" -> the lowest role that may call it.
export function methodRole(service: DescService, methodName: string): Role {
  const m: DescMethod | undefined = service.methods.find((x) => x.name === methodName || x.localName === methodName);
  return m ? getOption(m, min_role) : Role.UNSPECIFIED;
}

export function allMethods(): Array<{ service: string; method: string; role: Role }> {
  return SERVICES.flatMap((s) => s.methods.map((m) => ({ service: s.name, method: m.name, role: getOption(m, min_role) })));
}

export const listeners = { serviceDown: (_msg: string) => {} };

// A call's failure for people. `what` names the method, as "RobotGateway.EmergencyStop".
export function explain(e: unknown, what: string): string {
  const err = ConnectError.from(e);
  const [svc, method] = what.split(".");
  const service = SERVICES.find((s) => s.name === svc);
  if (err.code === Code.PermissionDenied || err.code === Code.Unauthenticated) {
    const role = service ? roleName(methodRole(service, method)) : "a higher";
    const tokenState = token() ? "the token on the Auth page does not have it" : "no token is set on the Auth page";
    return `not allowed: ${what} needs the ${role} role (${tokenState}; the service said: ${err.rawMessage})`;
  }
  if (err.code === Code.Unavailable) {
    listeners.serviceDown(err.rawMessage);
    return `service unavailable: ${err.rawMessage} (retrying in the background; see the banner)`;
  }
  return `${Code[err.code].replace(/([a-z])([A-Z])/g, "$1_$2").toUpperCase()}: ${err.rawMessage}`;
}

export function isDenied(e: unknown): boolean {
  const c = ConnectError.from(e).code;
  return c === Code.PermissionDenied || c === Code.Unauthenticated;
}

export interface HealthRow { service: string; address: string; status: string }
export async function health(): Promise<HealthRow[]> {
  const r = await fetch("/api/health");
  return (await r.json()) as HealthRow[];
}
