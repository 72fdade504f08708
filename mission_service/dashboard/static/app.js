// The dashboard: start and stop runs, follow one live from its event stream, and show its
// map layers, drones and total uncertainty. Without a run it shows the chosen scenario.

import { ApiError, adoptTokenFromUrl, get, newest, post, readEvents, setToken, token } from "./api.js";
import { Chart } from "./chart.js";
import { formatLatLon, homeOf, localToLatLon } from "./geo.js";
import { DRONE_COLOURS, MapView } from "./mapview.js";

const ACTIVE = new Set(["starting", "running"]);
const LAYER_REFRESH_MS = 3000;
const RUN_REFRESH_MS = 5000;
const LIST_REFRESH_MS = 10000;
const RECONNECT_MS = 1000;
const DEFAULT_EID = "shannon";
const DEFAULT_METHOD = "ergodic-shannon";
const COLORMAPS = { uncertainty: "viridis", smoke: "magma", eid: "viridis" };
const VALUE_NAMES = { uncertainty: "V", smoke: "smoke", eid: "EID" };

const $ = (id) => document.getElementById(id);
const ui = {
  tokenForm: $("token-form"), token: $("token"), runForm: $("run-form"), scenario: $("scenario"),
  drones: $("drones"), method: $("method"), speedup: $("speedup"), tFinal: $("t-final"),
  tUpdate: $("t-update"), horizon: $("horizon"), modes: $("modes"), start: $("start"), stop: $("stop"),
  run: $("run"), status: $("status"), facts: $("facts"), overlay: $("smoke-overlay"),
  layerInfo: $("layer-info"), hover: $("hover"), droneList: $("drone-list"), chartSummary: $("chart-summary"),
};
const mapView = new MapView($("map-canvas"));
const chart = new Chart($("chart-canvas"));

const state = {
  scenarios: new Map(), // id -> ScenarioPublic
  methods: new Map(), // name -> MethodPublic, as GET /methods lists them
  runs: [], // RunPublic, as GET /runs lists them
  run: null, // the run followed, kept current by its events
  drones: new Map(), // String(id) -> {id, system_id, state, position, trail, plan, battery_pct, colour}
  series: [], // [[t_s, total], ...]
  layers: {}, // layer name -> {grid, info} of the shown scenario
  stream: null, // AbortController of the followed run's event stream
  timers: [],
  renderPending: false,
};

// -- what is shown ----------------------------------------------------------------------

function scenario() {
  return state.scenarios.get(state.run ? state.run.scenario_id : ui.scenario.value) ?? null;
}

function layer() {
  return document.querySelector('input[name="layer"]:checked').value;
}

function layerTime() {
  return state.run?.sim_time_s ?? 0;
}

function eidName() {
  return state.methods.get(state.run ? state.run.method : ui.method.value)?.eid ?? DEFAULT_EID;
}

function showStatus(text, { error = false } = {}) {
  ui.status.textContent = text;
  ui.status.classList.toggle("error", error);
}

function explain(error) {
  if (error instanceof ApiError && error.status === 401) return "the service wants the bearer token: enter it above";
  return error.message;
}

// -- rendering ---------------------------------------------------------------------------

function scheduleRender() {
  if (state.renderPending) return;
  state.renderPending = true;
  requestAnimationFrame(() => {
    state.renderPending = false;
    render();
  });
}

function render() {
  renderControls();
  renderFacts();
  renderMap();
  renderDrones();
  renderChart();
}

function renderControls() {
  const active = state.run !== null && ACTIVE.has(state.run.state);
  for (const field of ui.runForm.elements) field.disabled = active;
  ui.start.disabled = active || !ui.scenario.value;
  ui.stop.disabled = !active;
  const followed = ui.run.selectedOptions[0];
  if (state.run && followed?.value === state.run.id) followed.textContent = runLabel(state.run);
}

function renderFacts() {
  const run = state.run;
  const rows = [];
  if (run) {
    const o = run.observations ?? {};
    rows.push(["State", run.state], ["Method", run.method],
      ["Sim time", `${(run.sim_time_s ?? 0).toFixed(1)} of ${run.t_final_s} s`], ["Re-plans", run.replans ?? 0],
      ["Reduction", run.uncertainty_reduction_pct == null ? "n/a" : `${run.uncertainty_reduction_pct.toFixed(1)} %`],
      ["Observations", `${o.applied ?? 0} applied, ${o.malformed ?? 0} malformed, ${o.duplicates ?? 0} duplicate, ` +
        `${o.out_of_order ?? 0} out of order`]);
    if (run.error) rows.push(["Error", run.error]);
  }
  ui.facts.replaceChildren(...rows.flatMap(([term, value]) => {
    const dt = document.createElement("dt");
    const dd = document.createElement("dd");
    dt.textContent = term;
    dd.textContent = String(value);
    return [dt, dd];
  }));
}

function renderMap() {
  const shown = scenario();
  const name = layer();
  const current = state.layers[name];
  mapView.setExtent(state.run?.extent ?? shown?.extent ?? [100, 100]);
  mapView.setLayer(current?.grid ?? null, COLORMAPS[name]);
  const smoke = ui.overlay.checked && name !== "smoke" ? state.layers.smoke?.grid : null;
  mapView.setOverlay(smoke ?? null);
  mapView.setFires(shown?.fires ?? []);
  mapView.setDrones([...state.drones.values()]);
  mapView.draw();
  ui.overlay.disabled = name === "smoke";
  ui.layerInfo.textContent = shown ? current?.info ?? "loading…" : "no scenario: create one (POST /scenarios/generate)";
}

function renderDrones() {
  ui.droneList.replaceChildren(...[...state.drones.values()].map((drone) => {
    const item = document.createElement("li");
    const swatch = document.createElement("span");
    swatch.className = "swatch";
    swatch.style.background = drone.colour;
    const where = drone.position ? `(${drone.position[0].toFixed(1)}, ${drone.position[1].toFixed(1)}) m` : "no position";
    const battery = drone.battery_pct == null ? "" : `, battery ${Math.round(drone.battery_pct)} %`;
    const text = document.createElement("span");
    text.textContent = `Drone ${drone.id}${drone.system_id == null ? "" : ` (system ${drone.system_id})`}: ` +
      `${drone.state}, ${where}${battery}`;
    text.classList.toggle("lost", drone.state === "lost");
    item.dataset.drone = String(drone.id);
    item.append(swatch, text);
    return item;
  }));
}

function renderChart() {
  const run = state.run;
  chart.set(state.series, run?.t_final_s ?? 0, run?.initial_uncertainty ?? 0);
  chart.draw();
  const last = state.series.at(-1);
  ui.chartSummary.textContent = last
    ? `${state.series.length} points; total ${last[1].toPrecision(4)} at t = ${last[0].toFixed(1)} s` +
      (run?.initial_uncertainty ? `, initially ${run.initial_uncertainty.toPrecision(4)}` : "")
    : "no run followed";
}

// -- map layers ----------------------------------------------------------------------------

async function fetchLayer(name, scenarioId, t) {
  if (name === "uncertainty") {
    const map = await get(`/scenarios/${scenarioId}/map`);
    return { grid: map, info: `Uncertainty V: total ${map.total.toPrecision(4)}, ${map.reduction_pct.toFixed(1)} % ` +
      `below the initial, map version ${map.version}` };
  }
  if (name === "smoke") {
    try {
      const frame = await get(`/scenarios/${scenarioId}/forecast/frame?t=${t}`);
      return { grid: frame, info: `Smoke density, forecast frame at ${frame.time_s.toFixed(1)} s, max ${frame.max.toPrecision(3)}` };
    } catch (error) {
      if (error instanceof ApiError && error.status === 404) return { grid: null, info: "Smoke: no forecast for this scenario" };
      throw error;
    }
  }
  const method = eidName();
  const eid = await get(`/scenarios/${scenarioId}/eids/${method}?t=${t}`);
  const frame = eid.frame_time_s == null ? "no smoke forecast" : `smoke frame at ${eid.frame_time_s.toFixed(1)} s`;
  return { grid: eid, info: `EID (${method}) at ${t.toFixed(1)} s: ${frame}, max ${eid.max.toPrecision(3)}` };
}

/** Fetch the shown layer (and the smoke for the overlay) at the run's sim time, then redraw. */
async function refreshLayers() {
  const shown = scenario();
  if (!shown) return;
  const names = new Set([layer()]);
  if (ui.overlay.checked) names.add("smoke");
  const t = layerTime();
  try {
    const loaded = await Promise.all([...names].map(async (name) => [name, await fetchLayer(name, shown.id, t)]));
    if (scenario()?.id !== shown.id) return; // another scenario was chosen meanwhile
    for (const [name, value] of loaded) state.layers[name] = value;
  } catch (error) {
    showStatus(`map layers: ${explain(error)}`, { error: true });
  }
  scheduleRender();
}

// -- lists ---------------------------------------------------------------------------------

function optionOf(value, text) {
  const option = document.createElement("option");
  option.value = value;
  option.textContent = text;
  return option;
}

function runLabel(run) {
  const name = state.scenarios.get(run.scenario_id)?.name || run.scenario_id.slice(0, 8);
  return `${name}: ${run.method}, ${run.state} (${run.id.slice(0, 8)})`;
}

function scenarioLabel(s) {
  return `${s.name || "unnamed"} (${s.id.slice(0, 8)}): ${s.n_drones} drones, ${s.extent[0]} x ${s.extent[1]} m`;
}

async function refreshLists() {
  const [scenarios, runs] = await Promise.allSettled([newest("/scenarios"), newest("/runs")]);
  if (scenarios.status === "rejected") {
    showStatus(`scenarios: ${explain(scenarios.reason)}`, { error: true });
    return;
  }
  state.scenarios = new Map(scenarios.value.map((s) => [s.id, s]));
  if (runs.status === "fulfilled") state.runs = runs.value;
  else showStatus(`runs: ${explain(runs.reason)}`, { error: true });
  const chosen = ui.scenario.value;
  ui.scenario.replaceChildren(...[...state.scenarios.values()].map((s) => optionOf(s.id, scenarioLabel(s))));
  if (state.scenarios.has(chosen)) ui.scenario.value = chosen;
  const followed = ui.run.value;
  ui.run.replaceChildren(optionOf("", "None"), ...state.runs.map((r) => optionOf(r.id, runLabel(r))));
  ui.run.value = state.runs.some((r) => r.id === followed) ? followed : "";
  if (ui.scenario.value !== chosen) chooseScenario();
  else scheduleRender();
}

/** The service's search methods, into the run form's list (the first, the service's default, chosen). */
async function loadMethods() {
  try {
    const methods = (await get("/methods")).data;
    state.methods = new Map(methods.map((m) => [m.name, m]));
    ui.method.replaceChildren(...methods.map((m) => optionOf(m.name, m.label)));
    if (state.methods.has(DEFAULT_METHOD)) ui.method.value = DEFAULT_METHOD;
  } catch (error) {
    showStatus(`methods: ${explain(error)}`, { error: true });
  }
}

function chooseScenario() {
  const chosen = state.scenarios.get(ui.scenario.value);
  if (chosen) ui.drones.value = String(chosen.n_drones);
  state.layers = {};
  refreshLayers();
}

// -- following a run -------------------------------------------------------------------------

function adoptDrones(drones) {
  for (const [k, d] of drones.entries()) {
    const known = state.drones.get(String(d.id));
    state.drones.set(String(d.id), { ...d, colour: known?.colour ?? DRONE_COLOURS[k % DRONE_COLOURS.length] });
  }
}

/** Take the server's view of the followed run; its series fills in before the events' first point. */
function adoptRun(run) {
  state.run = run;
  adoptDrones(run.drones);
  const first = state.series[0]?.[0] ?? Infinity;
  state.series = [...run.total_uncertainty.filter(([t]) => t < first), ...state.series];
  scheduleRender();
}

async function resync() {
  const run = state.run;
  if (!run) return;
  try {
    const fresh = await get(`/runs/${run.id}`);
    if (state.run?.id === fresh.id) adoptRun(fresh);
  } catch (error) {
    showStatus(`run ${run.id.slice(0, 8)}: ${explain(error)}`, { error: true });
  }
}

function stopFollowing() {
  state.stream?.abort();
  state.stream = null;
  for (const timer of state.timers) clearInterval(timer);
  state.timers = [];
}

function follow(run) {
  stopFollowing();
  const changed = state.run?.scenario_id !== run.scenario_id;
  state.run = null;
  state.drones = new Map();
  state.series = [];
  if (changed) state.layers = {};
  adoptRun(run);
  if (!state.runs.some((r) => r.id === run.id)) {
    state.runs.push(run);
    ui.run.append(optionOf(run.id, runLabel(run)));
  }
  ui.run.value = run.id;
  if (state.scenarios.has(run.scenario_id)) ui.scenario.value = run.scenario_id;
  refreshLayers();
  if (ACTIVE.has(run.state)) {
    state.timers.push(setInterval(refreshLayers, LAYER_REFRESH_MS), setInterval(resync, RUN_REFRESH_MS));
    openStream(run.id);
  }
}

function unfollow() {
  stopFollowing();
  state.run = null;
  state.drones = new Map();
  state.series = [];
  ui.run.value = "";
  chooseScenario();
}

async function openStream(runId) {
  const controller = new AbortController();
  state.stream = controller;
  try {
    await readEvents(`/runs/${runId}/events`, onEvent, controller.signal);
  } catch (error) {
    if (controller.signal.aborted) return;
    showStatus(`event stream: ${explain(error)}`, { error: true });
  }
  if (state.stream !== controller) return;
  // the stream ended without a final event (its time limit, a dropped link): catch up, go on
  await resync();
  if (state.stream === controller && ACTIVE.has(state.run.state)) {
    setTimeout(() => state.stream === controller && openStream(runId), RECONNECT_MS);
  }
}

function onEvent(name, data) {
  const run = state.run;
  if (name === "progress") {
    run.sim_time_s = data.sim_time_s;
    if (run.state === "starting") run.state = "running";
    const last = state.series.at(-1);
    const fresh = !last || data.sim_time_s > last[0];
    if (data.total_uncertainty != null && fresh) state.series.push([data.sim_time_s, data.total_uncertainty]);
    for (const d of data.drones) {
      const drone = state.drones.get(String(d.id));
      if (!drone) continue;
      drone.state = d.state;
      drone.position = d.position;
      const end = drone.trail.at(-1);
      if (d.position && !(end && end[0] === d.position[0] && end[1] === d.position[1])) drone.trail.push(d.position);
    }
  } else if (name === "replan") {
    run.replans = (run.replans ?? 0) + 1;
    for (const [id, plan] of Object.entries(data.plans)) {
      const drone = state.drones.get(id);
      if (drone) drone.plan = plan;
    }
    showStatus(`re-planned at ${data.sim_time_s.toFixed(1)} s (${data.reason})`);
    refreshLayers();
  } else if (name === "drone_lost") {
    const drone = state.drones.get(String(data.id));
    if (drone) drone.state = "lost";
    showStatus(`drone ${data.id} lost at ${data.sim_time_s.toFixed(1)} s`, { error: true });
  } else if (name === "finished" || name === "failed" || name === "stopped") {
    run.state = data.state;
    run.error = data.error;
    stopFollowing();
    showStatus(`run ${data.state}${data.error ? `: ${data.error}` : ""}`, { error: name === "failed" });
    resync();
    refreshLayers();
  }
  scheduleRender();
}

// -- actions ---------------------------------------------------------------------------------

async function startRun(event) {
  event.preventDefault();
  const body = {
    scenario_id: ui.scenario.value, drones: ui.drones.valueAsNumber, method: ui.method.value,
    t_update_s: ui.tUpdate.valueAsNumber, t_final_s: ui.tFinal.valueAsNumber, speedup: ui.speedup.valueAsNumber,
    horizon: ui.horizon.valueAsNumber, modes: ui.modes.valueAsNumber,
  };
  ui.start.disabled = true;
  try {
    const run = await post("/runs", body);
    showStatus(`run ${run.id.slice(0, 8)} ${run.state}`);
    follow(run);
  } catch (error) {
    showStatus(`start: ${explain(error)}`, { error: true });
    scheduleRender();
  }
}

async function stopRun() {
  const run = state.run;
  ui.stop.disabled = true;
  try {
    const stopped = await post(`/runs/${run.id}/stop`);
    showStatus(`run ${stopped.id.slice(0, 8)} ${stopped.state}`);
    if (state.run?.id === stopped.id) adoptRun(stopped);
  } catch (error) {
    showStatus(`stop: ${explain(error)}`, { error: true });
    scheduleRender();
  }
}

async function chooseRun() {
  if (!ui.run.value) {
    unfollow();
    return;
  }
  try {
    follow(await get(`/runs/${ui.run.value}`));
  } catch (error) {
    showStatus(`run: ${explain(error)}`, { error: true });
  }
}

function hover(event) {
  const shown = scenario();
  const point = shown && mapView.pointAt(event);
  if (!point) {
    ui.hover.textContent = "Point at the map for local metres and latitude, longitude.";
    return;
  }
  const where = formatLatLon(localToLatLon(point.x, point.y, homeOf(state.run?.home ?? shown.home)));
  const value = mapView.valueAt(point.x, point.y);
  ui.hover.textContent = `x ${point.x.toFixed(1)} m, y ${point.y.toFixed(1)} m; ${where}` +
    (value == null ? "" : `; ${VALUE_NAMES[layer()]} ${value.toPrecision(3)}`);
}

// -- start -----------------------------------------------------------------------------------

async function main() {
  adoptTokenFromUrl();
  ui.token.value = token();
  ui.tokenForm.addEventListener("submit", (event) => {
    event.preventDefault();
    setToken(ui.token.value.trim());
    showStatus(ui.token.value ? "token saved in this browser" : "token cleared");
    refreshLists();
  });
  ui.runForm.addEventListener("submit", startRun);
  ui.stop.addEventListener("click", stopRun);
  ui.scenario.addEventListener("change", () => (state.run ? unfollow() : chooseScenario()));
  ui.method.addEventListener("change", () => layer() === "eid" && refreshLayers());
  ui.run.addEventListener("change", chooseRun);
  for (const input of document.querySelectorAll('input[name="layer"]')) input.addEventListener("change", () => {
    scheduleRender();
    refreshLayers();
  });
  ui.overlay.addEventListener("change", () => {
    scheduleRender();
    refreshLayers();
  });
  const canvas = $("map-canvas");
  canvas.addEventListener("mousemove", hover);
  canvas.addEventListener("mouseleave", hover);
  await loadMethods();
  await refreshLists();
  setInterval(refreshLists, LIST_REFRESH_MS);
  const active = state.runs.findLast((r) => ACTIVE.has(r.state));
  if (active) follow(active);
  else chooseScenario();
}

main();
