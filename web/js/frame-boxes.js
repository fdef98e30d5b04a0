// The shown frame's detections drawn over it as boxes (SVG in the frame's own pixels, so they zoom and pan with
// it), each in its finding's status colour (the legend's, and the 3D markers'), the selected finding's boxes
// highlighted and labelled; detections fused into no finding are dashed, in the "new" colour.
//
// Listens: finding-selected (highlight it), finding-shown and finding-changed (its status, after a review),
//          rivet-selected (no finding highlighted).

import { api } from "./api.js";
import { byId } from "./dom.js";
import { on } from "./events.js";

const SVG = "http://www.w3.org/2000/svg";
const boxes = { selected: null, statuses: new Map(), asked: new Map(), detections: [], visible: true };

export function setupFrameBoxes() {
  const image = byId("frame");
  image.addEventListener("load", () => {
    const [width, height] = [image.naturalWidth, image.naturalHeight];
    byId("frame-boxes").setAttribute("viewBox", `0 0 ${width} ${height}`);
    byId("frame-box").style.setProperty("--frame-aspect", `${width} / ${height}`);
  });
  const known = (finding) => {
    boxes.statuses.set(finding.id, finding.status);
    redraw();
  };
  on("finding-selected", ({ findingId }) => {
    boxes.selected = findingId;
    redraw();
  });
  on("rivet-selected", () => {
    boxes.selected = null;
    redraw();
  });
  on("finding-shown", ({ finding }) => known(finding));
  on("finding-changed", ({ finding }) => known(finding));
}

// Draws `detections` of recorded frame `index` (its /api/flights/{id}/frames/{index}/detections answer), once their
// findings' statuses are known (each finding is asked about once).
export async function drawBoxes(index, detections) {
  boxes.detections = detections;
  byId("frame-boxes").dataset.frame = index;
  const unknown = [...new Set(detections.map((d) => d.finding_id))].filter(
    (id) => id !== null && !boxes.statuses.has(id),
  );
  redraw();
  if (!unknown.length) return;
  await Promise.all(unknown.map(statusOf));
  if (boxes.detections === detections) redraw();
}

export function showBoxes(visible) {
  boxes.visible = visible;
  byId("frame-boxes").hidden = !visible;
}

function statusOf(findingId) {
  if (!boxes.asked.has(findingId)) {
    const asked = api(`/api/findings/${findingId}`)
      .then((finding) => boxes.statuses.set(findingId, finding.status))
      .catch(() => boxes.asked.delete(findingId));
    boxes.asked.set(findingId, asked);
  }
  return boxes.asked.get(findingId);
}

function redraw() {
  // The selected finding's boxes last, so they are drawn over the others.
  const ordered = boxes.detections
    .slice()
    .sort((a, b) => Number(a.finding_id === boxes.selected) - Number(b.finding_id === boxes.selected));
  const labelled = new Set();
  const nodes = ordered.flatMap((d) => {
    const status = d.finding_id === null ? "new" : (boxes.statuses.get(d.finding_id) ?? "new");
    const selected = d.finding_id !== null && d.finding_id === boxes.selected;
    const [x0, y0, x1, y1] = d.bbox;
    const kind = `box${d.finding_id === null ? " unfused" : ""}${selected ? " selected" : ""}`;
    const rect = svgElement("rect", { x: x0, y: y0, width: x1 - x0, height: y1 - y0, class: kind });
    rect.dataset.status = status;
    if (d.finding_id !== null) rect.dataset.findingId = d.finding_id;
    rect.style.setProperty("--colour", `var(--status-${status})`);
    if (d.finding_id === null || labelled.has(d.finding_id)) return [rect];
    labelled.add(d.finding_id);
    const label = svgElement("text", { x: x0, y: Math.max(y0 - 4, 12), class: "box-label" });
    label.textContent = `F${d.finding_id}`;
    label.style.setProperty("--colour", `var(--status-${status})`);
    return [rect, label];
  });
  byId("frame-boxes").replaceChildren(...nodes);
}

function svgElement(tag, attrs) {
  const node = document.createElementNS(SVG, tag);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, String(value));
  return node;
}
