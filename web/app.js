// The IIW console's pages: sign-in, the flight list and one flight (triage queue, frames, 3D scene). No build step.
"use strict";

const cookie = (name) => {
  const found = document.cookie.split("; ").find((c) => c.startsWith(`${name}=`));
  return found ? decodeURIComponent(found.slice(name.length + 1)) : "";
};

class ApiError extends Error {
  constructor(message, status) { super(message); this.status = status; }
}

// Every call carries the session cookie; unsafe ones echo the CSRF cookie in a header. 401 goes to the sign-in page.
const api = async (path, { method = "GET", body } = {}) => {
  const headers = { Accept: "application/json" };
  if (method !== "GET") headers["X-CSRF-Token"] = cookie("iiw_csrf");
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const response = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  if (response.status === 401 && document.body.dataset.page !== "login") {
    window.location.href = `/login?next=${encodeURIComponent(window.location.pathname)}`;
    throw new ApiError("not signed in", 401);
  }
  if (response.status === 204) return null;
  const data = await response.json().catch(() => ({}));
  if (!response.ok) {
    const detail = Array.isArray(data.detail) ? data.detail.map((d) => d.msg).join("; ") : data.detail;
    throw new ApiError(detail || `${response.status} ${response.statusText}`, response.status);
  }
  return data;
};

const el = (tag, attrs = {}, ...children) => {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(attrs)) {
    if (key === "class") node.className = value;
    else if (key === "dataset") Object.assign(node.dataset, value);
    else node.setAttribute(key, value);
  }
  node.append(...children.filter((c) => c !== null && c !== undefined));
  return node;
};

const fmt = {
  percent: (v) => `${Math.round(v * 100)}%`,
  mm: (v) => (v === null || v === undefined ? "–" : v.toFixed(1)),
  metres: (v) => v.toFixed(3),
  date: (iso) => new Date(iso.endsWith("Z") || iso.includes("+") ? iso : `${iso}Z`)
    .toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" }),
};

const chip = (status) => el("span", { class: `chip status-${status.replace(/[^a-z-]/gi, "")}` }, status);

const facts = (dl, entries) => {
  dl.replaceChildren(...entries.flatMap(([term, value]) => [el("dt", {}, term), el("dd", {}, value)]));
};

const ROLES = ["viewer", "inspector", "lead", "admin"];
const atLeast = (role) => state.me && ROLES.indexOf(state.me.role) >= ROLES.indexOf(role);

async function showUser() {
  state.me = await api("/api/auth/me");
  const out = el("button", { type: "button", class: "link", id: "sign-out" }, "Sign out");
  out.addEventListener("click", async () => {
    await api("/api/auth/logout", { method: "POST" });
    window.location.href = "/login";
  });
  document.getElementById("user-box").replaceChildren(
    el("span", { class: "user", id: "user-name" }, `${state.me.name} · ${state.me.role}`), out);
}

// ---- Sign in -----------------------------------------------------------------------------------

function loginPage() {
  const form = document.getElementById("login-form");
  form.addEventListener("submit", async (event) => {
    event.preventDefault();
    const error = document.getElementById("login-error");
    error.hidden = true;
    try {
      await api("/api/auth/login", { method: "POST", body: {
        name: document.getElementById("login-name").value, password: document.getElementById("login-password").value,
      } });
      const next = new URLSearchParams(window.location.search).get("next");
      window.location.href = next && next.startsWith("/") && !next.startsWith("//") ? next : "/";
    } catch (failure) {
      error.textContent = failure.message;
      error.hidden = false;
    }
  });
}

// ---- Flight list -------------------------------------------------------------------------------

async function flightListPage() {
  await showUser();
  const flights = await api("/api/flights");
  const body = document.querySelector("#flights tbody");
  body.replaceChildren(...flights.map((f) => {
    const row = el("tr", { dataset: { flightId: f.id } },
      el("td", {}, el("a", { href: `/flights/${f.id}` }, f.name)),
      el("td", {}, `${f.structure.kind} · ${f.structure.identifier}`),
      el("td", {}, chip(f.status)),
      el("td", { class: "num" }, String(f.frame_count)),
      el("td", { class: "num" }, String(f.finding_count)),
      el("td", {}, fmt.date(f.created_at)));
    row.addEventListener("click", (event) => {
      if (event.target.tagName !== "A") window.location.href = `/flights/${f.id}`;
    });
    return row;
  }));
  document.getElementById("flights-empty").hidden = flights.length > 0;
  document.getElementById("flights-summary").textContent =
    `${flights.length} flight${flights.length === 1 ? "" : "s"}`;
}

// ---- One flight --------------------------------------------------------------------------------

const state = {
  me: null, flight: null, frames: [], frameIndex: 0, overlay: true, selected: null, detail: null, findings: [],
  sort: "confidence", sceneReady: false, vocabulary: null, picked: 0, kinds: new Set(),
};

async function flightPage() {
  await showUser();
  const ref = decodeURIComponent(window.location.pathname.split("/").filter(Boolean)[1]);
  let flight;
  try {
    flight = await api(`/api/flights/${encodeURIComponent(ref)}`);
  } catch (error) {
    document.getElementById("flight-name").textContent = "Flight not found";
    showNotice(error.message);
    return;
  }
  state.flight = flight;
  renderFlightHead(flight);
  if (!flight.ready) {
    showNotice(`This flight is ${flight.status}; it is not ready for inspection yet.`);
    return;
  }
  document.getElementById("inspection").hidden = false;
  state.vocabulary = await api("/api/review-vocabulary");
  setupFrameViewer();
  setupFindings();
  setupReview();
  setupKeyboard();
  await Promise.all([loadFrames(), loadFindings(), startScene(), loadSignoff(), loadComparison()]);
}

function showNotice(message) {
  const notice = document.getElementById("not-ready");
  notice.textContent = message;
  notice.hidden = false;
}

function renderFlightHead(f) {
  document.title = `${f.name} · IIW inspection console`;
  document.getElementById("flight-name").textContent = f.name;
  document.getElementById("flight-status").replaceWith(
    Object.assign(chip(f.status), { id: "flight-status" }));
  const camera = f.camera ? `${f.camera.width}×${f.camera.height} px, f ${f.camera.fy.toFixed(0)} px` : "–";
  const detector = f.pipeline && f.pipeline.detector ? f.pipeline.detector.name : "–";
  facts(document.getElementById("flight-facts"), [
    ["Structure", `${f.structure.kind} · ${f.structure.identifier}`],
    ["Recorded", fmt.date(f.created_at)],
    ["Frames", String(f.counts.frames)],
    ["Detections", String(f.counts.detections)],
    ["Findings", String(f.counts.findings)],
    ["Camera", camera],
    ["Detector", detector],
    ["Fusion gate", `${(f.fusion_gate_m * 1000).toFixed(0)} mm`],
  ]);
  for (const format of ["pdf", "csv", "json"]) {
    document.getElementById(`report-${format}`).href = `/api/flights/${f.id}/report.${format}`;
  }
}

async function loadSignoff() {
  const signoffs = await api(`/api/flights/${state.flight.id}/signoffs`);
  const last = signoffs[signoffs.length - 1];
  document.getElementById("signoff-state").textContent =
    last ? `signed off by ${last.signed_by}, ${fmt.date(last.at)}` : "not signed off";
  const button = document.getElementById("signoff");
  button.hidden = !atLeast("lead");
  button.onclick = async () => {
    await api(`/api/flights/${state.flight.id}/signoffs`, { method: "POST",
      body: { statement: "Inspection reviewed and the findings' dispositions accepted." } });
    loadSignoff();
  };
}

// Frames and timeline

function setupFrameViewer() {
  const slider = document.getElementById("frame-slider");
  slider.addEventListener("input", () => showFrame(Number(slider.value)));
  document.getElementById("frame-prev").addEventListener("click", () => showFrame(state.frameIndex - 1));
  document.getElementById("frame-next").addEventListener("click", () => showFrame(state.frameIndex + 1));
  document.getElementById("frame-view-3d").addEventListener("click", viewFrameIn3d);
  document.getElementById("overlay-toggle").addEventListener("change", (event) => {
    state.overlay = event.target.checked;
    showFrame(state.frameIndex);
  });
}

async function loadFrames() {
  state.frames = await api(`/api/flights/${state.flight.id}/frames`);
  const slider = document.getElementById("frame-slider");
  slider.max = String(Math.max(0, state.frames.length - 1));
  renderTimeline();
  if (state.frames.length) showFrame(0);
}

// One tick per frame, as tall as its detections are many; the frames that saw the selected finding are marked.
function renderTimeline() {
  const most = Math.max(1, ...state.frames.map((f) => f.detection_count));
  const seen = new Set(state.detail ? state.detail.frame_indices : []);
  document.getElementById("timeline").replaceChildren(...state.frames.map((f, position) => {
    const tick = el("button", {
      type: "button", class: `tick${seen.has(f.index) ? " seen" : ""}${position === state.frameIndex ? " current" : ""}`,
      dataset: { frame: f.index }, title: `frame ${f.index + 1}: ${f.detection_count} detections`,
      style: `--height: ${Math.round(15 + 85 * f.detection_count / most)}%`,
    });
    tick.addEventListener("click", () => showFrame(position));
    return tick;
  }));
}

async function showFrame(position) {
  if (!state.frames.length) return;
  const clamped = Math.min(Math.max(position, 0), state.frames.length - 1);
  const frame = state.frames[clamped];
  state.frameIndex = clamped;
  document.getElementById("frame-slider").value = String(clamped);
  document.getElementById("frame-label").textContent =
    `${frame.index + 1} / ${state.frames.length} · t = ${frame.timestamp.toFixed(2)} s`;
  const kind = state.overlay ? "overlay" : "image";
  document.getElementById("frame").src = `/api/flights/${state.flight.id}/frames/${frame.index}/${kind}`;
  for (const tick of document.querySelectorAll("#timeline .tick")) {
    tick.classList.toggle("current", Number(tick.dataset.frame) === frame.index);
  }
  const detections = await api(`/api/flights/${state.flight.id}/frames/${frame.index}/detections`);
  if (state.frameIndex !== clamped) return;
  renderFrameFindings(detections);
}

function viewFrameIn3d() {
  if (state.sceneReady) api(`/api/flights/${state.flight.id}/scene/view-frame/${state.frameIndex}`, { method: "POST" });
}

// One chip per finding seen in the frame (its best confidence here); unfused detections are only counted.
function renderFrameFindings(detections) {
  const best = new Map();
  for (const d of detections) {
    if (d.finding_id && !(best.get(d.finding_id) >= d.confidence)) best.set(d.finding_id, d.confidence);
  }
  const unfused = detections.filter((d) => !d.finding_id).length;
  const chips = [...best.entries()].sort((a, b) => b[1] - a[1]).map(([id, confidence]) => {
    const button = el("button", { type: "button", class: "tag", dataset: { findingId: id } },
      `F${id} ${fmt.percent(confidence)}`);
    button.addEventListener("click", () => selectFinding(id, { jump: false }));
    return button;
  });
  const summary = detections.length
    ? `${detections.length} detections, ${best.size} findings in view${unfused ? `, ${unfused} unfused` : ""}:`
    : "No detections in this frame.";
  document.getElementById("frame-detections").replaceChildren(el("span", { class: "muted" }, summary), ...chips);
}

// Findings queue

function setupFindings() {
  document.getElementById("findings-sort").addEventListener("change", (event) => {
    state.sort = event.target.value;
    loadFindings();
  });
  const status = document.getElementById("queue-status");
  status.append(...state.vocabulary.statuses.map((s) => el("option", { value: s }, s)));
  const confidence = document.getElementById("queue-confidence");
  confidence.addEventListener("input", () => {
    document.getElementById("queue-confidence-value").textContent = fmt.percent(Number(confidence.value));
  });
  for (const id of ["queue-confidence", "queue-kind", "queue-status", "queue-min-length", "queue-max-length"]) {
    document.getElementById(id).addEventListener("change", loadFindings);
  }
}

function queueQuery() {
  const query = new URLSearchParams({ sort: state.sort });
  const value = (id) => document.getElementById(id).value;
  if (Number(value("queue-confidence")) > 0) query.set("min_confidence", value("queue-confidence"));
  if (value("queue-kind")) query.append("kind", value("queue-kind"));
  if (value("queue-status")) query.append("status", value("queue-status"));
  if (value("queue-min-length") !== "") query.set("min_length_mm", value("queue-min-length"));
  if (value("queue-max-length") !== "") query.set("max_length_mm", value("queue-max-length"));
  return query;
}

async function loadFindings() {
  const findings = await api(`/api/flights/${state.flight.id}/findings?${queueQuery()}`);
  state.findings = findings;
  const kindSelect = document.getElementById("queue-kind");
  for (const f of findings) {
    if (!state.kinds.has(f.kind)) {
      state.kinds.add(f.kind);
      kindSelect.append(el("option", { value: f.kind }, f.kind));
    }
  }
  const body = document.querySelector("#findings tbody");
  body.replaceChildren(...findings.map(findingRow));
  document.getElementById("findings-count").textContent = String(findings.length);
  document.getElementById("findings-empty").hidden = findings.length > 0;
}

const dispositionLabel = (name) => {
  const found = state.vocabulary.dispositions.find((d) => d.name === name);
  return found ? found.label : "–";
};

function findingRow(f) {
  const row = el("tr", { dataset: { findingId: f.id, status: f.status }, tabindex: "0" },
    el("td", {}, `F${f.id}`), el("td", {}, f.kind),
    el("td", { class: "num" }, confidenceBar(f.confidence)),
    el("td", { class: "num" }, String(f.observations)),
    el("td", { class: "num" }, fmt.mm(f.length_mm)),
    el("td", {}, chip(f.status)),
    el("td", { class: "disposition" }, f.disposition ? dispositionLabel(f.disposition) : "–"),
    el("td", { class: "severity" }, f.severity || "–"));
  row.addEventListener("click", () => selectFinding(f.id));
  row.title = "Triage it: its views, crops and review";
  if (f.id === state.selected) row.classList.add("selected");
  return row;
}

function confidenceBar(confidence) {
  return el("span", { class: "confidence" },
    el("span", { class: "bar", style: `--value: ${Math.round(confidence * 100)}%` }),
    fmt.percent(confidence));
}

async function selectFinding(id, { jump = true } = {}) {
  state.selected = id;
  for (const row of document.querySelectorAll("#findings tbody tr")) {
    const chosen = Number(row.dataset.findingId) === id;
    row.classList.toggle("selected", chosen);
    if (chosen) row.scrollIntoView({ block: "nearest" });
  }
  const finding = await api(`/api/findings/${id}`);
  if (state.selected !== id) return;
  state.detail = finding;
  renderDetail(finding);
  renderTimeline();
  if (jump && finding.best_frame_index !== null) showFrameByIndex(finding.best_frame_index);
  if (state.sceneReady) api(`/api/flights/${state.flight.id}/scene/focus/${id}`, { method: "POST" }).catch(() => {});
  loadHistory(id);
  loadSecondOpinions(id);
}

function renderDetail(finding) {
  const [x, y, z] = finding.position;
  const spread = finding.position_spread_mm;
  const detectors = [...new Set(finding.observation_list.map((o) => `${o.detector} ${JSON.stringify(o.params)}`))];
  document.getElementById("finding-hint").hidden = true;
  document.getElementById("finding-body").hidden = false;
  facts(document.getElementById("finding-facts"), [
    ["Finding", `F${finding.id} · ${finding.kind}`],
    ["Status", chip(finding.status)],
    ["Disposition", finding.disposition ? dispositionLabel(finding.disposition) : "not reviewed"],
    ["Severity", finding.severity || "–"],
    ["Confidence", fmt.percent(finding.confidence)],
    ["Length", finding.length_mm === null ? "not measured" : `${finding.length_mm.toFixed(1)} mm`],
    ["Position", `${fmt.metres(x)}, ${fmt.metres(y)}, ${fmt.metres(z)} m`],
    ["Uncertainty (1σ)", finding.position_sigma_mm ? `± ${finding.position_sigma_mm.map((v) => v.toFixed(1)).join(", ")} mm` : "–"],
    ["Spread (1σ)", spread ? `${spread.map((v) => v.toFixed(1)).join(", ")} mm over ${finding.observations} views` : "one view"],
    ["Seen in", `${finding.frame_indices.length} frames: ${finding.frame_indices.map((i) => i + 1).join(", ")}`],
    ["Flagged by", detectors.join("; ")],
    ["Version", String(finding.version)],
  ]);
  const notes = document.getElementById("review-notes");
  if (document.activeElement !== notes) notes.value = finding.notes || "";
  for (const button of document.querySelectorAll("#review-dispositions button")) {
    button.classList.toggle("chosen", button.dataset.disposition === finding.disposition);
  }
  for (const button of document.querySelectorAll("#review-severities button")) {
    button.classList.toggle("chosen", button.dataset.severity === finding.severity);
  }
  document.getElementById("crops").replaceChildren(...finding.observation_list.map((o) => el("figure", {},
    el("img", { src: `/api/detections/${o.detection_id}/crop?view=raw`, alt: `raw crop, frame ${o.frame_index + 1}`, class: "crop-raw" }),
    el("img", { src: `/api/detections/${o.detection_id}/crop?view=enhanced`, alt: `enhanced crop, frame ${o.frame_index + 1}`, class: "crop-enhanced" }),
    el("figcaption", {}, `frame ${o.frame_index + 1} · ${fmt.percent(o.confidence)} · raw | enhanced`))));
  const body = document.querySelector("#observations tbody");
  body.replaceChildren(...finding.observation_list.map((o) => {
    const row = el("tr", { class: o.detection_id === finding.best_detection_id ? "best" : "" },
      el("td", { class: "num" }, String(o.frame_index + 1)),
      el("td", { class: "num" }, fmt.percent(o.confidence)),
      el("td", { class: "num" }, fmt.mm(o.length_mm) + (o.truncated ? " ≥" : "")),
      el("td", {}, o.bbox.join(", ")), el("td", {}, o.detector));
    row.addEventListener("click", () => showFrameByIndex(o.frame_index));
    return row;
  }));
}

function showFrameByIndex(frameIndex) {
  const position = state.frames.findIndex((f) => f.index === frameIndex);
  if (position >= 0) showFrame(position);
}

// Review

const DISPOSITION_KEYS = "1234567";
const SEVERITY_KEYS = { a: "minor", s: "major", d: "critical" };

function setupReview() {
  const canReview = atLeast("inspector");
  document.getElementById("review-dispositions").replaceChildren(...state.vocabulary.dispositions.map((d, i) => {
    const button = el("button", { type: "button", class: "choice", dataset: { disposition: d.name } },
      el("kbd", {}, DISPOSITION_KEYS[i]), ` ${d.label}`);
    button.addEventListener("click", () => review({ disposition: d.name }, { advance: true }));
    return button;
  }));
  document.getElementById("review-severities").replaceChildren(...Object.entries(SEVERITY_KEYS).map(([key, s]) => {
    const button = el("button", { type: "button", class: "choice", dataset: { severity: s } }, el("kbd", {}, key), ` ${s}`);
    button.addEventListener("click", () => review({ severity: s }));
    return button;
  }));
  document.getElementById("review-save-notes").addEventListener("click", saveNotes);
  for (const control of document.querySelectorAll("#review button, #review textarea, #second-opinion-run")) {
    control.disabled = !canReview;
  }
  if (!canReview) reviewMessage(`You are signed in as a ${state.me.role}: you can read but not review.`);
  document.getElementById("second-opinion-run").addEventListener("click", runSecondOpinion);
}

function reviewMessage(text, kind = "") {
  const message = document.getElementById("review-message");
  message.textContent = text;
  message.className = `notice ${kind}`;
  message.hidden = !text;
}

async function review(changes, { advance = false } = {}) {
  if (!state.detail || !atLeast("inspector")) return;
  const id = state.detail.id;
  try {
    const updated = await api(`/api/findings/${id}/review`, { method: "PATCH",
      body: { version: state.detail.version, ...changes } });
    state.detail = updated;
    reviewMessage(`Saved F${id} (version ${updated.version}).`, "ok");
    renderDetail(updated);
    replaceRow(updated);
    loadHistory(id);
    if (advance) moveSelection(1);
  } catch (error) {
    reviewMessage(error.message, "error");
    if (error.status === 409) {
      const fresh = await api(`/api/findings/${id}`);
      state.detail = fresh;
      renderDetail(fresh);
      replaceRow(fresh);
    }
  }
}

function saveNotes() {
  review({ notes: document.getElementById("review-notes").value });
  document.getElementById("review-notes").blur();
}

function replaceRow(finding) {
  const row = document.querySelector(`#findings tbody tr[data-finding-id='${finding.id}']`);
  if (!row) return;
  const index = state.findings.findIndex((f) => f.id === finding.id);
  if (index >= 0) state.findings[index] = finding;
  const fresh = findingRow(finding);
  row.replaceWith(fresh);
}

async function loadHistory(id) {
  const events = await api(`/api/findings/${id}/history`);
  if (state.selected !== id) return;
  document.querySelector("#history tbody").replaceChildren(...events.slice().reverse().map((e) => el("tr", {},
    el("td", {}, fmt.date(e.at)), el("td", {}, e.actor), el("td", {}, e.field),
    el("td", {}, e.before ?? "–"), el("td", {}, e.after ?? "–"))));
}

function moveSelection(step) {
  const rows = [...document.querySelectorAll("#findings tbody tr")];
  if (!rows.length) return;
  const at = rows.findIndex((r) => Number(r.dataset.findingId) === state.selected);
  const next = at < 0 ? 0 : Math.min(Math.max(at + step, 0), rows.length - 1);
  selectFinding(Number(rows[next].dataset.findingId));
}

function setupKeyboard() {
  document.addEventListener("keydown", (event) => {
    const typing = event.target.matches("input[type=text], input[type=number], select, textarea");
    if (event.target.id === "review-notes") {
      if (event.key === "Enter" && (event.ctrlKey || event.metaKey)) { event.preventDefault(); saveNotes(); }
      if (event.key === "Escape") event.target.blur();
      return;
    }
    if (typing || event.ctrlKey || event.metaKey || event.altKey) return;
    const key = event.key;
    if (key === "ArrowLeft") showFrame(state.frameIndex - 1);
    else if (key === "ArrowRight") showFrame(state.frameIndex + 1);
    else if (key === "j" || key === "ArrowDown") { event.preventDefault(); moveSelection(1); }
    else if (key === "k" || key === "ArrowUp") { event.preventDefault(); moveSelection(-1); }
    else if (DISPOSITION_KEYS.includes(key) && state.vocabulary.dispositions[Number(key) - 1]) {
      review({ disposition: state.vocabulary.dispositions[Number(key) - 1].name }, { advance: true });
    } else if (SEVERITY_KEYS[key]) review({ severity: SEVERITY_KEYS[key] });
    else if (key === "n" && state.detail) { event.preventDefault(); document.getElementById("review-notes").focus(); }
    else if (key === "v") viewFrameIn3d();
    else if (key === "o") runSecondOpinion();
  });
}

// Second opinion

async function runSecondOpinion() {
  if (!state.detail || !atLeast("inspector")) return;
  const id = state.detail.id;
  const button = document.getElementById("second-opinion-run");
  button.disabled = true;
  button.textContent = "Running every detector…";
  try {
    await api(`/api/findings/${id}/second-opinions`, { method: "POST" });
    await loadSecondOpinions(id);
  } catch (error) {
    reviewMessage(error.message, "error");
  } finally {
    button.disabled = false;
    button.textContent = "Run every detector (o)";
  }
}

async function loadSecondOpinions(id) {
  const opinions = await api(`/api/findings/${id}/second-opinions`);
  if (state.selected !== id) return;
  const verdictRow = (o, v) => el("tr", { dataset: { detector: v.detector } },
    el("td", {}, v.detector), el("td", { class: "num" }, String(v.frame_index + 1)),
    el("td", { class: v.found ? "found" : "not-found" }, v.found ? "flags it" : "does not flag it"),
    el("td", { class: "num" }, v.confidence === null ? "–" : fmt.percent(v.confidence)),
    el("td", {}, el("img", { src: `/api/second-opinions/${o.id}/verdicts/${v.id}/evidence`, class: "evidence",
      alt: `${v.detector} on frame ${v.frame_index + 1}` })));
  const head = el("thead", {}, el("tr", {}, ...["Detector", "Frame", "Verdict", "Confidence", "Evidence"]
    .map((name) => el("th", {}, name))));
  document.getElementById("second-opinions").replaceChildren(...opinions.slice().reverse().map((o) => el("div",
    { class: "opinion", dataset: { opinionId: o.id } },
    el("p", {}, el("strong", {}, o.summary), ` — ${o.requested_by}, ${fmt.date(o.at)}`),
    el("table", { class: "grid compact" }, head.cloneNode(true), el("tbody", {}, ...o.verdicts.map((v) => verdictRow(o, v)))))));
}

// Across inspections

async function loadComparison() {
  const comparison = await api(`/api/flights/${state.flight.id}/comparison`);
  if (!comparison.earlier_flights.length) return;
  document.getElementById("comparison-panel").hidden = false;
  document.getElementById("comparison-summary").textContent =
    `Compared with ${comparison.earlier_flights.map((f) => f.name).join(", ")}: ${comparison.new_count} new, ` +
    `${comparison.matched_count} seen before.`;
  document.querySelector("#comparison tbody").replaceChildren(...comparison.matches.map((m) => el("tr",
    { dataset: { findingId: m.finding_id }, class: m.new ? "new-finding" : "" },
    el("td", {}, `F${m.finding_id}${m.new ? " (new)" : ""}`),
    el("td", {}, m.earlier_flight || "–"),
    el("td", { class: "num" }, fmt.mm(m.earlier_length_mm)), el("td", { class: "num" }, fmt.mm(m.length_mm)),
    el("td", { class: "num" }, m.growth_mm === null ? "–" : (m.growth_mm >= 0 ? "+" : "") + m.growth_mm.toFixed(1)))));
}

// 3D scene

async function startScene() {
  const status = document.getElementById("scene-status");
  try {
    const scene = await api(`/api/flights/${state.flight.id}/scene`);
    document.getElementById("scene").src = scene.url;
    state.sceneReady = true;
    status.textContent = "drag to orbit · click a marker to select its finding";
    followScenePicks();
  } catch (error) {
    status.textContent = `unavailable: ${error.message}`;
  }
}

// A marker clicked in the 3D view selects its finding here.
function followScenePicks() {
  let first = true;  // clicks made before this page opened are not this inspector's
  const poll = async () => {
    try {
      const picked = await api(`/api/flights/${state.flight.id}/scene/picked`);
      if (!first && picked.count > state.picked && picked.finding_id !== null && picked.finding_id !== state.selected) {
        selectFinding(picked.finding_id);
      }
      state.picked = picked.count;
      first = false;
    } catch (error) {
      if (error.status === 401) return;
    }
    setTimeout(poll, 700);
  };
  poll();
}

// ---- Start -------------------------------------------------------------------------------------

document.addEventListener("DOMContentLoaded", () => {
  const pages = { login: loginPage, flights: flightListPage, flight: flightPage };
  const run = pages[document.body.dataset.page];
  Promise.resolve(run()).catch((error) => { if (error.status !== 401) showError(error); });
});

function showError(error) {
  const banner = el("p", { class: "notice error", role: "alert" }, `Could not load: ${error.message}`);
  document.querySelector("main").prepend(banner);
}
