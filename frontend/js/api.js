// Thin client of the public taskgrasp HTTP API (v1). Every failure becomes an ApiError that
// carries the RFC 9457 problem body, so the page can show it in words.

export class ApiError extends Error {
  /**
   * @param {object} problem  problem+json body: {title, detail, status, errors?}
   */
  constructor(problem) {
    super(problemText(problem));
    this.problem = problem;
    this.status = problem.status;
  }
}

/** Human-readable text of a problem body, including 422 field errors. */
export function problemText(problem) {
  const lines = [];
  const head = problem.title || `HTTP ${problem.status || "error"}`;
  lines.push(problem.status ? `${head} (${problem.status})` : head);
  if (problem.detail && problem.detail !== problem.title) lines.push(String(problem.detail));
  for (const e of problem.errors || []) {
    if (typeof e === "string") { lines.push(`• ${e}`); continue; }
    const loc = Array.isArray(e.loc) ? e.loc.filter((p) => p !== "body").join(".") : (e.loc || e.field || "");
    lines.push(`• ${loc ? loc + ": " : ""}${e.msg || e.message || JSON.stringify(e)}`);
  }
  return lines.join("\n");
}

async function toProblem(resp) {
  const text = await resp.text();
  try {
    const body = JSON.parse(text);
    if (body && typeof body === "object") {
      if (!body.title && body.detail && typeof body.detail !== "string") {
        // FastAPI default 422 shape: {"detail": [{loc, msg}, ...]}
        return { title: resp.statusText || "Invalid request", status: resp.status, errors: body.detail };
      }
      return { status: resp.status, ...body };
    }
  } catch { /* not JSON: fall through */ }
  return { title: resp.statusText || "Request failed", status: resp.status, detail: text.slice(0, 500) };
}

const KEY_STORE = "taskgrasp.apiKey";

/**
 * API key for servers run with TASKGRASP_API_KEY: from the page URL (`/?api_key=...`), else what
 * the user typed when the server first answered 401; kept in sessionStorage (this tab only).
 */
function apiKey() {
  const fromUrl = new URLSearchParams(window.location.search).get("api_key");
  if (fromUrl) sessionStorage.setItem(KEY_STORE, fromUrl);
  return fromUrl || sessionStorage.getItem(KEY_STORE) || "";
}

/** A URL with the API key as a query parameter (EventSource cannot send headers). */
export function withKey(path) {
  const key = apiKey();
  return key ? `${path}${path.includes("?") ? "&" : "?"}api_key=${encodeURIComponent(key)}` : path;
}

// One prompt at a time: requests that meet a 401 together share it, so the user is asked once.
let keyPrompt = null;

/** Ask the user for the API key (once for all waiting requests); true if one was given. */
function askForKey(rejected) {
  if (!keyPrompt) {
    keyPrompt = Promise.resolve().then(() => {
      const text = rejected
        ? "That API key was not accepted. API key of this taskgrasp server:"
        : "This taskgrasp server needs an API key:";
      const key = (window.prompt(text) || "").trim();
      if (key) sessionStorage.setItem(KEY_STORE, key);
      return Boolean(key);
    }).finally(() => { setTimeout(() => { keyPrompt = null; }, 0); });
  }
  return keyPrompt;
}

async function send(method, path, { json, form, signal, accept }) {
  const init = { method, headers: { Accept: accept || "application/json, application/problem+json" }, signal };
  const key = apiKey();
  if (key) init.headers["X-API-Key"] = key;
  if (json !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(json);
  } else if (form) {
    init.body = form;
  }
  try {
    return { resp: await fetch(path, init), key };
  } catch (err) {
    throw new ApiError({ title: "Server unreachable", detail: `${method} ${path}: ${err.message}` });
  }
}

/**
 * fetch() that resolves to the ok Response or throws ApiError; on a 401 it asks for the key once.
 * `opts`: {json, form, signal, accept} (accept: the Accept header, default JSON).
 */
export async function fetchOk(method, path, opts = {}) {
  let { resp, key } = await send(method, path, opts);
  if (resp.status === 401) {
    // Another request may have got the key meanwhile; else ask (once, shared).
    const current = apiKey();
    if ((current && current !== key) || await askForKey(Boolean(key))) {
      ({ resp } = await send(method, path, opts));
    }
  }
  if (!resp.ok) {
    const problem = await toProblem(resp);
    if (resp.status === 401) {
      sessionStorage.removeItem(KEY_STORE);
      problem.detail = `${problem.detail || ""}\nThis server needs an API key: reload the page to enter it.`;
    }
    throw new ApiError(problem);
  }
  return resp;
}

/** fetch() that resolves to parsed JSON or throws ApiError (see fetchOk). */
export async function request(method, path, opts = {}) {
  const resp = await fetchOk(method, path, opts);
  if (resp.status === 204) return null;
  const body = await resp.json();
  return { body, status: resp.status, location: resp.headers.get("Location") };
}

export const api = {
  uploadMesh: (file, units) => {
    const form = new FormData();
    form.append("file", file, file.name);
    form.append("units", units);
    return request("POST", "/v1/meshes", { form }).then((r) => r.body);
  },
  meshInfo: (id) => request("GET", `/v1/meshes/${id}`).then((r) => r.body),
  subdivideMesh: (id, maxEdgeMm) =>
    request("POST", `/v1/meshes/${id}/subdivide`, { json: { max_edge_mm: maxEdgeMm } }).then((r) => r.body),
  geometry: (id) => request("GET", `/v1/meshes/${id}/geometry`).then((r) => r.body),
  examples: () => request("GET", "/v1/examples").then((r) => r.body),
  exampleMesh: (name) => request("POST", `/v1/examples/${encodeURIComponent(name)}/mesh`).then((r) => r.body),
  exampleTask: (name) => request("GET", `/v1/examples/${encodeURIComponent(name)}/task`).then((r) => r.body),
  grippers: () => request("GET", "/v1/grippers").then((r) => r.body),
  openapi: () => request("GET", "/openapi.json").then((r) => r.body),
  submitJob: (spec) => request("POST", "/v1/jobs", { json: spec }).then((r) => r.body),
  job: (id) => request("GET", `/v1/jobs/${id}`).then((r) => r.body),
  result: (id) => request("GET", `/v1/jobs/${id}/result`).then((r) => r.body),
  cancelJob: (id) => request("DELETE", `/v1/jobs/${id}`).then((r) => r && r.body),
};
