// Auth: the bearer token the page sends (the same tokens and roles as rtctl, from the services'
// --token-file), a check of it, and which role each method needs (from the protos).
import { allMethods, explain, roleName, setToken, store, token } from "./api";
import { h, type Page, setMessage } from "./ui";

export const authPage: Page = (root) => {
  const input = h("input", { id: "auth-token", type: "password", size: 40, value: token(), placeholder: "bearer token (empty: none, for services in open mode)" });
  const message = h("div", { id: "auth-message", class: "message" });
  const rows = allMethods().map((m) => h("tr", {}, h("td", {}, m.service.replace("robotteam.v1.", "")), h("td", {}, m.method), h("td", {}, roleName(m.role))));
  async function check() {
    try {
      await store.listWorkspaces({ pageSize: 1 });
      setMessage(message, token() ? "The store accepts this token (demonstrator or above). Actions that need more say so when refused." : "No token: the services are in open mode (every caller is admin) or will refuse.", "ok");
    } catch (e) {
      setMessage(message, explain(e, "DemonstrationStore.ListWorkspaces"), "error");
    }
  }
  root.append(
    h("h2", {}, "Auth"),
    h("p", {}, "The services read TOKEN ROLE lines from their --token-file. Roles are ordered: demonstrator (record, read, plan), operator (also robots, builds, emergency stop), admin (also train, promote, faults). The token is kept in this browser only and sent to the services as Authorization: Bearer."),
    h("div", { class: "row" }, input,
      h("button", { id: "auth-save", class: "primary", onclick: () => { setToken(input.value.trim()); void check(); } }, "Save and check"),
      h("button", { id: "auth-clear", onclick: () => { input.value = ""; setToken(""); setMessage(message, "Token cleared."); } }, "Clear")),
    message,
    h("h3", {}, "The role each method needs"),
    h("table", { class: "table" }, h("thead", {}, h("tr", {}, h("th", {}, "service"), h("th", {}, "method"), h("th", {}, "role"))), h("tbody", {}, ...rows)),
  );
  return () => {};
};
