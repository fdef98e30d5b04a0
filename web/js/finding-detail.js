// The selected finding (or a rivet clicked in the 3D view): its facts (calibrated confidence, position with
// uncertainty, size, detectors), its evidence strip (evidence-strip.js), the crops (raw and enhanced) of its three
// most confident observations with the rest on demand, and the table of observations (a row shows its frame).
//
// Emits (on document):
//   finding-shown   {finding, jump}   the detail now shows `finding` (an /api/findings/{id} answer), after it was
//                                    selected (`jump` as selected) or changed by a review (`jump` false).
//   frame-requested {index}          show recorded frame `index` in the viewer (an observation's row or an
//                                    evidence thumbnail was clicked).
// Listens: finding-selected (load it), finding-changed (show the new version), rivet-selected (show the rivet
// instead: its position and sightings).

import { api } from "./api.js";
import { byId, chip, el, facts, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { setupEvidenceStrip, showEvidence } from "./evidence-strip.js";

export function showFindingDetail(vocabulary) {
  let selected = null; // the finding shown, or the rivet
  let rivet = null;
  setupEvidenceStrip();
  const show = (finding, jump) => {
    renderDetail(finding, vocabulary);
    showEvidence(finding);
    emit("finding-shown", { finding, jump });
  };
  on("finding-selected", async ({ findingId, jump }) => {
    selected = findingId;
    rivet = null;
    const finding = await api(`/api/findings/${findingId}`);
    if (selected === findingId) show(finding, jump);
  });
  on("finding-changed", ({ finding }) => {
    if (finding.id === selected) show(finding, false);
  });
  on("rivet-selected", ({ flightId, rivetId }) => {
    selected = null; // a finding's answer still on its way is not shown over the rivet
    rivet = rivetId;
    showRivet(flightId, rivetId, () => rivet === rivetId);
  });
}

// A rivet clicked in the 3D view, where a finding would be: where it is and how often it was seen (its second
// opinion is second-opinion.js's); `stillWanted()` is false once something else was selected while it loaded.
async function showRivet(flightId, rivetId, stillWanted) {
  byId("finding-hint").hidden = true;
  byId("finding-body").hidden = true;
  byId("rivet-facts").hidden = true;
  byId("detail-title").textContent = `Rivet R${rivetId}`;
  const rivet = await api(`/api/flights/${flightId}/rivets/${rivetId}`);
  if (!stillWanted()) return;
  const placed = rivet.x !== null;
  facts(byId("rivet-facts"), [
    ["Rivet", `R${rivet.id} · run ${rivet.run_id}`],
    ["Position", placed ? `${fmt.metres(rivet.x)}, ${fmt.metres(rivet.y)}, ${fmt.metres(rivet.z)} m` : "not located"],
    ["Seen", `${fmt.count(rivet.observation_count, "time")} in ${fmt.count(rivet.sightings.length, "sighting")}`],
  ]);
  byId("rivet-facts").hidden = false;
}

const millimetres = (values) => values.map((v) => v.toFixed(1)).join(", ");
const frameNumbers = (indices) => indices.map((i) => i + 1).join(", ");

// The calibrated probability that it is real, beside its detector's own score; weak: below the reporting threshold.
function confidence(finding) {
  const score = finding.detector_confidence;
  const detector = score === null ? "" : ` (detector ${fmt.percent(score)})`;
  return `${fmt.percent(finding.confidence)}${detector}${finding.weak_evidence ? " · weak evidence" : ""}`;
}

function renderDetail(finding, vocabulary) {
  byId("detail-title").textContent = "Selected finding";
  byId("rivet-facts").hidden = true;
  const [x, y, z] = finding.position;
  const sigma = finding.position_sigma_mm;
  const spread = finding.position_spread_mm;
  const runs = new Map(finding.observation_list.map((o) => [`${o.detector} ${JSON.stringify(o.params)}`, o]));
  byId("finding-hint").hidden = true;
  byId("finding-body").hidden = false;
  facts(byId("finding-facts"), [
    ["Finding", `F${finding.id} · ${finding.kind}`],
    ["Status", chip(finding.status)],
    ["Disposition", finding.disposition ? vocabulary.label(finding.disposition) : "not reviewed"],
    ["Severity", finding.severity || "–"],
    ["Confidence", confidence(finding)],
    ["Run", finding.not_found_again_in ? `${finding.run}; not found again in run ${finding.not_found_again_in}` : String(finding.run)],
    ["Length", finding.length_mm === null ? "not measured" : `${finding.length_mm.toFixed(1)}${finding.length_sigma_mm === null ? "" : ` ± ${finding.length_sigma_mm.toFixed(1)}`} mm`],
    ["Position", `${fmt.metres(x)}, ${fmt.metres(y)}, ${fmt.metres(z)} m`],
    ["Uncertainty (1σ)", sigma ? `± ${millimetres(sigma)} mm` : "–"],
    ["Spread (1σ)", spread ? `${millimetres(spread)} mm over ${finding.observations} views` : "one view"],
    ["Detected in", `${finding.frame_indices.length} frames: ${frameNumbers(finding.frame_indices)}`],
    ["Flagged by", el("span", {}, ...[...runs.values()].map(detectorParams))],
    ["Version", String(finding.version)],
  ]);
  showCrops(finding.observation_list);
  document.querySelector("#observations tbody").replaceChildren(
    ...finding.observation_list.map((o) => observationRow(o, finding.best_detection_id)),
  );
}

// A detector's name, its parameters (long) one click further.
function detectorParams(o) {
  return el(
    "details",
    { class: "detector-params" },
    el("summary", {}, o.detector),
    el("code", {}, JSON.stringify(o.params, null, 1)),
  );
}

const BEST_CROPS = 3;

// The most confident observations' crops first; the others only when asked for (a finding may have dozens).
function showCrops(observations) {
  const ranked = observations.slice().sort((a, b) => b.confidence - a.confidence);
  const more = byId("crops-more");
  const rest = ranked.length - BEST_CROPS;
  byId("crops").replaceChildren(...ranked.slice(0, BEST_CROPS).map(cropFigure));
  byId("crops-count").textContent = `(${Math.min(BEST_CROPS, ranked.length)} of ${ranked.length})`;
  more.hidden = rest <= 0;
  more.textContent = `${rest} more`;
  more.onclick = () => {
    byId("crops").append(...ranked.slice(BEST_CROPS).map(cropFigure));
    byId("crops-count").textContent = `(all ${ranked.length})`;
    more.hidden = true;
  };
}

function cropFigure(o) {
  const crop = (view) =>
    el("img", {
      src: `/api/detections/${o.detection_id}/crop?view=${view}`,
      alt: `${view} crop, frame ${o.frame_index + 1}`,
      class: `crop-${view}`,
      loading: "lazy",
    });
  return el(
    "figure",
    {},
    crop("raw"),
    crop("enhanced"),
    el("figcaption", {}, `frame ${o.frame_index + 1} · ${fmt.percent(o.confidence)} · raw | enhanced`),
  );
}

function observationRow(o, bestDetectionId) {
  const row = el(
    "tr",
    { class: o.detection_id === bestDetectionId ? "best" : "" },
    el("td", { class: "num" }, String(o.frame_index + 1)),
    el("td", { class: "num" }, fmt.percent(o.confidence)),
    el("td", { class: "num" }, fmt.mm(o.length_mm) + (o.truncated ? " ≥" : "")),
    el("td", {}, o.bbox.join(", ")),
    el("td", {}, o.detector),
  );
  row.addEventListener("click", () => emit("frame-requested", { index: o.frame_index }));
  return row;
}
