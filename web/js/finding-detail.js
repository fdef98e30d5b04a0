// The selected finding: its facts (calibrated confidence, position with uncertainty, size, detectors), its evidence
// strip (evidence-strip.js), every observation's crop raw and enhanced, and the table of observations (a row shows
// its frame).
//
// Emits (on document):
//   finding-shown   {finding, jump}   the detail now shows `finding` (an /api/findings/{id} answer), after it was
//                                    selected (`jump` as selected) or changed by a review (`jump` false).
//   frame-requested {index}          show recorded frame `index` in the viewer (an observation's row or an
//                                    evidence thumbnail was clicked).
// Listens: finding-selected (load it), finding-changed (show the new version).

import { api } from "./api.js";
import { byId, chip, el, facts, fmt } from "./dom.js";
import { emit, on } from "./events.js";
import { setupEvidenceStrip, showEvidence } from "./evidence-strip.js";

export function showFindingDetail(vocabulary) {
  let selected = null;
  setupEvidenceStrip();
  const show = (finding, jump) => {
    renderDetail(finding, vocabulary);
    showEvidence(finding);
    emit("finding-shown", { finding, jump });
  };
  on("finding-selected", async ({ findingId, jump }) => {
    selected = findingId;
    const finding = await api(`/api/findings/${findingId}`);
    if (selected === findingId) show(finding, jump);
  });
  on("finding-changed", ({ finding }) => {
    if (finding.id === selected) show(finding, false);
  });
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
  const [x, y, z] = finding.position;
  const sigma = finding.position_sigma_mm;
  const spread = finding.position_spread_mm;
  const detectors = [...new Set(finding.observation_list.map((o) => `${o.detector} ${JSON.stringify(o.params)}`))];
  byId("finding-hint").hidden = true;
  byId("finding-body").hidden = false;
  facts(byId("finding-facts"), [
    ["Finding", `F${finding.id} · ${finding.kind}`],
    ["Status", chip(finding.status)],
    ["Disposition", finding.disposition ? vocabulary.label(finding.disposition) : "not reviewed"],
    ["Severity", finding.severity || "–"],
    ["Confidence", confidence(finding)],
    ["Run", finding.not_found_again_in ? `${finding.run}; not found again in run ${finding.not_found_again_in}` : String(finding.run)],
    ["Length", finding.length_mm === null ? "not measured" : `${finding.length_mm.toFixed(1)} mm`],
    ["Position", `${fmt.metres(x)}, ${fmt.metres(y)}, ${fmt.metres(z)} m`],
    ["Uncertainty (1σ)", sigma ? `± ${millimetres(sigma)} mm` : "–"],
    ["Spread (1σ)", spread ? `${millimetres(spread)} mm over ${finding.observations} views` : "one view"],
    ["Detected in", `${finding.frame_indices.length} frames: ${frameNumbers(finding.frame_indices)}`],
    ["Flagged by", detectors.join("; ")],
    ["Version", String(finding.version)],
  ]);
  byId("crops").replaceChildren(...finding.observation_list.map(cropFigure));
  document.querySelector("#observations tbody").replaceChildren(
    ...finding.observation_list.map((o) => observationRow(o, finding.best_detection_id)),
  );
}

function cropFigure(o) {
  const crop = (view) =>
    el("img", {
      src: `/api/detections/${o.detection_id}/crop?view=${view}`,
      alt: `${view} crop, frame ${o.frame_index + 1}`,
      class: `crop-${view}`,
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
