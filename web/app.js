// The IIW console's two pages: the flight list and one flight (frames, findings, 3D scene). No build step.
"use strict";

const api = async (path) => {
  const response = await fetch(path, { headers: { Accept: "application/json" } });
  const body = await response.json().catch(() => ({}));
  if (!response.ok) throw new Error(body.detail || `${response.status} ${response.statusText}`);
  return body;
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

// ---- Flight list -------------------------------------------------------------------------------

async function flightListPage() {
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
  flight: null, frames: [], frameIndex: 0, overlay: true, selected: null, sort: "confidence", sceneReady: false,
};

async function flightPage() {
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
  setupFrameViewer();
  setupFindings();
  await Promise.all([loadFrames(), loadFindings(), startScene()]);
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
  document.getElementById("export-csv").href = `/api/flights/${f.id}/findings.csv`;
  document.getElementById("export-json").href = `/api/flights/${f.id}/findings.json`;
}

// Frames

function setupFrameViewer() {
  const slider = document.getElementById("frame-slider");
  slider.addEventListener("input", () => showFrame(Number(slider.value)));
  document.getElementById("frame-prev").addEventListener("click", () => showFrame(state.frameIndex - 1));
  document.getElementById("frame-next").addEventListener("click", () => showFrame(state.frameIndex + 1));
  document.getElementById("overlay-toggle").addEventListener("change", (event) => {
    state.overlay = event.target.checked;
    showFrame(state.frameIndex);
  });
  document.addEventListener("keydown", (event) => {
    if (event.target.matches("input[type=text], select, textarea")) return;
    if (event.key === "ArrowLeft") showFrame(state.frameIndex - 1);
    if (event.key === "ArrowRight") showFrame(state.frameIndex + 1);
  });
}

async function loadFrames() {
  state.frames = await api(`/api/flights/${state.flight.id}/frames`);
  const slider = document.getElementById("frame-slider");
  slider.max = String(Math.max(0, state.frames.length - 1));
  if (state.frames.length) showFrame(state.frames[0].index);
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
  const detections = await api(`/api/flights/${state.flight.id}/frames/${frame.index}/detections`);
  if (state.frameIndex !== clamped) return;
  renderFrameFindings(detections);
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

// Findings

function setupFindings() {
  document.getElementById("findings-sort").addEventListener("change", (event) => {
    state.sort = event.target.value;
    loadFindings();
  });
}

async function loadFindings() {
  const findings = await api(`/api/flights/${state.flight.id}/findings?sort=${state.sort}`);
  const body = document.querySelector("#findings tbody");
  body.replaceChildren(...findings.map((f) => {
    const [x, y, z] = f.position;
    const row = el("tr", { dataset: { findingId: f.id }, tabindex: "0" },
      el("td", {}, `F${f.id}`), el("td", {}, f.kind),
      el("td", { class: "num" }, confidenceBar(f.confidence)),
      el("td", { class: "num" }, String(f.observations)),
      el("td", { class: "num" }, fmt.mm(f.length_mm)),
      el("td", { class: "num" }, fmt.metres(x)), el("td", { class: "num" }, fmt.metres(y)),
      el("td", { class: "num" }, fmt.metres(z)),
      el("td", {}, chip(f.status)));
    row.addEventListener("click", () => selectFinding(f.id));
    row.title = "Show its best view and turn the 3D view to it";
    row.addEventListener("keydown", (event) => { if (event.key === "Enter") selectFinding(f.id); });
    if (f.id === state.selected) row.classList.add("selected");
    return row;
  }));
  document.getElementById("findings-count").textContent = String(findings.length);
  document.getElementById("findings-empty").hidden = findings.length > 0;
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
  const [x, y, z] = finding.position;
  document.getElementById("finding-hint").hidden = true;
  document.getElementById("finding-body").hidden = false;
  facts(document.getElementById("finding-facts"), [
    ["Finding", `F${finding.id} · ${finding.kind}`],
    ["Status", chip(finding.status)],
    ["Confidence", fmt.percent(finding.confidence)],
    ["Length", finding.length_mm === null ? "not measured" : `${finding.length_mm.toFixed(1)} mm`],
    ["Position", `${fmt.metres(x)}, ${fmt.metres(y)}, ${fmt.metres(z)} m`],
    ["Best view", finding.best_frame_index === null ? "–" : `frame ${finding.best_frame_index + 1}`],
  ]);
  const body = document.querySelector("#observations tbody");
  body.replaceChildren(...finding.observation_list.map((o) => {
    const row = el("tr", { class: o.detection_id === finding.best_detection_id ? "best" : "" },
      el("td", { class: "num" }, String(o.frame_index + 1)),
      el("td", { class: "num" }, fmt.percent(o.confidence)),
      el("td", { class: "num" }, fmt.mm(o.length_mm) + (o.truncated ? " ≥" : "")),
      el("td", {}, o.bbox.join(", ")));
    row.addEventListener("click", () => showFrameByIndex(o.frame_index));
    return row;
  }));
  if (jump && finding.best_frame_index !== null) showFrameByIndex(finding.best_frame_index);
  if (state.sceneReady) {
    fetch(`/api/flights/${state.flight.id}/scene/focus/${id}`, { method: "POST" });
  }
}

function showFrameByIndex(frameIndex) {
  const position = state.frames.findIndex((f) => f.index === frameIndex);
  if (position >= 0) showFrame(position);
}

// 3D scene

async function startScene() {
  const status = document.getElementById("scene-status");
  try {
    const scene = await api(`/api/flights/${state.flight.id}/scene`);
    document.getElementById("scene").src = scene.url;
    state.sceneReady = true;
    status.textContent = "drag to orbit · click a marker for its facts";
  } catch (error) {
    status.textContent = `unavailable: ${error.message}`;
  }
}

// ---- Start -------------------------------------------------------------------------------------

document.addEventListener("DOMContentLoaded", () => {
  const page = document.body.dataset.page;
  const run = page === "flights" ? flightListPage : flightPage;
  run().catch((error) => showError(error));
});

function showError(error) {
  const banner = el("p", { class: "notice error", role: "alert" }, `Could not load: ${error.message}`);
  document.querySelector("main").prepend(banner);
}
