// railmoo browser page: runs list, launch form, live run page, compare view.
"use strict";

const $ = (sel) => document.querySelector(sel);
let token = sessionStorage.getItem("moo-token") || null;
let problems = [];
let stopLive = () => {};

async function api(path, options = {}) {
  const headers = { ...(options.headers || {}) };
  if (token) headers["Authorization"] = `Bearer ${token}`;
  if (options.json !== undefined) {
    headers["Content-Type"] = "application/json";
    options = { ...options, body: JSON.stringify(options.json), method: options.method || "POST" };
  }
  const r = await fetch(path, { ...options, headers });
  if (r.status === 401) { $("#token-box").hidden = false; throw new Error("a token is needed"); }
  const type = r.headers.get("content-type") || "";
  const body = type.includes("json") ? await r.json() : await r.text();
  if (!r.ok) {
    const d = body && body.detail;
    const text = Array.isArray(d) ? d.map((e) => `${e.field}: ${e.message}`).join("; ") : (d || "");
    throw new Error(`${body.error || r.status}${text ? ": " + text : ""}`);
  }
  return body;
}

// ------------------------------------------------------------------ formatting
function fmt(v, exponent) {  // 5 significant digits; exponent form for large or small magnitudes
  if (v === null || v === undefined || v === "") return "";
  if (typeof v !== "number") return String(v);
  if (v === 0) return "0";
  const a = Math.abs(v);
  if (exponent === undefined) exponent = a >= 1e5 || a < 1e-3;
  return exponent ? v.toExponential(4) : v.toPrecision(5);
}
function columnFormat(values) {  // one form for a whole table column
  const big = values.some((v) => typeof v === "number" && v !== 0 && (Math.abs(v) >= 1e5 || Math.abs(v) < 1e-3));
  return (v) => fmt(v, big);
}
function short(v) {  // a bound or a limit: 4 significant digits, no trailing zeros
  const a = Math.abs(v), n = Number(v.toPrecision(4));
  return a >= 1e5 || (a > 0 && a < 1e-3) ? n.toExponential() : String(n);
}
const unitText = (u) => (u && u !== "-" ? ` [${u}]` : "");
function el(tag, attrs = {}, ...kids) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") e.className = v; else if (k.startsWith("on")) e.addEventListener(k.slice(2), v);
    else e.setAttribute(k, v);
  }
  for (const k of kids) e.append(k instanceof Node ? k : document.createTextNode(String(k)));
  return e;
}
function bar(fraction) {
  return el("span", { class: "bar" }, el("span", { style: `width:${(100 * (fraction || 0)).toFixed(1)}%` }));
}
async function download(path, filename, open) {
  // fetch (with the token, if any) and hand the result to the browser
  const headers = token ? { Authorization: `Bearer ${token}` } : {};
  const r = await fetch(path, { headers });
  if (!r.ok) { alert(`${path}: ${(await r.json()).detail}`); return; }
  const url = URL.createObjectURL(await r.blob());
  if (open) window.open(url, "_blank");
  else { const a = el("a", { href: url, download: filename }); document.body.append(a); a.click(); a.remove(); }
}

// ------------------------------------------------------------------ runs list and launch form
async function showRuns() {
  if (!problems.length) {
    problems = (await api("/api/problems")).filter((p) => !p.error);
    const sel = $("#problem");
    sel.replaceChildren(...problems.map((p) => el("option", { value: p.file }, `${p.name} (${p.file})`)));
    const preferred = problems.findIndex((p) => p.file === "younesian2009.toml");
    if (preferred >= 0) sel.selectedIndex = preferred;
    sel.onchange = fillDefaults;
    fillDefaults();
  }
  $("#launch").dataset.key = crypto.randomUUID();  // one launch per form: a double click is one run
  await refreshRuns();
  const timer = setInterval(() => refreshRuns().catch(() => {}), 1000);
  return () => clearInterval(timer);
}

function fillDefaults() {
  const p = problems.find((q) => q.file === $("#problem").value);
  if (!p) return;
  $("#algorithm").value = p.algorithm.name;
  $("#pop").value = p.algorithm.pop; $("#gen").value = p.algorithm.gen; $("#seed").value = p.algorithm.seed;
  const vars = p.variables.map((v) => `${v.name} ∈ [${short(v.lower)}, ${short(v.upper)}] ${v.unit}`).join(", ");
  const cons = p.constraints.map((c) => [c.min != null ? `${c.metric} ≥ ${short(c.min)} ${c.unit}` : "",
    c.max != null ? `${c.metric} ≤ ${short(c.max)} ${c.unit}` : ""].filter(Boolean).join(", ")).join(", ");
  const goal = ["minimize", "maximize"].map((sense) => [sense, p.objectives.filter((o) => o.sense === sense)])
    .filter(([, os]) => os.length).map(([sense, os]) => `${sense} ${os.map((o) => o.metric).join(", ")}`).join("; ");
  $("#problem-info").textContent = `${p.description} — ${goal}` +
    ` over ${vars}${cons ? "; subject to " + cons : ""}.`;
}

async function refreshRuns() {
  // Rows are kept while their run is unchanged, and a row's checkbox always: a click
  // never lands on an element being replaced.
  const runs = await api("/api/runs");
  const body = $("#runs tbody");
  const old = new Map([...body.children].map((tr) => [tr.dataset.id, tr]));
  body.replaceChildren(...runs.map((r) => {
    const sig = JSON.stringify([r.status, r.progress, r.error]);
    const kept = old.get(r.id);
    if (kept && kept.dataset.sig === sig) return kept;
    const box = kept ? kept.querySelector("input") : el("input", { type: "checkbox", value: r.id, onchange: updateCompare });
    if (r.kind !== "run") box.disabled = true;
    return runRow(r, box, sig);
  }));
  updateCompare();
}

function runRow(r, box, sig) {
  const p = r.progress || {};
  const action = ["queued", "running"].includes(r.status)
    ? el("button", { onclick: () => control(r.id, "cancel") }, "Cancel")
    : ["cancelled", "interrupted", "failed"].includes(r.status)
      ? el("button", { onclick: () => control(r.id, "resume") }, "Resume") : "";
  const progressText = r.kind === "sweep" ? ` ${p.conditions_done || 0}/${p.conditions} conditions`
    : ` ${p.generation || 0}/${r.algorithm.gen || "?"}`;
  return el("tr", { "data-id": r.id, "data-status": r.status, "data-sig": sig },
    el("td", {}, box),
    el("td", { class: "text" }, r.kind === "run" ? el("a", { href: `#/run/${r.id}` }, r.id)
      : el("a", { href: "#/", title: "its report", onclick: (e) => {  // a sweep: its report
        e.preventDefault(); download(`/api/runs/${r.id}/report`, `${r.id}.html`, true); } }, r.id)),
    el("td", { class: "text" }, r.problem || ""), el("td", { class: "text" }, `${r.algorithm.name || r.kind}`),
    el("td", { class: `text status ${r.status}`, title: r.error || "" }, r.status + (r.error ? " ⚠" : "")),
    el("td", { class: "text" }, bar(p.fraction), progressText),
    el("td", {}, p.evaluations || 0), el("td", {}, p.feasible || 0),
    el("td", { class: "text" }, (r.created || "").replace("T", " ").replace("+00:00", "")),
    el("td", { class: "text" }, action));
}

function updateCompare() {
  const ids = [...document.querySelectorAll("#runs tbody input:checked")].map((c) => c.value);
  $("#compare-button").disabled = ids.length < 2;
  $("#compare-button").onclick = () => { location.hash = `#/compare/${ids.join(",")}`; };
}

async function control(id, what) {
  try { await api(`/api/runs/${id}/${what}`, { method: "POST" }); } catch (e) { alert(e.message); }
  refreshRuns().catch(() => {});
}

$("#launch").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = ev.target;
  const v = (k) => f.elements[k].value;
  const req = { problem: v("problem"), algorithm: v("algorithm"), pop: +v("pop"), gen: +v("gen"),
                seed: +v("seed"), idempotency_key: f.dataset.key };
  if (f.elements.run_name.value) req.name = f.elements.run_name.value;
  $("#launch-msg").textContent = "";
  try {
    const r = await api("/api/runs", { json: req });
    f.dataset.key = crypto.randomUUID();
    location.hash = `#/run/${r.id}`;
  } catch (e) { $("#launch-msg").textContent = e.message; }
});

// ------------------------------------------------------------------ one run, live
async function showRun(id) {
  let front = null, busy = false, again = false, sort = null;
  const run = await api(`/api/runs/${id}`);
  $("#run-title").textContent = `Run ${id}`;
  $("#report-link").onclick = (e) => { e.preventDefault(); download(`/api/runs/${id}/report`, `${id}.html`, true); };
  $("#csv-link").onclick = (e) => { e.preventDefault(); download(`/api/runs/${id}/front?format=csv`, `${id}-front.csv`); };
  $("#cancel-button").onclick = () => control(id, "cancel").then(() => status(id));
  $("#resume-button").onclick = () => control(id, "resume").then(route);  // live again
  showStatus(run);

  async function refresh() {  // at most one front request in flight; the newest generation wins
    if (busy) { again = true; return; }
    busy = true;
    try {
      front = withRows(await api(`/api/runs/${id}/front`));
      drawFront(front); drawTable(front, sort); drawChosen(front);
    }
    finally { busy = false; if (again) { again = false; refresh(); } }
  }
  $("#front-table thead").onclick = (ev) => {
    const col = ev.target.dataset.col;
    if (!col || !front) return;
    sort = sort && sort.col === col ? { col, dir: -sort.dir } : { col, dir: 1 };
    drawTable(front, sort);
  };
  await refresh();
  return liveEvents(id, (event, data) => {
    if (event === "generation") { showProgress(data, run); refresh(); }
    if (event === "status") { showStatus({ ...run, ...data }); refresh(); }
  });
}

async function status(id) { showStatus(await api(`/api/runs/${id}`)); }

function showStatus(m) {
  const s = $("#run-status");
  s.textContent = m.status; s.className = `status ${m.status}`;
  $("#run-error").textContent = m.error || "";
  $("#cancel-button").hidden = !["queued", "running"].includes(m.status);
  $("#resume-button").hidden = !["cancelled", "interrupted", "failed"].includes(m.status);
  showProgress(m.progress || {}, m);
}

function showProgress(p, m) {
  const gen = (m.algorithm || {}).gen;
  const fraction = p.fraction !== undefined ? p.fraction : (gen ? p.generation / gen : 0);
  $("#run-bar").style.width = `${(100 * Math.min(fraction, 1)).toFixed(1)}%`;
  $("#run-progress").textContent = `generation ${p.generation || 0}${gen ? "/" + gen : ""}, ` +
    `${p.evaluations || 0} evaluations, ${p.feasible || 0} feasible, ${(p.elapsed || 0).toFixed(1)} s`;
}

function liveEvents(id, onEvent) {
  // Server-Sent Events read with fetch, so that a token can go in the header. A stream
  // that ends before the run does (a server restart, a resumed run) is opened again,
  // from the last generation seen (Last-Event-ID).
  const ctrl = new AbortController();
  let lastId = null, ended = false;
  const ENDED = ["completed", "failed", "cancelled"];
  (async () => {
    while (!ctrl.signal.aborted) {
      try {
        const headers = token ? { Authorization: `Bearer ${token}` } : {};
        if (lastId) headers["Last-Event-ID"] = lastId;
        const r = await fetch(`/api/runs/${id}/events`, { headers, signal: ctrl.signal });
        const reader = r.body.pipeThrough(new TextDecoderStream()).getReader();
        let buf = "";
        for (;;) {
          const { value, done } = await reader.read();
          if (done) break;
          buf += value;
          let cut;
          while ((cut = buf.indexOf("\n\n")) >= 0) {
            const block = buf.slice(0, cut); buf = buf.slice(cut + 2);
            let event = "message", data = "";
            for (const line of block.split("\n")) {
              if (line.startsWith("event: ")) event = line.slice(7);
              else if (line.startsWith("data: ")) data += line.slice(6);
              else if (line.startsWith("id: ")) lastId = line.slice(4);
            }
            if (!data) continue;
            const payload = JSON.parse(data);
            if (event === "status") ended = ENDED.includes(payload.status);
            onEvent(event, payload);
          }
        }
      } catch (e) { if (ctrl.signal.aborted) return; }
      if (ended) return;
      await new Promise((ok) => setTimeout(ok, 1000));
    }
  })();
  return () => ctrl.abort();
}

function withRows(front) {  // the API sends columns; the table wants one object per design
  front.rows = Array.from({ length: front.size }, (_, i) =>
    Object.fromEntries(front.columns.map((c) => [c, front.data[c][i]])));
  return front;
}

function axisTitle(front, name) { return name + unitText(front.units[name]); }

function drawFront(front) {
  const [fx, fy] = front.objectives;
  const div = $("#front-plot");
  const traces = [{ x: front.rows.map((r) => r[fx]), y: front.rows.map((r) => r[fy] ?? 0), mode: "markers",
                    type: "scatter", name: "front", marker: { size: 7, color: "#1f6fb2" },
                    text: front.rows.map((r) => front.variables.map((v) => `${v} = ${fmt(r[v])}`).join("<br>")) }];
  if (front.chosen) {
    traces.push({ x: [front.chosen.objectives[fx]], y: [front.chosen.objectives[fy] ?? 0], mode: "markers",
                  type: "scatter", name: "chosen (knee)", marker: { size: 14, color: "#e0a100", symbol: "star" } });
  }
  Plotly.react(div, traces, {
    margin: { t: 30, r: 10 }, title: { text: `Pareto front — generation ${front.generation}`, font: { size: 14 } },
    xaxis: { title: { text: axisTitle(front, fx) } }, yaxis: { title: { text: fy ? axisTitle(front, fy) : "" } },
    legend: { orientation: "h", y: -0.2 },
  }, { responsive: true, displaylogo: false });
}

function frontColumns(front) {
  const cons = front.constraints.map((c) => c.metric).filter((c) => !front.objectives.includes(c));
  return [...front.variables, ...front.objectives, ...cons];
}

function drawTable(front, sort) {
  const cols = frontColumns(front);
  const head = el("tr", {}, ...cols.map((c) => el("th", {
    "data-col": c, class: sort && sort.col === c ? (sort.dir > 0 ? "sorted-asc" : "sorted-desc") : "" },
    c + unitText(front.units[c]))));
  $("#front-table thead").replaceChildren(head);
  const rows = front.rows.map((r, i) => ({ r, i }));
  if (sort) rows.sort((a, b) => sort.dir * (a.r[sort.col] - b.r[sort.col]));
  const chosen = front.chosen ? front.chosen.index : -1;
  const format = Object.fromEntries(cols.map((c) => [c, columnFormat(front.data[c])]));
  $("#front-table tbody").replaceChildren(...rows.map(({ r, i }) =>
    el("tr", { class: i === chosen ? "chosen" : "" }, ...cols.map((c) => el("td", {}, format[c](r[c]))))));
  $("#front-count").textContent = `(${front.rows.length} designs)`;
}

function drawChosen(front) {
  const c = front.chosen, box = $("#chosen");
  if (!c) { box.replaceChildren(el("p", {}, "No feasible design yet.")); return; }
  const line = (k, v) => el("tr", {}, el("td", {}, k + unitText(front.units[k])), el("td", {}, fmt(v)));
  box.replaceChildren(el("h3", {}, "Chosen design"),
    el("table", {}, ...Object.entries(c.design).map(([k, v]) => line(k, v)),
      ...Object.entries(c.objectives).map(([k, v]) => line(k, v)),
      ...Object.entries(c.constraints).map(([k, v]) => line(k, v))),
    el("p", {}, el("b", {}, "Why: "), c.why + "."), c.comfort ? el("p", {}, c.comfort) : "");
}

// ------------------------------------------------------------------ compare
async function showCompare(ids) {
  const fronts = (await Promise.all(ids.map((id) => api(`/api/runs/${id}/front`)))).map(withRows);
  const [fx, fy] = fronts[0].objectives;
  const same = fronts.every((f) => f.objectives.join() === fronts[0].objectives.join());
  $("#compare-info").textContent = same ? `${ids.length} runs; objectives ${fronts[0].objectives.join(" and ")}.`
    : "These runs have different objectives; only the first two of the first run are plotted.";
  Plotly.react($("#compare-plot"), fronts.map((f) => ({
    x: f.rows.map((r) => r[fx]), y: f.rows.map((r) => r[fy] ?? 0), mode: "markers", type: "scatter",
    name: `${f.id} (${f.rows.length})` })), {
    margin: { t: 20 }, xaxis: { title: { text: axisTitle(fronts[0], fx) } },
    yaxis: { title: { text: fy ? axisTitle(fronts[0], fy) : "" } }, legend: { orientation: "h", y: -0.2 },
  }, { responsive: true, displaylogo: false });
  return () => {};
}

// ------------------------------------------------------------------ routing
let navigation = 0;

async function route() {
  stopLive();
  stopLive = () => {};
  const mine = ++navigation;  // a view that finishes loading after a newer one is stopped
  const parts = location.hash.replace(/^#\/?/, "").split("/");
  for (const v of ["runs", "run", "compare"]) $(`#view-${v}`).hidden = true;
  try {
    let stop;
    if (parts[0] === "run" && parts[1]) { $("#view-run").hidden = false; stop = await showRun(parts[1]); }
    else if (parts[0] === "compare" && parts[1]) {
      $("#view-compare").hidden = false; stop = await showCompare(parts[1].split(","));
    } else { $("#view-runs").hidden = false; stop = await showRuns(); }
    if (mine === navigation) stopLive = stop; else stop();
  } catch (e) { $("#launch-msg").textContent = e.message; }
}

$("#token-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  token = $("#token").value || null;
  sessionStorage.setItem("moo-token", token || "");
  $("#token-box").hidden = true;
  route();
});
window.addEventListener("hashchange", route);
route();
