// The frame viewer: one recorded frame (with or without its detections drawn), the slider and ◀ ▶ buttons, the
// timeline of detections per frame, and a chip per finding seen in the frame. ← → move one frame; while the
// slider has focus its own arrow keys do (keyboard.js leaves them to it), so a key never moves two frames.
//
// Emits (on document):
//   frame-shown      {flightId, index, position}   a frame is now in the viewer: `index` is its index in the
//                    recording, `position` its place among the flight's stored frames (0-based).
//   finding-selected {findingId, jump: false}   a finding's chip was clicked (documented in queue.js).
// Listens: frame-requested {index} (show that recorded frame, if the flight has it), finding-shown.

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { onKey } from "./keyboard.js";

export async function showFrames(flight) {
  const view = { flight, frames: [], position: 0, overlay: true, seen: new Set() };
  const slider = byId("frame-slider");
  slider.addEventListener("input", () => showFrame(view, Number(slider.value)));
  byId("frame-prev").addEventListener("click", () => showFrame(view, view.position - 1));
  byId("frame-next").addEventListener("click", () => showFrame(view, view.position + 1));
  byId("overlay-toggle").addEventListener("change", (event) => {
    view.overlay = event.target.checked;
    showFrame(view, view.position);
  });
  onKey(["ArrowLeft"], () => showFrame(view, view.position - 1));
  onKey(["ArrowRight"], () => showFrame(view, view.position + 1));
  on("frame-requested", ({ index }) => {
    const position = view.frames.findIndex((f) => f.index === index);
    if (position >= 0) showFrame(view, position);
  });
  on("finding-shown", ({ finding, jump }) => {
    view.seen = new Set(finding.frame_indices);
    renderTimeline(view);
    if (jump && finding.best_frame_index !== null) emit("frame-requested", { index: finding.best_frame_index });
  });

  view.frames = await api(`/api/flights/${flight.id}/frames`);
  slider.max = String(Math.max(0, view.frames.length - 1));
  renderTimeline(view);
  if (view.frames.length) showFrame(view, 0);
}

// One tick per frame, as tall as its detections are many; the frames that saw the selected finding are marked.
function renderTimeline(view) {
  const most = Math.max(1, ...view.frames.map((f) => f.detection_count));
  const ticks = view.frames.map((f, position) => {
    const tick = el("button", {
      type: "button",
      class: `tick${view.seen.has(f.index) ? " seen" : ""}${position === view.position ? " current" : ""}`,
      dataset: { frame: f.index },
      title: `frame ${f.index + 1}: ${f.detection_count} detections`,
      style: { "--height": `${Math.round(15 + (85 * f.detection_count) / most)}%` },
    });
    tick.addEventListener("click", () => showFrame(view, position));
    return tick;
  });
  byId("timeline").replaceChildren(...ticks);
}

async function showFrame(view, position) {
  if (!view.frames.length) return;
  const clamped = Math.min(Math.max(position, 0), view.frames.length - 1);
  const frame = view.frames[clamped];
  view.position = clamped;
  byId("frame-slider").value = String(clamped);
  // Seconds since the flight's first frame: a recording's own clock may be a Unix time or a device's uptime.
  const seconds = frame.timestamp - view.frames[0].timestamp;
  byId("frame-label").textContent = `${frame.index + 1} / ${view.frames.length} · t = ${seconds.toFixed(2)} s`;
  byId("frame").src = `/api/flights/${view.flight.id}/frames/${frame.index}/${view.overlay ? "overlay" : "image"}`;
  for (const tick of document.querySelectorAll("#timeline .tick")) {
    tick.classList.toggle("current", Number(tick.dataset.frame) === frame.index);
  }
  emit("frame-shown", { flightId: view.flight.id, index: frame.index, position: clamped });
  const detections = await api(`/api/flights/${view.flight.id}/frames/${frame.index}/detections`);
  if (view.position === clamped) renderFrameFindings(detections);
}

// One chip per finding seen in the frame (its best confidence here); unfused detections are only counted.
function renderFrameFindings(detections) {
  const best = new Map();
  for (const d of detections) {
    if (d.finding_id && !(best.get(d.finding_id) >= d.confidence)) best.set(d.finding_id, d.confidence);
  }
  const unfused = detections.filter((d) => !d.finding_id).length;
  const chips = [...best.entries()]
    .sort((a, b) => b[1] - a[1])
    .map(([id, confidence]) => {
      const label = `F${id} ${fmt.percent(confidence)}`;
      const button = el("button", { type: "button", class: "tag", dataset: { findingId: id } }, label);
      button.addEventListener("click", () => emit("finding-selected", { findingId: id, jump: false }));
      return button;
    });
  const summary = detections.length
    ? `${detections.length} detections, ${best.size} findings in view${unfused ? `, ${unfused} unfused` : ""}:`
    : "No detections in this frame.";
  byId("frame-detections").replaceChildren(el("span", { class: "muted" }, summary), ...chips);
}
