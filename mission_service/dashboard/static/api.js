// The service's HTTP API as seen from the page: JSON requests with the bearer token, and
// server-sent event streams read with fetch (EventSource cannot send an Authorization
// header, so streams work when the service protects reads too).

const TOKEN_KEY = "mission-service-token";

export class ApiError extends Error {
  /** An error answer: its status and its problem details (RFC 9457: title, detail, errors), or null. */
  constructor(status, detail, problem = null) {
    super(`${status}: ${detail}`);
    this.status = status;
    this.problem = problem;
  }
}

export function token() {
  return localStorage.getItem(TOKEN_KEY) ?? "";
}

export function setToken(value) {
  if (value) localStorage.setItem(TOKEN_KEY, value);
  else localStorage.removeItem(TOKEN_KEY);
}

/** Store a `?token=` of the page's address and drop it from the address bar and history. */
export function adoptTokenFromUrl() {
  const url = new URL(window.location.href);
  const value = url.searchParams.get("token");
  if (value === null) return;
  setToken(value);
  url.searchParams.delete("token");
  window.history.replaceState(null, "", url);
}

function headers(accept, extra = {}) {
  const result = { Accept: accept, ...extra };
  const bearer = token();
  if (bearer) result.Authorization = `Bearer ${bearer}`;
  return result;
}

/** The ApiError of an error answer: the service's are problem details (application/problem+json). */
async function failure(response) {
  const problem = await response.json().catch(() => null);
  const detail = typeof problem?.detail === "string" ? problem.detail : (problem?.title ?? response.statusText);
  return new ApiError(response.status, detail, problem);
}

async function request(method, path, body) {
  const init = { method, headers: headers("application/json") };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  const response = await fetch(path, init);
  if (!response.ok) throw await failure(response);
  return response.status === 204 ? null : response.json();
}

export const get = (path) => request("GET", path);
export const post = (path, body) => request("POST", path, body);

const PAGE = 1000; // the most items a list answers at once

/** The newest items of a list endpoint (`?offset=&limit=`, answered as data and count), oldest first. */
export async function newest(path) {
  const first = await get(`${path}?limit=${PAGE}`);
  if (first.count <= first.data.length) return first.data;
  return (await get(`${path}?offset=${first.count - PAGE}&limit=${PAGE}`)).data;
}

/**
 * Read the server-sent events of `path`, calling `onEvent(name, data)` with each event's
 * parsed JSON data, until the server ends the stream or `signal` aborts it.
 */
export async function readEvents(path, onEvent, signal) {
  const response = await fetch(path, { headers: headers("text/event-stream"), signal, cache: "no-store" });
  if (!response.ok) throw await failure(response);
  const reader = response.body.pipeThrough(new TextDecoderStream()).getReader();
  let buffer = "";
  let name = "message";
  let data = [];
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buffer += value;
    const lines = buffer.split("\n");
    buffer = lines.pop();
    for (const raw of lines) {
      const line = raw.endsWith("\r") ? raw.slice(0, -1) : raw;
      if (line === "") {
        if (data.length) onEvent(name, JSON.parse(data.join("\n")));
        name = "message";
        data = [];
        continue;
      }
      if (line.startsWith(":")) continue;
      const colon = line.indexOf(":");
      const field = colon < 0 ? line : line.slice(0, colon);
      const text = colon < 0 ? "" : line.slice(colon + 1).replace(/^ /, "");
      if (field === "event") name = text;
      else if (field === "data") data.push(text);
    }
  }
}
