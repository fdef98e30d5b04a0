// The frame viewer: one recorded frame (its detections drawn over it by frame-boxes.js, zoomed and panned by
// frame-zoom.js; the overlay toggle hides the boxes), the slider and ◀ ▶ buttons, the
// timeline of detections per frame, and a chip per finding seen in the frame. ← → move one frame; while the
// slider has focus its own arrow keys do (keyboard.js leaves them to it), so a key never moves two frames. The
// frames come through frame-list.js: a long flight's timeline has one tick per stretch of frames.
//
// Emits (on document):
//   frame-shown      {flightId, index, position}   a frame is now in the viewer: `index` is its index in the
//                    recording, `position` its place among the flight's stored frames (0-based).
//   finding-selected {findingId, jump: false}   a finding's chip was clicked (documented in queue.js).
// Listens: frame-requested {index} (show that recorded frame, if the flight has it), finding-shown.

import { api } from "./api.js";
import { byId, el, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { drawBoxes, setupFrameBoxes, showBoxes } from "./frame-boxes.js";
import { loadFrameList } from "./frame-list.js";
import { setupFrameZoom } from "./frame-zoom.js";
import { onKey } from "./keyboard.js";

export async function showFrames(flight) {
  const view = { flight, frames: null, position: 0, seen: new Set() };
  setupFrameBoxes();
  setupFrameZoom();
  const slider = byId("frame-slider");
  slider.addEventListener("input", () => showFrame(view, Number(slider.value)));
  byId("frame-prev").addEventListener("click", () => showFrame(view, view.position - 1));
  byId("frame-next").addEventListener("click", () => showFrame(view, view.position + 1));
  byId("overlay-toggle").addEventListener("change", (event) => showBoxes(event.target.checked));
  onKey(["ArrowLeft"], () => showFrame(view, view.position - 1));
  onKey(["ArrowRight"], () => showFrame(view, view.position + 1));
  on("frame-requested", ({ index }) => {
    const position = view.frames ? view.frames.positionOf(index) : -1;
    if (position >= 0) showFrame(view, position);
  });
  on("finding-shown", ({ finding, jump }) => {
    view.seen = new Set(finding.frame_indices);
    renderTimeline(view);
    if (jump && finding.best_frame_index !== null) emit("frame-requested", { index: finding.best_frame_index });
  });

  view.frames = await loadFrameList(flight, { ticks: timelineTicks() });
  slider.max = String(Math.max(0, view.frames.count - 1));
  renderTimeline(view);
  if (view.frames.count) showFrame(view, 0);
}

// As many ticks as the timeline holds across without overflowing (web/style.css: a tick is at least 3 px wide, 2 px
// apart); a timeline not laid out yet takes a few hundred.
function timelineTicks() {
  const width = byId("timeline").clientWidth;
  return width > 0 ? (width + 2) / 5 : 300;
}

// One tick per frame (per stretch of frames on a long flight), as tall as its detections are many (the most in
// one of its frames); those holding a frame that saw the selected finding are marked.
function renderTimeline(view) {
  if (!view.frames) return;
  const frames = view.frames;
  const most = Math.max(1, ...frames.bins.map((b) => b.peak));
  const seen = new Set([...view.seen].map((index) => frames.positionOf(index)).filter((p) => p >= 0));
  const seenBins = new Set([...seen].map((position) => frames.binOf(position)));
  const current = frames.binOf(view.position);
  const ticks = frames.bins.map((bin, number) => {
    const first = frames.indexAt(bin.first);
    const title =
      bin.first === bin.last
        ? `frame ${first + 1}: ${bin.detections} detections`
        : `frames ${first + 1}–${frames.indexAt(bin.last) + 1}: ${bin.detections} detections`;
    const tick = el("button", {
      type: "button",
      class: `tick${seenBins.has(number) ? " seen" : ""}${number === current ? " current" : ""}`,
      dataset: { frame: first, bin: number },
      title,
      style: { "--height": `${Math.round(15 + (85 * bin.peak) / most)}%` },
    });
    tick.addEventListener("click", () => showFrame(view, bin.first));
    return tick;
  });
  byId("timeline").replaceChildren(...ticks);
}

async function showFrame(view, position) {
  if (!view.frames?.count) return;
  const clamped = Math.min(Math.max(position, 0), view.frames.count - 1);
  view.position = clamped;
  byId("frame-slider").value = String(clamped);
  const current = view.frames.binOf(clamped);
  for (const tick of document.querySelectorAll("#timeline .tick")) {
    tick.classList.toggle("current", Number(tick.dataset.bin) === current);
  }
  const frame = await view.frames.record(clamped);
  if (view.position !== clamped) return; // the inspector has moved on while its record came
  // Seconds since the flight's first frame: a recording's own clock may be a Unix time or a device's uptime.
  const seconds = frame.timestamp - view.frames.firstTimestamp;
  byId("frame-label").textContent = `${frame.index + 1} / ${view.frames.count} · t = ${seconds.toFixed(2)} s`;
  byId("frame").src = `/api/flights/${view.flight.id}/frames/${frame.index}/image`;
  drawBoxes(frame.index, []); // none of the last frame's boxes over this one while its detections come
  emit("frame-shown", { flightId: view.flight.id, index: frame.index, position: clamped });
  const detections = await api(`/api/flights/${view.flight.id}/frames/${frame.index}/detections`);
  if (view.position !== clamped) return;
  renderFrameFindings(detections);
  drawBoxes(frame.index, detections);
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
