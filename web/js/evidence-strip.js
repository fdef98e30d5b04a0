// The selected finding's evidence: "seen in k of n frames where visible", and one row of thumbnails of those n
// frames (detected and missed marked apart) with the finding's crack line drawn where it projects, seen or not;
// the frames where it was in view but occluded or too far away to resolve are listed under the strip.
//
// Emits (on document):
//   frame-requested {index}   show recorded frame `index` in the viewer (a thumbnail was clicked).
// Listens: frame-shown (outline the thumbnail of the frame in the viewer).

import { api } from "./api.js";
import { byId, el } from "./dom.js";
import { emit, on } from "./events.js";

const SVG = "http://www.w3.org/2000/svg";
// In the frame's pixels: the ring's clearance around the line, its least radius, and a lineless finding's dot.
const RING_MARGIN_PX = 24;
const RING_MIN_PX = 60;
const POINT_PX = 12;
const strip = { findingId: null, shownFrame: null };

export function setupEvidenceStrip() {
  on("frame-shown", ({ index }) => {
    strip.shownFrame = index;
    markShown();
  });
}

// Loads and draws `finding`'s evidence (an /api/findings/{id} answer); a new version of the same finding (after a
// review) keeps the strip, as a review changes none of its evidence.
export async function showEvidence(finding) {
  if (strip.findingId === finding.id) return;
  strip.findingId = finding.id;
  const summary = byId("evidence-summary");
  const frames = byId("evidence-strip");
  const others = byId("evidence-others");
  frames.replaceChildren();
  others.replaceChildren();
  if (finding.evidence === null) {
    summary.textContent = "No evidence kept for this finding: it was found before evidence was kept, or live.";
    return;
  }
  const { frames_detected: seen, frames_in_view: inView } = finding.evidence;
  summary.textContent = `Seen in ${seen} of ${inView} frames where visible`;
  let evidence;
  try {
    evidence = await api(`/api/findings/${finding.id}/evidence`);
  } catch (error) {
    if (strip.findingId === finding.id) others.textContent = `Could not load its frames: ${error.message}`;
    return;
  }
  if (strip.findingId !== finding.id) return;
  frames.replaceChildren(...evidence.frames.map((f) => thumbnail(finding.flight_id, f, evidence.image_size_px)));
  others.replaceChildren(...otherFrames(evidence));
  markShown();
}

function thumbnail(flightId, frame, [width, height]) {
  const verdict = frame.detected ? "detected" : "missed";
  const button = el(
    "button",
    {
      type: "button",
      class: `evidence-frame ${verdict}`,
      dataset: { frame: frame.index },
      title: `frame ${frame.index + 1}: ${verdict}; show it in the viewer`,
    },
    el(
      "span",
      { class: "evidence-thumb", style: { "--aspect": `${width} / ${height}` } },
      el("img", { src: `/api/flights/${flightId}/frames/${frame.index}/image`, alt: `frame ${frame.index + 1}` }),
      crackLine(frame.polyline_px, width, height),
    ),
    el("span", { class: "evidence-label" }, `${frame.detected ? "✓" : "✗"} ${frame.index + 1}`),
  );
  button.addEventListener("click", () => emit("frame-requested", { index: frame.index }));
  return button;
}

// The projected line in the frame's own pixels, scaled with the thumbnail (a finding without a line: its point),
// and a ring around it, as a crack of a few centimetres is only a few pixels long in a thumbnail.
function crackLine(points, width, height) {
  const frameBox = `0 0 ${width} ${height}`;
  const svg = svgElement("svg", { viewBox: frameBox, preserveAspectRatio: "none", class: "evidence-line" });
  const [us, vs] = [points.map((p) => p[0]), points.map((p) => p[1])];
  const [cu, cv] = [(Math.min(...us) + Math.max(...us)) / 2, (Math.min(...vs) + Math.max(...vs)) / 2];
  const reach = Math.hypot(Math.max(...us) - Math.min(...us), Math.max(...vs) - Math.min(...vs)) / 2;
  const ring = Math.max(reach + RING_MARGIN_PX, RING_MIN_PX);
  svg.append(svgElement("circle", { cx: cu, cy: cv, r: ring, class: "evidence-ring" }));
  if (points.length === 1) {
    svg.append(svgElement("circle", { cx: cu, cy: cv, r: POINT_PX, class: "evidence-mark" }));
  } else {
    const drawn = points.map(([u, v]) => `${u},${v}`).join(" ");
    svg.append(svgElement("polyline", { points: drawn, class: "evidence-mark" }));
  }
  return svg;
}

function svgElement(tag, attrs) {
  const node = document.createElementNS(SVG, tag);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, String(value));
  return node;
}

function otherFrames(evidence) {
  const frameList = (indices) => indices.map((i) => i + 1).join(", ");
  const lines = [];
  if (evidence.occluded.length) lines.push(`Occluded in frames ${frameList(evidence.occluded)}.`);
  if (evidence.unresolved.length) lines.push(`Too far away to resolve in frames ${frameList(evidence.unresolved)}.`);
  return lines.map((line) => el("span", { class: "muted" }, line));
}

function markShown() {
  for (const button of document.querySelectorAll("#evidence-strip .evidence-frame")) {
    button.classList.toggle("current", Number(button.dataset.frame) === strip.shownFrame);
  }
}
