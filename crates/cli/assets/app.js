// The workbench page: one module, a section per page, all state on the server.
import { linePlot, times } from "/assets/plot.js";

const token = new URLSearchParams(location.search).get("token");
const $ = (id) => document.getElementById(id);

/// A call to the API; throws the server's message on failure.
async function api(path, { method = "GET", json, body } = {}) {
  const headers = {};
  if (token) headers.Authorization = `Bearer ${token}`;
  if (json !== undefined) { headers["Content-Type"] = "application/json"; body = JSON.stringify(json); }
  const r = await fetch(path, { method, headers, body });
  const text = await r.text();
  let value;
  try { value = text ? JSON.parse(text) : null; } catch { value = { error: text }; }
  if (!r.ok) throw new Error(value && value.error ? value.error : `${r.status} ${r.statusText}`);
  return value;
}

/// A link the browser can follow (downloads, streams): the token in the query.
const withToken = (path) => token ? `${path}${path.includes("?") ? "&" : "?"}token=${token}` : path;

function say(el, text, error = false) {
  el.textContent = text;
  el.classList.toggle("error", error);
}

function option(value, text = value) {
  const o = document.createElement("option");
  o.value = value; o.textContent = text;
  return o;
}

// ---- pages ----

const loaders = {};

function show(page) {
  for (const s of document.querySelectorAll(".page")) s.hidden = s.id !== `page-${page}`;
  for (const a of document.querySelectorAll("nav a")) a.classList.toggle("active", a.dataset.page === page);
  if (loaders[page]) loaders[page]().catch((e) => console.error(e));
}
addEventListener("hashchange", () => show(location.hash.slice(1) || "signals"));

async function status() {
  try {
    const m = await api("/api/memory");
    $("status").textContent = `server ${m.rss_kb ? (m.rss_kb / 1024).toFixed(0) + " MB" : ""}, ${m.jobs} job(s)`;
  } catch (e) { $("status").textContent = e.message; }
}

// ---- signals ----

let kinds = [];

async function loadSignals() {
  if (!kinds.length) {
    kinds = (await api("/api/signals")).kinds;
    const select = $("signal-kind");
    for (const k of kinds) select.append(option(k.kind));
    select.append(option("design", "design: fit the gimbal's envelope"));
    select.value = "multisine";
    select.addEventListener("change", () => { renderSignalParams(); preview(); });
    designForm = (await api("/api/signals/design/form")).flags;
    for (const id of ["signal-fs", "signal-seed"]) $(id).addEventListener("input", schedulePreview);
    $("signal-form").addEventListener("submit", saveSignal);
    renderSignalParams();
  }
  preview();
}

let designForm = [];

/// Inputs for command-line flags (as `/api/.../form` describes them) into `box`.
function renderFlags(box, flags) {
  for (const f of flags) {
    const label = document.createElement("label");
    label.title = f.help;
    let input;
    if (f.switch) {
      label.className = "check";
      input = document.createElement("input"); input.type = "checkbox";
      label.append(input, ` ${f.flag.slice(2)}`);
    } else {
      label.append(`${f.flag.slice(2)} `);
      if (f.choices.length) {
        input = document.createElement("select");
        if (!f.default) input.append(option("", "(default)"));
        for (const c of f.choices) input.append(option(c));
        input.value = f.default;
      } else {
        input = document.createElement("input");
        input.placeholder = f.default || f.value_name || "";
      }
      label.append(input);
    }
    input.dataset.flag = f.flag;
    input.dataset.default = f.default;
    box.append(label);
  }
}

/// The flags set in the inputs under `box`, as an argument list.
function flagArgs(box) {
  const args = [];
  for (const input of box.querySelectorAll("[data-flag]")) {
    if (input.type === "checkbox") { if (input.checked) args.push(input.dataset.flag); continue; }
    if (input.value !== "" && input.value !== input.dataset.default) args.push(input.dataset.flag, input.value);
  }
  return args;
}

async function renderDesign(box) {
  renderFlags(box, designForm);
  const label = document.createElement("label");
  label.append("model (instead of the plant) ");
  const select = document.createElement("select");
  select.id = "design-model";
  select.append(option("", "none: the plant"));
  for (const m of await api("/api/models")) select.append(option(m.name));
  label.append(select);
  box.append(label);
  box.querySelector("[data-flag='--max-angle']").value = "50%";
  box.querySelector("[data-flag='--band']").value = "0.25:50";
  box.querySelector("[data-flag='--duration']").value = "8";
}

function renderSignalParams() {
  const box = $("signal-params");
  box.innerHTML = "";
  const designing = $("signal-kind").value === "design";
  $("signal-fs").parentElement.hidden = designing;
  $("signal-seed").parentElement.hidden = designing;
  if (designing) { renderDesign(box); return; }
  const kind = kinds.find((k) => k.kind === $("signal-kind").value);
  for (const p of kind.parameters) {
    const label = document.createElement("label");
    label.textContent = `${p.flag.slice(2)} `;
    let input;
    if (p.takes === "word") {
      input = document.createElement("select");
      for (const c of p.choices) input.append(option(c));
      if (p.default !== null) input.value = p.default;
    } else {
      input = document.createElement("input");
      const d = p.default;
      input.value = d === null ? "" : p.takes === "segments"
        ? d.map((s) => `${s.duration}:${s.min}:${s.max}`).join(",")
        : Array.isArray(d) ? d.join(",") : d;
      input.placeholder = d === null ? "computed" : "";
    }
    input.dataset.name = p.name;
    input.addEventListener("input", schedulePreview);
    label.append(input);
    box.append(label);
  }
}

function signalRequest() {
  const params = {};
  for (const input of $("signal-params").querySelectorAll("[data-name]")) {
    if (input.value !== "") params[input.dataset.name] = input.value;
  }
  return {
    kind: $("signal-kind").value,
    fs: Number($("signal-fs").value),
    seed: Number($("signal-seed").value),
    params,
  };
}

let previewTimer;
function schedulePreview() { clearTimeout(previewTimer); previewTimer = setTimeout(preview, 200); }

async function preview() {
  if ($("signal-kind").value === "design") { say($("signal-message"), "design simulates the plant: press the button"); return; }
  try {
    const r = await api("/api/signals/preview", { method: "POST", json: signalRequest() });
    say($("signal-message"), `${r.samples} samples, ${(r.samples / r.fs).toFixed(3)} s`);
    linePlot($("signal-time"), times(r.samples, r.fs), [{ label: "u (V)", y: r.u }], { xlabel: "t (s)", ylabel: "u (V)" });
    const f = r.spectrum.freq_hz.slice(1), a = r.spectrum.amplitude.slice(1);
    linePlot($("signal-spectrum"), f, [{ label: "|U| (V)", y: a }], { xlabel: "f (Hz)", ylabel: "amplitude (V)", logx: true });
  } catch (e) { say($("signal-message"), e.message, true); }
}

/// Designs, saves, then plots the designed signal and says what the design predicts.
async function designSignal() {
  const name = $("signal-name").value;
  const model = $("design-model").value || undefined;
  say($("signal-message"), "designing...");
  try {
    const r = await api("/api/signals/design", { method: "POST", json: { args: flagArgs($("signal-params")), model, name } });
    const d = r.design, stop = r.stop_angle;
    say($("signal-message"), `saved ${name}: ${r.samples} samples; predicted peak |angle| ${d.peak_angle.toFixed(4)} rad${stop ? ` (${(100 * d.peak_angle / stop).toFixed(0)} % of the stop angle)` : ""}, set by the ${d.bound} limit; band power ${d.band_power.toExponential(3)} V², peak ${d.peak_u.toFixed(3)} V`);
    const f = await api(`/api/files/${name}/data?outputs=1`);
    const u = f.inputs[0];
    linePlot($("signal-time"), times(f.samples, f.fs), [{ label: "u (V)", y: u.data }], { xlabel: "t (s)", ylabel: "u (V)" });
    linePlot($("signal-spectrum"), u.spectrum.freq_hz, [{ label: "|U| (V)", y: u.spectrum.amplitude }], { xlabel: "f (Hz)", ylabel: "amplitude (V)", logx: true, logy: true });
  } catch (err) { say($("signal-message"), err.message, true); }
}

async function saveSignal(e) {
  e.preventDefault();
  if ($("signal-kind").value === "design") { designSignal(); return; }
  try {
    const r = await api("/api/signals/save", { method: "POST", json: { ...signalRequest(), name: $("signal-name").value } });
    say($("signal-message"), `saved ${r.name}: ${r.samples} samples`);
  } catch (err) { say($("signal-message"), err.message, true); }
}

// ---- data ----

async function dataFiles() { return api("/api/files"); }

async function loadData() {
  const files = await dataFiles();
  const table = $("data-files");
  table.innerHTML = "<tr><th>file</th><th>size</th><th></th></tr>";
  for (const f of files) {
    const row = table.insertRow();
    row.insertCell().textContent = f.name;
    row.insertCell().textContent = `${(f.bytes / 1024).toFixed(1)} kB`;
    const actions = row.insertCell();
    const view = document.createElement("button");
    view.textContent = "view"; view.onclick = () => viewData(f.name);
    const get = document.createElement("a");
    get.textContent = "download"; get.href = withToken(`/api/files/${f.name}`);
    const del = document.createElement("button");
    del.textContent = "delete";
    del.onclick = async () => {
      if (!confirm(`Delete ${f.name}?`)) return;
      try { await api(`/api/files/${f.name}`, { method: "DELETE" }); loadData(); }
      catch (err) { say($("data-message"), err.message, true); }
    };
    actions.append(view, " ", get, " ", del);
  }
}

async function viewData(name) {
  if ($("data-name").textContent !== name) for (const id of ["data-inputs", "data-outputs", "data-fs", "data-range"]) $(id).value = "";
  $("data-name").textContent = name;
  $("data-channels").hidden = false;
  const query = new URLSearchParams();
  for (const [key, id] of [["inputs", "data-inputs"], ["outputs", "data-outputs"], ["fs", "data-fs"], ["range", "data-range"]]) {
    if ($(id).value.trim()) query.set(key, $(id).value.trim());
  }
  try {
    const d = await api(`/api/files/${name}/data?${query}`);
    say($("data-notes"), `${name}: ${d.samples} samples at ${d.fs} Hz. ${d.notes.join(" ")}`);
    const t = times(d.samples, d.fs);
    const channels = [...d.inputs, ...d.outputs];
    const label = (c) => `${c.name}${c.unit ? ` (${c.unit})` : ""}`;
    linePlot($("data-time"), t, channels.map((c) => ({ label: label(c), y: c.data })), { xlabel: "t (s)" });
    linePlot($("data-spectrum"), channels[0].spectrum.freq_hz, channels.map((c) => ({ label: `|${label(c)}|`, y: c.spectrum.amplitude })), { xlabel: "f (Hz)", ylabel: "amplitude", logx: true, logy: true });
  } catch (e) { say($("data-notes"), e.message, true); }
}

$("data-channels").addEventListener("submit", (e) => { e.preventDefault(); viewData($("data-name").textContent); });

$("data-upload").addEventListener("change", async (e) => {
  const file = e.target.files[0];
  if (!file) return;
  try {
    const r = await api(`/api/files/${encodeURIComponent(file.name)}`, { method: "PUT", body: file });
    say($("data-message"), `uploaded ${r.name}: ${r.samples} samples at ${r.fs} Hz. ${r.notes.join(" ")}`);
    loadData();
  } catch (err) { say($("data-message"), err.message, true); }
  e.target.value = "";
});

// ---- training ----

/// The flags shown first; the others go under "More settings".
const MAIN_FLAGS = ["--structure", "--hidden", "--input-delays", "--output-delays", "--mode", "--epochs", "--trials", "--algorithm", "--seed", "--rest-start"];
let trainForm;

async function loadTrain() {
  const files = await dataFiles();
  const data = $("train-data"), chosen = new Set([...data.selectedOptions].map((o) => o.value));
  data.innerHTML = "";
  $("train-validation-files").innerHTML = "";
  for (const f of files) {
    const o = option(f.name); o.selected = chosen.has(f.name); data.append(o);
    $("train-validation-files").append(option(f.name));
  }
  if (!trainForm) {
    trainForm = (await api("/api/train/form")).flags;
    renderFlags($("train-flags"), trainForm.filter((f) => MAIN_FLAGS.includes(f.flag)));
    renderFlags($("train-more"), trainForm.filter((f) => !MAIN_FLAGS.includes(f.flag)));
    $("train-form").addEventListener("submit", startTraining);
  }
  for (const j of await api("/api/jobs")) if (j.kind === "train" && !jobViews.has(j.id)) watchJob(j);
}


async function startTraining(e) {
  e.preventDefault();
  const data = [...$("train-data").selectedOptions].map((o) => o.value);
  const validation = $("train-validation").value.trim() || undefined;
  try {
    const r = await api("/api/train", { method: "POST", json: { data, validation, model: $("train-model").value, args: flagArgs($("train-form")) } });
    say($("train-message"), `job ${r.job} started`);
    watchJob(await api(`/api/jobs/${r.job}`));
  } catch (err) { say($("train-message"), err.message, true); }
}

const jobViews = new Map();

/// A job's card: its live training curve (MSE per trial, log scale), cancel, its report.
function watchJob(job) {
  const card = document.createElement("div");
  card.className = "job panel";
  card.innerHTML = `<h3></h3><p class="state"></p><div class="plot"></div><pre class="report"></pre>`;
  card.querySelector("h3").textContent = `#${job.id} ${job.title}`;
  const cancel = document.createElement("button");
  cancel.textContent = "cancel";
  cancel.onclick = () => api(`/api/jobs/${job.id}/cancel`, { method: "POST" }).catch((e) => say(card.querySelector(".state"), e.message, true));
  card.querySelector("h3").append(" ", cancel);
  $("jobs").prepend(card);
  const view = { card, events: [], plot: null, drawn: 0, frame: 0 };
  jobViews.set(job.id, view);
  const stream = new EventSource(withToken(`/api/jobs/${job.id}/events`));
  stream.addEventListener("epochs", (m) => {
    view.events.push(...JSON.parse(m.data));
    if (!view.frame) view.frame = requestAnimationFrame(() => { view.frame = 0; drawCurve(view); });
  });
  stream.addEventListener("end", (m) => {
    stream.close();
    view.ended = true;
    const j = JSON.parse(m.data);
    cancel.remove();
    const s = j.status;
    drawCurve(view);
    const done = j.cancel_requested ? `cancelled: the model as trained so far is in ${s.result?.model}` : `done: ${s.result?.model}`;
    say(card.querySelector(".state"), s.state === "done" ? done : `failed: ${s.message}`, s.state !== "done");
    card.querySelector(".report").textContent = j.report;
    card.dataset.state = s.state;
    loaders.models && refreshModelLists();
  });
  stream.onerror = () => { if (stream.readyState === EventSource.CLOSED) say(card.querySelector(".state"), "the stream closed", true); };
  say(card.querySelector(".state"), job.status.state);
}

function drawCurve(view) {
  const ev = view.events;
  if (!ev.length) return;
  // A line per trial and phase (a free-run training starts with a one-step phase).
  const x = ev.map((_, i) => i);
  const keys = [...new Set(ev.map((e) => `${e.trial}\u0000${e.phase}`))];
  const series = keys.map((key) => {
    const [trial, phase] = key.split("\u0000");
    return { label: `trial ${Number(trial) + 1}, ${phase}`, y: ev.map((e) => (`${e.trial}\u0000${e.phase}` === key ? e.mse : null)) };
  });
  const last = ev[ev.length - 1];
  if (!view.ended) say(view.card.querySelector(".state"), `running: trial ${last.trial + 1}/${last.trials}, ${last.phase}, epoch ${last.epoch}/${last.epochs}, MSE ${last.mse?.toExponential(3)}`);
  if (!view.plot || view.drawn !== series.length) {
    view.plot = linePlot(view.card.querySelector(".plot"), x, series.map((s) => ({ ...s })), { xlabel: "epochs (all phases)", ylabel: "MSE", logy: true, height: 200 });
    view.plot.series.forEach((s) => { s.spanGaps = true; });
    view.drawn = series.length;
  } else {
    view.plot.setData([x, ...series.map((s) => s.y)]);
  }
  view.card.dataset.events = ev.length;
  view.card.dataset.draws = Number(view.card.dataset.draws || 0) + 1;
}

// ---- experiment ----

async function loadExperiment() {
  const select = $("experiment-input"), was = select.value;
  select.innerHTML = "";
  for (const f of await dataFiles()) select.append(option(f.name));
  if (was) select.value = was;
  for (const j of await api("/api/jobs")) if (j.kind === "acquire" && !jobViews.has(j.id)) watchExperiment(j, 2500);
}

function experimentRequest() {
  const virtual = $("experiment-device").value === "virtual";
  return {
    input: $("experiment-input").value,
    device: virtual ? "virtual" : $("experiment-uri").value.trim(),
    pace: $("experiment-pace").value,
    guard_plant: $("experiment-guard").value || undefined,
    output: $("experiment-output").value,
  };
}

$("experiment-device").addEventListener("change", () => {
  const virtual = $("experiment-device").value === "virtual";
  $("experiment-uri-label").hidden = virtual;
  $("experiment-pace-label").hidden = !virtual;
});

/// The safety check shown before start: |u|, slew and the guard's predicted angle.
async function checkExperiment() {
  const c = await api("/api/experiment/check", { method: "POST", json: experimentRequest() });
  const l = c.virtual_limits;
  const lines = [
    `${c.samples} samples at ${c.fs} Hz (${c.seconds.toFixed(2)} s)`,
    `peak |u| ${c.peak_u.toFixed(3)} V (virtual gimbal: at most ${l.u_max} V)`,
    `largest slew ${c.slew.toFixed(1)} V/s (at most ${l.slew_max} V/s)`,
  ];
  let safe = c.peak_u <= l.u_max && c.slew <= l.slew_max;
  if (c.guard) {
    const share = 100 * c.guard.share_of_stop;
    lines.push(`guard ${c.guard.plant}: peak |angle| ${c.guard.peak_angle.toFixed(4)} rad, ${share.toFixed(0)} % of the stop angle ${c.guard.stop_angle} rad (at most ${100 * c.guard.allowed_share} %)`);
    safe = safe && c.guard.share_of_stop <= c.guard.allowed_share;
  }
  const box = $("experiment-safety");
  box.innerHTML = "";
  for (const l of lines) { const p = document.createElement("p"); p.textContent = l; box.append(p); }
  box.classList.toggle("error", !safe);
  box.dataset.safe = safe;
  box.dataset.fs = c.fs;
  return safe;
}

$("experiment-check").addEventListener("click", () => checkExperiment().catch((e) => say($("experiment-message"), e.message, true)));

$("experiment-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  try {
    await checkExperiment();
    const r = await api("/api/experiment", { method: "POST", json: experimentRequest() });
    say($("experiment-message"), `job ${r.job} started`);
    watchExperiment(await api(`/api/jobs/${r.job}`), Number($("experiment-safety").dataset.fs));
  } catch (err) { say($("experiment-message"), err.message, true); }
});

/// An experiment's card: the measured output as it streams in, abort, the report.
function watchExperiment(job, fs) {
  jobViews.set(job.id, null);
  const card = document.createElement("div");
  card.className = "job panel";
  card.innerHTML = `<h3></h3><p class="state"></p><div class="plot"></div><pre class="report"></pre>`;
  card.querySelector("h3").textContent = `#${job.id} ${job.title}`;
  const abort = document.createElement("button");
  abort.textContent = "abort";
  abort.onclick = () => api(`/api/jobs/${job.id}/cancel`, { method: "POST" });
  card.querySelector("h3").append(" ", abort);
  $("experiments").prepend(card);
  let y = [], total = 0, frame = 0, plot = null, ended = false;
  const draw = () => {
    frame = 0;
    const x = y.map((_, i) => i / fs);
    if (!plot) plot = linePlot(card.querySelector(".plot"), x, [{ label: "y (rad/s)", y }], { xlabel: "t (s)", height: 220 });
    else plot.setData([x, y]);
    if (!ended) say(card.querySelector(".state"), `recording: ${y.length} of ${total} samples`);
    card.dataset.samples = y.length;
  };
  const stream = new EventSource(withToken(`/api/jobs/${job.id}/events`));
  stream.addEventListener("epochs", (m) => {
    for (const e of JSON.parse(m.data)) {
      if (e.first === 0) y = [];
      y.push(...e.y);
      total = e.total;
    }
    if (!frame) frame = requestAnimationFrame(draw);
  });
  stream.addEventListener("end", (m) => {
    stream.close();
    ended = true;
    const j = JSON.parse(m.data), s = j.status;
    abort.remove();
    if (y.length) draw();
    say(card.querySelector(".state"), s.state === "done" ? `recorded ${s.result.record}` : `failed: ${s.message}`, s.state !== "done");
    card.querySelector(".report").textContent = j.report;
    card.dataset.state = s.state;
  });
}

// ---- compare ----

async function refreshModelLists() {
  const models = await api("/api/models");
  const select = $("compare-models"), chosen = new Set([...select.selectedOptions].map((o) => o.value));
  select.innerHTML = "";
  for (const m of models) { const o = option(m.name, `${m.name} (${m.family ?? "unreadable"})`); o.selected = chosen.has(m.name); select.append(o); }
  return models;
}

async function loadCompare() {
  await refreshModelLists();
  const data = $("compare-data"), was = data.value;
  data.innerHTML = "";
  for (const f of await dataFiles()) data.append(option(f.name));
  if (was) data.value = was;
}

$("compare-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const models = [...$("compare-models").selectedOptions].map((o) => o.value);
  const data = $("compare-data").value;
  const mode = $("compare-mode").value, rest_start = $("compare-rest").checked;
  say($("compare-message"), "evaluating...");
  try {
    // The table has both claims, one-step and free-run; the overlay shows the mode chosen.
    const modes = ["one-step", "free-run"];
    const all = await Promise.all(models.flatMap((model) => modes.map((m) => api("/api/eval", { method: "POST", json: { model, data, mode: m, rest_start } }))));
    const results = all.filter((r) => r.mode === mode);
    const table = $("compare-metrics");
    table.innerHTML = `<tr><th>model</th><th>mode</th><th>fit (%)</th><th>RMSE</th><th>R² (1-SSE/SST)</th><th>note</th></tr>`;
    for (const r of all) {
      const m = r.metrics && r.metrics[0];
      const row = table.insertRow();
      const num = (v, f) => (v == null ? "n/a" : f(v));
      for (const v of [r.model, r.mode, m ? num(m.fit_pct, (x) => x.toFixed(2)) : "", m ? num(m.rmse, (x) => x.toExponential(3)) : "", m ? num(m.r2_det, (x) => x.toFixed(4)) : "", r.error ? `diverged at sample ${r.error.sample}` : ""]) row.insertCell().textContent = v;
    }
    if (!results.length) { say($("compare-message"), "choose at least one model", true); return; }
    const n = results[0].measured[0].length;
    const series = [{ label: "measured", y: results[0].measured[0] }];
    for (const r of results) series.push({ label: r.model, y: r.predicted ? r.predicted[0] : new Array(n).fill(null) });
    linePlot($("compare-plot"), times(n, results[0].fs), series, { xlabel: "t (s)", ylabel: "y", height: 360 });
    say($("compare-message"), `${models.length} model(s) on ${data}, ${n} samples`);
  } catch (err) { say($("compare-message"), err.message, true); }
});

// ---- study ----

async function loadStudy() {
  const box = $("study-reports");
  box.innerHTML = "";
  for (const r of await api("/api/reports")) {
    const a = document.createElement("a");
    a.href = "#study"; a.textContent = r.name;
    a.onclick = (e) => { e.preventDefault(); showReport(r.name); };
    box.append(a, " ");
  }
}

function showReport(name) {
  const frame = $("study-report");
  frame.src = withToken(`/api/reports/${name}`);
  frame.hidden = false;
}

$("study-form").addEventListener("submit", async (e) => {
  e.preventDefault();
  const name = $("study-name").value;
  try {
    const r = await api("/api/study", { method: "POST", json: { name, quick: $("study-quick").checked } });
    say($("study-message"), `job ${r.job} started`);
    const progress = $("study-progress");
    let planned = 0, done = 0, stage = "", message = "";
    const show = () => say(progress, `${stage}: ${done}/${planned} trainings. ${message}`);
    const stream = new EventSource(withToken(`/api/jobs/${r.job}/events`));
    stream.addEventListener("epochs", (m) => {
      for (const ev of JSON.parse(m.data)) {
        if (ev.planned !== undefined) planned = ev.planned;
        if (ev.stage !== undefined) stage = `stage ${ev.stage}/4 ${ev.name}`;
        if (ev.done !== undefined) done = ev.done;
        if (ev.message !== undefined) message = ev.message;
      }
      show();
      progress.dataset.done = done;
    });
    stream.addEventListener("end", (m) => {
      stream.close();
      const s = JSON.parse(m.data).status;
      if (s.state === "done") { say(progress, `done: ${done}/${planned} trainings`); showReport(s.result.report); loadStudy(); }
      else say(progress, `failed: ${s.message}`, true);
      progress.dataset.state = s.state;
    });
  } catch (err) { say($("study-message"), err.message, true); }
});

$("compare-analyse").addEventListener("click", async () => {
  const models = [...$("compare-models").selectedOptions].map((o) => o.value);
  say($("compare-analysis-message"), "validating...");
  try {
    const r = await api("/api/analysis", { method: "POST", json: { models, data: $("compare-data").value, rest_start: $("compare-rest").checked } });
    const table = $("compare-validate");
    table.innerHTML = "<tr><th>model</th><th>stability</th><th>residuals white (Ljung-Box, 99 %)</th><th>independent of the input</th><th>why</th></tr>";
    for (const v of r.validate) {
      const row = table.insertRow();
      const yes = (b) => (b === true ? "yes" : b === false ? "no" : "");
      for (const c of [v.model, v.stability ?? "", yes(v.whiteness_pass), yes(v.independence_pass), v.error ?? (v.reasons || []).join("; ")]) row.insertCell().textContent = c;
    }
    const box = $("compare-bode");
    box.innerHTML = "";
    if (r.bode_svg) {
      const img = document.createElement("img");
      img.alt = "Bode diagram";
      img.src = URL.createObjectURL(new Blob([r.bode_svg], { type: "image/svg+xml" }));
      box.append(img);
    }
    say($("compare-analysis-message"), r.bode_error ? `Bode: ${r.bode_error}` : "", Boolean(r.bode_error));
  } catch (err) { say($("compare-analysis-message"), err.message, true); }
});

// ---- models ----

async function loadModels() {
  const models = await refreshModelLists();
  const table = $("models-list");
  table.innerHTML = "<tr><th>model</th><th>family</th><th>trained on</th><th>size</th><th></th></tr>";
  for (const m of models) {
    const row = table.insertRow();
    row.insertCell().textContent = m.name;
    row.insertCell().textContent = m.family ?? m.error;
    row.insertCell().textContent = (m.data || []).join(", ");
    row.insertCell().textContent = `${(m.bytes / 1024).toFixed(1)} kB`;
    const actions = row.insertCell();
    const get = document.createElement("a");
    get.textContent = "download"; get.href = withToken(`/api/models/${m.name}`);
    const rename = document.createElement("button");
    rename.textContent = "rename";
    rename.onclick = async () => {
      const to = prompt(`Rename ${m.name} to`, m.name);
      if (!to || to === m.name) return;
      try { await api(`/api/models/${m.name}/rename`, { method: "POST", json: { to } }); loadModels(); }
      catch (err) { say($("models-message"), err.message, true); }
    };
    const c = document.createElement("span");
    if (m.family && m.family !== "neural-ss") {
      c.append(" C: ");
      for (const part of ["h", "c"]) {
        const a = document.createElement("a");
        a.textContent = `.${part}`; a.href = withToken(`/api/models/${m.name}/c/${part}`);
        c.append(a, " ");
      }
    }
    actions.append(get, " ", rename, c);
  }
}

Object.assign(loaders, { signals: loadSignals, experiment: loadExperiment, data: loadData, train: loadTrain, compare: loadCompare, study: loadStudy, models: loadModels });
show(location.hash.slice(1) || "signals");
status();
setInterval(status, 5000);
